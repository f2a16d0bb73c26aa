"""Compare the outputs of two `make all` trees: ``python tools/compare_outputs.py A B``.

A and B are repository roots that ran the same profile and seed. Compared: the hand
dataset's hash (recomputed from ``frames.npy`` and ``index.parquet``), every tensor of the
deployed models (exactly, with torch), ``cnn_grid.csv``, ``cohort.json``, every
``reports/stats/*.json`` and the numbers of the study report. One line per output; exit
code 0 when all are identical, 1 when any differs or is missing.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

HANDS = "dataset/derived/hands"
MODELS = "dataset/derived/models"
GRID_CSV = "reports/tables/cnn_grid.csv"
STATS = "reports/stats"
REPORT = "reports/study_report.html"
#: numbers in text: integers, decimals, exponents (the report's figures)
NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def hand_hash(root: Path) -> str:
    from pipeline.hands_dataset import dataset_hash  # the project's one hash recipe

    frames = np.load(root / HANDS / "frames.npy", mmap_mode="r")
    return dataset_hash(frames, pd.read_parquet(root / HANDS / "index.parquet"))


def tensor_diffs(a: Path, b: Path) -> list[str]:
    """Names of the tensors that differ between two safetensors files (or differ in set)."""
    import torch
    from safetensors.torch import load_file

    ta, tb = load_file(a), load_file(b)
    out = [f"only in one: {k}" for k in sorted(set(ta) ^ set(tb))]
    out += [k for k in sorted(set(ta) & set(tb))
            if ta[k].dtype != tb[k].dtype or ta[k].shape != tb[k].shape
            or not torch.equal(ta[k], tb[k])]
    return out


def json_diffs(a: Any, b: Any, path: str = "") -> list[str]:
    """Paths where two JSON values differ (NaN equals NaN)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = [f"{path}/{k}: only in one" for k in sorted(set(a) ^ set(b))]
        for k in sorted(set(a) & set(b)):
            out += json_diffs(a[k], b[k], f"{path}/{k}")
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: length {len(a)} vs {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b, strict=True))
                for d in json_diffs(x, y, f"{path}[{i}]")]
    if isinstance(a, float) and isinstance(b, float) and np.isnan(a) and np.isnan(b):
        return []
    return [] if a == b and type(a) is type(b) else [f"{path}: {a!r} vs {b!r}"]


def report_numbers(path: Path) -> list[str]:
    """The numbers of the report's visible text (tags, scripts and styles removed)."""
    html = path.read_text(encoding="utf-8")
    html = re.sub(r"<(script|style)\b.*?</\1>", " ", html, flags=re.S | re.I)
    text = re.sub(r"<[^>]+>", " ", html)
    return NUMBER.findall(text)


def compare(a: Path, b: Path) -> list[tuple[str, bool, str]]:
    """(output, identical, detail) for every compared output."""
    rows: list[tuple[str, bool, str]] = []

    def missing(rel: str) -> bool:
        gone = [str(r / rel) for r in (a, b) if not (r / rel).exists()]
        if gone:
            rows.append((rel, False, "missing: " + ", ".join(gone)))
        return bool(gone)

    if not missing(f"{HANDS}/frames.npy"):
        ha, hb = hand_hash(a), hand_hash(b)
        rows.append(("hand dataset hash", ha == hb, ha if ha == hb else f"{ha} vs {hb}"))
    models = sorted(p.name for p in (a / MODELS).glob("*.safetensors"))
    if not models:
        rows.append((MODELS, False, "no deployed model"))
    for name in models:
        rel = f"{MODELS}/{name}"
        if not missing(rel):
            d = tensor_diffs(a / rel, b / rel)
            rows.append((rel, not d, "every tensor equal" if not d else f"differ: {d[:5]}"))
    if not missing(GRID_CSV):
        ta, tb = (a / GRID_CSV).read_bytes(), (b / GRID_CSV).read_bytes()
        detail = "byte-identical"
        if ta != tb:
            da, db = pd.read_csv(a / GRID_CSV), pd.read_csv(b / GRID_CSV)
            cols = ([c for c in da.columns if c in db.columns and not da[c].equals(db[c])]
                    if da.shape == db.shape else ["shape"])
            detail = f"columns differ: {cols}"
        rows.append((GRID_CSV, ta == tb, detail))
    cohorts = sorted(p.relative_to(a).as_posix() for p in (a / "dataset").rglob("cohort.json"))
    if not cohorts:
        rows.append(("cohort.json", False, f"none under {a}/dataset"))
    stats = sorted(f"{STATS}/{p.name}" for p in (a / STATS).glob("*.json"))
    if not stats:
        rows.append((STATS, False, "no stats"))
    for rel in cohorts + stats:
        if not missing(rel):
            d = json_diffs(json.loads((a / rel).read_text()), json.loads((b / rel).read_text()))
            rows.append((rel, not d, "identical" if not d else f"{len(d)} differ: {d[:3]}"))
    if not missing(REPORT):
        na, nb = report_numbers(a / REPORT), report_numbers(b / REPORT)
        diff = [i for i, (x, y) in enumerate(zip(na, nb, strict=False)) if x != y]
        same = na == nb
        detail = (f"{len(na)} numbers, all equal" if same else
                  f"{len(na)} vs {len(nb)} numbers; first differences "
                  + ", ".join(f"{na[i]} vs {nb[i]}" for i in diff[:5]))
        rows.append((f"{REPORT} numbers", same, detail))
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a", type=Path, help="first repository root")
    ap.add_argument("b", type=Path, help="second repository root")
    args = ap.parse_args(argv)
    rows = compare(args.a, args.b)
    for name, same, detail in rows:
        print(f"{'IDENTICAL' if same else 'DIFFERENT'}  {name}: {detail}")
    print(f"{sum(s for _, s, _ in rows)} of {len(rows)} outputs identical")
    return 0 if all(s for _, s, _ in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
