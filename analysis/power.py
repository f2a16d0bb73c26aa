"""Simulation-based power analysis of the paired TPS-PM vs NA-PM comparison, per task.

``python -m analysis power --cohort DIR`` reads the participant folders that
``python -m pipeline simulate cohort`` and ``simulate pool`` wrote and writes ``power.csv``,
``power.json``, ``summary.json`` and ``paper_power.json`` (default ``reports/simulation``).
:func:`power_analysis` resamples studies of n participants from the pool (Wilson intervals)
and gives the analytic n for the target power from the pool's d_z.

Method: docs/simulation.md, *Power analysis*.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any, Final

import numpy as np
import pandas as pd
from scipy import stats

from analysis.sample_size import analytic_n
from analysis.stats import outcomes as study_outcomes
from study import outputs
from study.atomic import atomic_path, write_json
from study.errors import UserError
from study.folders import likert_frame, load_root, trials_frame
from study.jsonio import read_json_object
from study.vocabulary import NA_PM as NA
from study.vocabulary import TPS_PM as TPS

DEFAULT_COHORT: Final[Path] = Path("dataset/derived/simulated")
DEFAULT_REAL: Final[Path] = Path("dataset/participants")
DEFAULT_OUT: Final[Path] = Path("reports/simulation")
#: folders of ``simulate pool`` under the cohort folder (see pipeline.simulate.cli)
POOL_DIR: Final[str] = "pool"
IDEAL_POOL_DIR: Final[str] = "pool-ideal"


def outcomes(trials: pd.DataFrame) -> pd.DataFrame:
    """Per participant, task and mapping (see :func:`analysis.stats.outcomes`)."""
    t = trials.copy()
    if "source" not in t:
        t["source"] = "simulated"
    return study_outcomes(t)


def paired_tables(out: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """key ("1".."5", "overall") -> DataFrame indexed by participant with NA-PM, TPS-PM."""
    tables: dict[str, pd.DataFrame] = {}
    for task, g in out.groupby("task"):
        w = g.pivot_table(index="participant", columns="mapping", values="duration_s")
        tables[str(int(task))] = w.reindex(columns=[NA, TPS]).dropna()
    both = out.pivot_table(index=["participant", "task"], columns="mapping",
                           values="per_atm").reindex(columns=[NA, TPS]).dropna()
    tables["overall"] = both.groupby(level="participant").mean()
    return tables


def paired_test(na: np.ndarray, tps: np.ndarray) -> dict[str, Any]:
    """Paired t-test of TPS-PM minus NA-PM: n, mean difference, its 95% CI, d_z, t, p."""
    na = np.asarray(na, dtype=np.float64)
    tps = np.asarray(tps, dtype=np.float64)
    d = tps - na
    n = len(d)
    if n < 2:
        return {"n": n, "mean_na": None, "mean_tps": None, "mean_diff": None, "ci95": None,
                "dz": None, "t": None, "p": None}
    sd = float(d.std(ddof=1))
    mean = float(d.mean())
    if sd > 0:
        tt = stats.ttest_rel(tps, na)
        ci = tt.confidence_interval(0.95)
        t, p, ci95 = float(tt.statistic), float(tt.pvalue), [float(ci.low), float(ci.high)]
    else:  # constant differences: scipy gives NaN; the test is decided by the sign
        t = math.inf if mean > 0 else (-math.inf if mean < 0 else 0.0)
        p, ci95 = (0.0 if mean else 1.0), [mean, mean]
    return {"n": n, "mean_na": float(np.mean(na)), "mean_tps": float(np.mean(tps)),
            "mean_diff": mean, "ci95": ci95, "dz": mean / sd if sd > 0 else None,
            "t": t, "p": p}


def _wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (c - h, c + h)


def power_curve(d: np.ndarray, ns: tuple[int, ...], reps: int, alpha: float,
                rng: np.random.Generator) -> list[dict[str, Any]]:
    """Rejection rate of the paired t-test on differences ``d`` (m,) resampled to each n."""
    d = np.asarray(d, dtype=np.float64)
    rows = []
    for n in ns:
        if len(d) < 2 or n < 2:
            rows.append({"n": n, "power": math.nan, "ci_low": math.nan, "ci_high": math.nan,
                         "reps": 0})
            continue
        sample = d[rng.integers(0, len(d), size=(reps, n))]
        mean = sample.mean(axis=1)
        sd = sample.std(axis=1, ddof=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = mean / (sd / math.sqrt(n))
        t = np.where(sd > 0, t, np.where(mean != 0, np.inf, 0.0))
        p = 2 * stats.t.sf(np.abs(t), n - 1)
        k = int((p < alpha).sum())
        lo, hi = _wilson(k, reps)
        rows.append({"n": n, "power": k / reps, "ci_low": lo, "ci_high": hi, "reps": reps})
    return rows


def power_analysis(pool: pd.DataFrame, ns: tuple[int, ...], reps: int, alpha: float,
                   target: float, seed: int) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """(CSV rows, JSON document) of the power analysis on a pool's trials."""
    out = outcomes(pool)
    rows: list[dict[str, Any]] = []
    doc: dict[str, Any] = {"pool_participants": int(out["participant"].nunique()),
                           "reps": reps, "alpha": alpha, "target_power": target,
                           "quantity": {"1-5": "duration_s of the timed success (s)",
                                        "overall": "mean duration per atomic movement over "
                                                   "tasks completed with both mappings (s)"},
                           "difference": "TPS-PM minus NA-PM", "tasks": {}}
    for key, tab in paired_tables(out).items():
        rng = np.random.default_rng(np.random.SeedSequence([seed, 0x90E7,
                                                            6 if key == "overall"
                                                            else int(key)]))
        test = paired_test(tab[NA].to_numpy(), tab[TPS].to_numpy())
        curve = power_curve((tab[TPS] - tab[NA]).to_numpy(), ns, reps, alpha, rng)
        for r in curve:
            rows.append({"task": key, **r})
        reached = [r["n"] for r in curve if r["power"] >= target]
        doc["tasks"][key] = {"pool": test, "curve": curve,
                             "n_for_target_resampled": reached[0] if reached else None,
                             "n_for_target_analytic": analytic_n(test["dz"], alpha, target)}
    return rows, doc


def cohort_summary(trials: pd.DataFrame, likert: pd.DataFrame, alpha: float
                   ) -> dict[str, Any]:
    """Per task of the cohort: the paired test, failures and completion per mapping; Likert."""
    out = outcomes(trials)
    tasks: dict[str, Any] = {}
    for key, tab in paired_tables(out).items():
        test = paired_test(tab[NA].to_numpy(), tab[TPS].to_numpy())
        entry: dict[str, Any] = {**test, "difference_detected": bool(
            test["p"] is not None and test["p"] < alpha)}
        if key != "overall":
            g = out[out["task"] == int(key)]
            entry["failures"] = {m: int(g.loc[g["mapping"] == m, "failures"].sum())
                                 for m in (NA, TPS)}
            entry["completed"] = {m: int(g.loc[g["mapping"] == m, "completed"].sum())
                                  for m in (NA, TPS)}
        tasks[key] = entry
    lik: dict[str, Any] = {}
    if not likert.empty:
        for (q, m), g in likert.groupby(["question", "mapping"]):
            a = g["answer"].to_numpy()
            lik.setdefault(q, {})[m] = {"median": float(np.median(a)),
                                        "iqr": [float(np.percentile(a, 25)),
                                                float(np.percentile(a, 75))],
                                        "n": int(len(a))}
    return {"participants": int(out["participant"].nunique()), "alpha": alpha,
            "difference": "TPS-PM minus NA-PM", "tasks": tasks,
            "likert_simulated": lik}


# --------------------------------------------------------------------------- command

def _read_pool(folder: Path, what: str) -> tuple[dict[str, Any], pd.DataFrame]:
    """pool.json and the trials of a pool written by ``pipeline simulate pool``."""
    record = folder / "pool.json"
    if not record.is_file():
        raise UserError(f"{record}: no {what} (run `python -m pipeline simulate pool` first)")
    meta = read_json_object(record)
    people = load_root(folder / "participants", source="simulated")
    if sorted(p.id for p in people) != sorted(meta.get("participants", [])):
        raise UserError(f"{folder}: participant folders differ from {record.name}; expected "
                        "the pool as `simulate pool` wrote it (run it again)")
    return meta, trials_frame(people)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cohort", type=Path, default=DEFAULT_COHORT,
                   help=f"folder written by `pipeline simulate cohort` and `simulate pool` "
                        f"(default {DEFAULT_COHORT})")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT,
                   help=f"reports folder (default {DEFAULT_OUT})")
    p.add_argument("--profile", default="quick",
                   help="profile whose simulate section sets n, reps, alpha (default quick)")
    p.add_argument("--hand-source", choices=("classifier", "ideal"), default=None,
                   help="expected hand source of the cohort (checked)")
    p.add_argument("--real", type=Path, default=DEFAULT_REAL,
                   help="the paper's participants, whose variances give paper_power.json "
                        f"(default {DEFAULT_REAL})")
    p.add_argument("--effects", default=None,
                   help="true TPS-PM - NA-PM effects in s per atomic movement, comma "
                        "separated, for paper_power.json (default 0.1,0.2,...,1.0)")


def parse_effects(text: str | None) -> tuple[float, ...]:
    """``--effects``: positive finite numbers, comma separated (UserError otherwise)."""
    from analysis.paper_power import DEFAULT_EFFECTS

    if text is None:
        return DEFAULT_EFFECTS
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if not vals or not all(math.isfinite(v) and v > 0 for v in vals):
        raise UserError(f"--effects {text!r}: expected positive numbers (s per atomic "
                        "movement) separated by commas, e.g. 0.1,0.5,1.0")
    return tuple(sorted(set(vals)))


def paper_power_doc(real: Path, effects: tuple[float, ...], alpha: float, target: float
                    ) -> dict[str, Any]:
    """paper_power.json from the paper's participants under ``real`` (status missing
    when there are none)."""
    from analysis.models import mixed_model
    from analysis.paper_power import paper_power

    people = [p for p in load_root(real, source=("real", "example")) if p.info.source == "real"] \
        if real.is_dir() else []
    if not people:
        return {"status": "missing", "reason": f"no paper participants under {real}"}
    out = study_outcomes(trials_frame(people))
    return {"status": "ok", **paper_power(out, mixed_model(out), effects, alpha, target)}


def run(args: argparse.Namespace) -> int:
    from pipeline.profiles import load_section_config
    from pipeline.simulate.config import SimulateConfig, read_cohort_record

    effects = parse_effects(args.effects)
    outputs.claim_dir(args.out, "analysis power", inputs=[args.cohort])
    cohort, cfg = read_cohort_record(
        args.cohort, load_section_config(args.profile, "simulate", SimulateConfig),
        args.hand_source)
    people = load_root(args.cohort / "participants", source="simulated")
    if not people:
        raise UserError(f"{args.cohort / 'participants'}: no simulated participants")
    trials = trials_frame(people)
    _, extra = _read_pool(args.cohort / POOL_DIR, "pool")
    pool = pd.concat([trials, extra[trials.columns]], ignore_index=True)
    rows, doc = power_analysis(pool, tuple(cfg.power_n), cfg.power_reps, cfg.alpha,
                               cfg.target_power, cfg.seed)
    rows = [{"hand_source": cfg.hand_source, **r} for r in rows]
    doc.update({"label": "SIMULATED participants (pipeline.simulate)",
                "hand_source": cfg.hand_source, "cohort": cohort["participants"],
                "profile": args.profile, "config": cfg.to_dict()})
    ideal_doc = None
    if cfg.compare_ideal and cfg.hand_source != "ideal":
        _, itrials = _read_pool(args.cohort / IDEAL_POOL_DIR, "ideal-hand pool")
        irows, ideal_doc = power_analysis(itrials, tuple(cfg.power_n), cfg.power_reps,
                                          cfg.alpha, cfg.target_power, cfg.seed)
        rows += [{"hand_source": "ideal", **r} for r in irows]
        doc["ideal_hand_source"] = ideal_doc
    summary = cohort_summary(trials, likert_frame(people), cfg.alpha)
    summary.update({"label": "SIMULATED participants (pipeline.simulate); Likert answers come "
                             "from the response model of pipeline/simulate/likert.py",
                    "pool": {k: v["pool"] for k, v in doc["tasks"].items()},
                    "n_for_target_power": {k: {"resampled": v["n_for_target_resampled"],
                                               "analytic": v["n_for_target_analytic"]}
                                           for k, v in doc["tasks"].items()},
                    "target_power": cfg.target_power, "bank": cohort.get("bank", {}),
                    "profile": args.profile})
    if ideal_doc is not None:
        summary["ideal_hand_source"] = {
            "what": "the same pool with a perfect hand-state reader (no classifier errors)",
            "pool": {k: v["pool"] for k, v in ideal_doc["tasks"].items()},
            "n_for_target_power": {k: {"resampled": v["n_for_target_resampled"],
                                       "analytic": v["n_for_target_analytic"]}
                                   for k, v in ideal_doc["tasks"].items()}}
    args.out.mkdir(parents=True, exist_ok=True)
    with atomic_path(args.out / "power.csv", suffix=".csv") as tmp:
        pd.DataFrame(rows).to_csv(tmp, index=False)
    write_json(args.out / "power.json", doc)
    paper = paper_power_doc(args.real, effects, cfg.alpha, cfg.target_power)
    write_json(args.out / "paper_power.json", paper)
    write_json(args.out / "summary.json", summary)
    for key, v in doc["tasks"].items():
        t = summary["tasks"][key]
        n80 = v["n_for_target_resampled"] or v["n_for_target_analytic"]
        line = (f"task {key}: cohort diff {t['mean_diff']:+.2f} (p {t['p']:.3g}), pool d_z "
                f"{v['pool']['dz']:+.2f}, n for {cfg.target_power:.0%} power: {n80}"
                if t["mean_diff"] is not None and v["pool"]["dz"] is not None
                else f"task {key}: not enough pairs")
        if ideal_doc is not None and ideal_doc["tasks"][key]["pool"]["dz"] is not None:
            iv = ideal_doc["tasks"][key]
            line += (f"; ideal hands: d_z {iv['pool']['dz']:+.2f}, n "
                     f"{iv['n_for_target_resampled'] or iv['n_for_target_analytic']}")
        print(line)
    return 0
