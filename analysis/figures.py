"""Study figures (PNG): durations per task and mapping, Likert boxplots, learning curves.

``python -m analysis figures`` reads ``reports/stats/{outcomes.csv, likert_answers.csv,
participants.json}`` and writes ``reports/figures/study_<kind>_<source>.png`` plus the
manifest ``reports/figures/study_figures.json`` (what was drawn, what was not and why).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Final

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from analysis import schema  # noqa: E402
from analysis.participants import natural_key  # noqa: E402
from study import outputs
from study.atomic import atomic_path, write_json  # noqa: E402
from study.errors import UserError  # noqa: E402
from study.jsonio import read_json

COLORS: Final[dict[str, str]] = {"NA-PM": "#4C72B0", "TPS-PM": "#DD8452"}
MARKERS: Final[dict[str, str]] = {"NA-PM": "o", "TPS-PM": "s"}
DPI: Final[int] = 110  # about 900 px wide figures: sharp on a laptop, small embedded


def _save(fig: plt.Figure, path: Path) -> Path:
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png", dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    return path


def durations_figure(out: pd.DataFrame, source: str) -> plt.Figure:
    """Mean duration and mean duration per atomic movement per task and mapping.

    Bars: mean of the timed successes ± SD; dots: participants; black ticks: medians (the
    paper's "mean" row is the median, see reports/stats/paper.json).
    """
    fig, axes = plt.subplots(1, 2, figsize=(9.5, 3.6), constrained_layout=True)
    tasks = np.array(schema.TASKS)
    width = 0.38
    rng = np.random.default_rng(0)  # jitter of the dots only
    for ax, col, label in ((axes[0], "duration_s", "duration (s)"),
                           (axes[1], "per_atm", "duration / atomic movement (s)")):
        for k, mapping in enumerate(schema.MAPPINGS):
            sub = out[out["mapping"] == mapping]
            g = sub.groupby("task")[col]
            mean = g.mean().reindex(tasks).to_numpy(float)
            std = g.std(ddof=1).reindex(tasks).to_numpy(float)
            med = g.median().reindex(tasks).to_numpy(float)
            x = tasks + (k - 0.5) * width
            ax.bar(x, mean, width * 0.95, yerr=std, color=COLORS[mapping], alpha=0.75,
                   capsize=3, label=f"{mapping} mean ± SD")
            ax.hlines(med, x - width * 0.45, x + width * 0.45, colors="black", lw=1.5,
                      label="median" if k == 0 else None)
            pts = sub.dropna(subset=[col])
            xs = pts["task"].to_numpy(float) + (k - 0.5) * width
            ax.scatter(xs + rng.uniform(-0.08, 0.08, len(xs)), pts[col], s=10,
                       color="black", alpha=0.6, zorder=3)
        ax.set_xticks(tasks, [f"task {t}\n({schema.ATOMIC_MOVES[t]} atm)" for t in tasks])
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper right")
    n = out["participant"].nunique()
    fig.suptitle(f"Task durations, {schema.source_label(source).lower()} participants (n = {n})",
                 fontsize=11)
    return fig


def likert_figure(likert: pd.DataFrame, source: str) -> plt.Figure:
    """Boxplots of Q1 (smoothness) and Q2 (difficulty near the boundary) by mapping."""
    titles = {"Q1": "Q1: how smooth was the movement?",
              "Q2": "Q2: how difficult near the workspace boundary?"}
    fig, axes = plt.subplots(1, 2, figsize=(8.5, 3.4), constrained_layout=True, sharey=True)
    rng = np.random.default_rng(0)
    for ax, q in zip(axes, schema.QUESTIONS, strict=True):
        data = [likert[(likert["question"] == q) & (likert["mapping"] == m)]["answer"]
                .to_numpy(float) for m in schema.MAPPINGS]
        bp = ax.boxplot(data, tick_labels=list(schema.MAPPINGS), patch_artist=True, widths=0.5)
        for patch, m in zip(bp["boxes"], schema.MAPPINGS, strict=True):
            patch.set_facecolor(COLORS[m])
            patch.set_alpha(0.6)
        for i, d in enumerate(data, start=1):
            ax.scatter(i + rng.uniform(-0.1, 0.1, len(d)), d + rng.uniform(-0.08, 0.08, len(d)),
                       s=10, color="black", alpha=0.6, zorder=3)
        ax.set_title(titles[q], fontsize=10)
        ax.set_ylim(0.5, 5.5)
        ax.set_yticks(range(1, 6))
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("answer (1-5)")
    label = "SIMULATED answers (response model)" if source == "simulated" else "answers"
    fig.suptitle(f"Likert {label}, {schema.source_label(source).lower()} participants", fontsize=11)
    return fig


def learning_figure(out: pd.DataFrame, info: list[dict[str, Any]], source: str
                    ) -> plt.Figure:
    """Per-participant duration per atomic movement in session order (learning curve).

    The x axis is the position of the trial in the participant's own session (mapping
    order from participant.json, tasks 1-5 within a mapping); red rings mark tasks that
    needed more than one attempt.
    """
    order = {p["id"]: (p["mapping_order"] or list(schema.MAPPINGS)) for p in info}
    ids = sorted(out["participant"].unique(), key=natural_key)
    fig, ax = plt.subplots(figsize=(9.5, 3.8), constrained_layout=True)
    cmap = plt.get_cmap("tab10" if len(ids) <= 10 else "tab20")
    same_order = len({tuple(order.get(i, schema.MAPPINGS)) for i in ids}) == 1
    ringed = False
    for j, pid in enumerate(ids):
        sub = out[out["participant"] == pid]
        seq = order.get(pid, list(schema.MAPPINGS))
        pos = sub["mapping"].map({m: k for k, m in enumerate(seq)}) * len(schema.TASKS) \
            + sub["task"]
        sub = sub.assign(pos=pos).sort_values("pos")
        color = cmap(j % cmap.N)
        ax.plot(sub["pos"], sub["per_atm"], "-", lw=1, color=color, label=pid)
        for mapping in schema.MAPPINGS:
            m = sub[sub["mapping"] == mapping]
            ax.scatter(m["pos"], m["per_atm"], s=16, color=color, marker=MARKERS[mapping],
                       zorder=3)
        failed = sub[sub["failures"] > 0]
        if not failed.empty:
            ax.scatter(failed["pos"], failed["per_atm"], s=80, facecolors="none",
                       edgecolors="red", lw=1.2, zorder=4,
                       label=None if ringed else "needed > 1 attempt")
            ringed = True
    for mapping in schema.MAPPINGS:
        ax.scatter([], [], color="grey", marker=MARKERS[mapping], s=16, label=mapping)
    n_tasks = len(schema.TASKS)
    positions = np.arange(1, 2 * n_tasks + 1)
    if same_order and ids:
        seq = order.get(ids[0], list(schema.MAPPINGS))
        labels = [f"{schema.SHORT[m]} {t}" for m in seq for t in schema.TASKS]
    else:
        labels = [f"{'1st' if p <= n_tasks else '2nd'} {(p - 1) % n_tasks + 1}"
                  for p in positions]
    ax.set_xticks(positions, labels, fontsize=8)
    ax.axvline(n_tasks + 0.5, color="grey", ls="--", lw=1)
    ax.set_xlabel("trial in session order (mapping, task)")
    ax.set_ylabel("duration / atomic movement (s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2 if len(ids) > 8 else 1, loc="upper left",
              bbox_to_anchor=(1.0, 1.0))
    ax.set_title(f"Learning curves, {schema.source_label(source).lower()} participants",
                 fontsize=11)
    return fig


def make_figures(stats_dir: Path, out_dir: Path) -> dict[str, Any]:
    """Draw every figure the data allows; return the manifest (also written as JSON)."""
    need = [stats_dir / n for n in ("outcomes.csv", "likert_answers.csv", "participants.json")]
    for path in need:
        if not path.is_file():
            raise UserError(f"{path}: missing; run `python -m analysis stats` (make stats) "
                            "first")
    out = pd.read_csv(need[0])
    likert = pd.read_csv(need[1])
    info = read_json(need[2])
    figures, skipped = [], []
    for source in schema.SOURCES:
        o = out[out["source"] == source]
        if o.empty and source not in schema.EXPECTED_SOURCES:
            continue  # no example folder was added
        if o.empty:
            for kind in ("durations", "learning", "likert"):
                skipped.append({"kind": kind, "source": source,
                                "reason": f"no {source} participants"})
            continue
        path = _save(durations_figure(o, source), out_dir / f"study_durations_{source}.png")
        figures.append({"kind": "durations", "source": source, "path": path.name,
                        "caption": "Mean duration (left) and mean duration per atomic movement "
                                   "(right) per task and mapping, ± SD; black ticks are "
                                   "medians, dots participants."})
        path = _save(learning_figure(o, info.get(source, []), source),
                     out_dir / f"study_learning_{source}.png")
        figures.append({"kind": "learning", "source": source, "path": path.name,
                        "caption": "Each participant's duration per atomic movement in "
                                   "session order; red rings: tasks needing more than one "
                                   "attempt."})
        lk = likert[likert["source"] == source]
        if lk.empty:
            reason = ("the paper does not publish its participants' Likert answers" if
                      source == "real" else "no simulated Likert answers")
            skipped.append({"kind": "likert", "source": source,
                            "reason": f"no Likert answers: {reason}"})
        else:
            path = _save(likert_figure(lk, source), out_dir / f"study_likert_{source}.png")
            figures.append({"kind": "likert", "source": source, "path": path.name,
                            "caption": "Likert answers by mapping (box: quartiles, line: "
                                       "median, dots: participants)" +
                                       (", simulated by the response model." if
                                        source == "simulated" else ".")})
    manifest = {"figures": figures, "skipped": skipped}
    write_json(out_dir / "study_figures.json", manifest)
    return manifest


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--stats", type=Path, default=Path("reports/stats"),
                        help="output folder of the stats stage (default reports/stats)")
    parser.add_argument("--out", type=Path, default=Path("reports/figures"),
                        help="figure folder (default reports/figures)")


def run(args: argparse.Namespace) -> int:
    outputs.claim_dir(args.out, "analysis figures", inputs=[args.stats])
    manifest = make_figures(args.stats, args.out)
    for f in manifest["figures"]:
        print(f"wrote {args.out / f['path']}")
    for s in manifest["skipped"]:
        print(f"skipped {s['kind']} ({s['source']}): {s['reason']}")
    return 0
