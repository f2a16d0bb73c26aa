"""Study statistics: per-task summaries, the paper's t-test and Table 4 rows, paired tests.

``python -m analysis stats`` reads the real and the simulated participants and writes
``reports/stats/{participants.json, outcomes.csv, likert_answers.csv, summary.json,
paper.json, paired.json, likert.json, config.json}``. Real and simulated sources are
analysed separately, never pooled.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Final, Literal

import numpy as np
import pandas as pd
from pydantic import BaseModel, ConfigDict, Field, ValidationError
from scipy import optimize, stats

from analysis import paper_vs_run, schema
from analysis.participants import (
    REAL_ROOT,
    ROOT_SOURCE,
    SIMULATED_ROOT,
    Participant,
    likert_frame,
    load_root,
    natural_key,
    trials_frame,
)
from study import outputs
from study.atomic import atomic_path, write_json
from study.errors import UserError
from study.jsonio import read_json

REFERENCE_FILE: Final[Path] = Path(__file__).with_name("paper_reference.json")
NA, TPS = schema.MAPPINGS
DIFF: Final[str] = "TPS-PM minus NA-PM"  # sign convention of every paired difference


@dataclass(frozen=True)
class StatsConfig:
    """Settings of the statistics stage (saved as reports/stats/config.json)."""

    alpha: float = 0.05  # two-sided significance level of every test
    ci: float = 0.95  # confidence level of effect-size intervals
    power: float = 0.80  # target power of the sample-size analysis
    medium_d: float = 0.5  # "medium" standardized effect (Cohen 1988) for the power analysis
    bf_prior_r: float = 0.707  # scale of the JZS Cauchy prior of the Bayes factor (default)
    match_tol: float = 0.05  # a printed 1-decimal value matches x if |x - printed| <= tol


Text = Annotated[str, Field(max_length=4096)]


class RunInfo(BaseModel):
    """``run.json``, the run record Make writes (mk/report.mk ``RUN_INFO_TEXT``): which data
    and profile made the results, and the stages it skipped (each list ends with null)."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    dataset: Literal["synthetic", "user"]
    episodes: Text  # the episodes folder
    calibration: Text  # the calibration sessions folder
    profile: Text
    seed: Text | int
    skipped: Annotated[list[Text | None], Field(max_length=64)] = []
    skipped_stages: Annotated[list[Text | None], Field(max_length=64)] = []


def read_run_info(path: Path) -> dict[str, Any]:
    """``--run-info``: the run record, read within study.jsonio's bounds and checked against
    :class:`RunInfo`; anything else is one UserError line naming the file."""
    try:
        raw = read_json(path)
    except UserError as exc:
        raise UserError(f"--run-info {exc}") from None
    if not isinstance(raw, dict):
        raise UserError(f"--run-info {path}: expected a JSON object (the run.json Make "
                        f"writes), got {type(raw).__name__}")
    try:
        return RunInfo.model_validate(raw).model_dump()
    except ValidationError as exc:
        err = exc.errors(include_url=False)[0]
        where = ".".join(str(p) for p in err["loc"]) or "(object)"
        raise UserError(f"--run-info {path}: {where}: {err['msg']}; expected the run.json "
                        "that Make writes (dataset, episodes, calibration, profile, seed, "
                        "skipped, skipped_stages)") from None


def load_reference(path: Path = REFERENCE_FILE) -> dict[str, Any]:
    """The paper's published numbers (a reference to compare with, not data)."""
    return json.loads(Path(path).read_text(encoding="utf-8"))


# --------------------------------------------------------------------------- outcomes

def outcomes(trials: pd.DataFrame) -> pd.DataFrame:
    """One row per participant, task and mapping from tidy trials.

    Returns participant, source, task, mapping, attempts, failures, completed (bool),
    duration_s (the timed success, s; NaN if all attempts failed), atm (minimum atomic
    movements of the task) and per_atm (duration_s / atm, s per atomic movement).
    """
    cols = ["participant", "source", "task", "mapping", "attempts", "failures", "completed",
            "duration_s", "atm", "per_atm"]
    if trials.empty:
        return pd.DataFrame(columns=cols)
    keys = ["participant", "source", "task", "mapping"]
    succ = trials[trials["outcome"] == "success"].set_index(keys)["duration_s"]
    g = trials.groupby(keys, sort=False)
    out = pd.DataFrame({"attempts": g["attempt"].max(),
                        "failures": g["outcome"].agg(lambda s: int((s == "fail").sum()))})
    out["duration_s"] = succ.reindex(out.index)
    out = out.reset_index()
    out["completed"] = out["duration_s"].notna()
    out["atm"] = out["task"].map(schema.ATOMIC_MOVES).astype("int64")
    out["per_atm"] = out["duration_s"] / out["atm"]
    order = {m: i for i, m in enumerate(schema.MAPPINGS)}
    keys = {"participant": natural_key, "mapping": order.__getitem__}
    out = out.sort_values(["source", "participant", "mapping", "task"],
                          key=lambda s: s.map(keys[s.name]) if s.name in keys else s)
    return out[cols].reset_index(drop=True)


def _f(x: Any) -> float | None:
    """JSON-friendly float: NaN and inf become None."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def describe(out: pd.DataFrame) -> list[dict[str, Any]]:
    """Per task and mapping of one source: n, mean, median, std (ddof 1), failures, per atm."""
    rows = []
    for (task, mapping), g in out.groupby(["task", "mapping"], sort=True):
        d = g["duration_s"].dropna()
        atm = schema.ATOMIC_MOVES[int(task)]
        rows.append({
            "task": int(task), "mapping": mapping, "n_participants": int(len(g)),
            "n_completed": int(len(d)), "mean_s": _f(d.mean()), "median_s": _f(d.median()),
            "std_s": _f(d.std(ddof=1)), "min_s": _f(d.min()), "max_s": _f(d.max()),
            "failures": int(g["failures"].sum()),
            "participants_with_failure": int((g["failures"] > 0).sum()),
            "atm": atm, "mean_per_atm": _f(d.mean() / atm), "median_per_atm": _f(d.median() / atm),
            "std_per_atm": _f(d.std(ddof=1) / atm),
        })
    return rows


# --------------------------------------------------------------------------- the paper

def _per_task(out: pd.DataFrame, agg: str, divide: bool) -> dict[str, np.ndarray]:
    """mapping -> (5,) per-task aggregate of the timed successes (optionally / atm)."""
    col = "per_atm" if divide else "duration_s"
    res = {}
    for mapping in schema.MAPPINGS:
        g = out[out["mapping"] == mapping].groupby("task")[col]
        res[mapping] = g.agg(agg).reindex(list(schema.TASKS)).to_numpy(float)
    return res


def _paired_cells(out: pd.DataFrame, col: str) -> pd.DataFrame:
    """participant x task table of ``col`` per mapping (columns NA-PM, TPS-PM), complete pairs."""
    wide = out.pivot_table(index=["participant", "task"], columns="mapping", values=col)
    return wide.reindex(columns=list(schema.MAPPINGS)).dropna()


def ttest_candidates(out: pd.DataFrame, paper_p: float) -> list[dict[str, Any]]:
    """Every reading of "a two-sample t-test over duration/atomics" tried on the data.

    Returns one record per (quantity, test) with t, dof, p and whether p agrees with the
    paper's value to 3 decimals (truncated or rounded).
    """
    qty: dict[str, tuple[np.ndarray, np.ndarray, str]] = {}
    med = _per_task(out, "median", True)
    mean = _per_task(out, "mean", True)
    qty["per-task median duration / atm (5 values per mapping; Table 4 'mean/atm' unrounded)"] \
        = (med[NA], med[TPS], "task")
    qty["per-task median / atm rounded to 1 decimal (Table 4 'mean/atm' as printed)"] \
        = (np.round(med[NA], 1), np.round(med[TPS], 1), "task")
    qty["per-task mean duration / atm (5 values per mapping)"] = (mean[NA], mean[TPS], "task")
    raw_med, raw_mean = _per_task(out, "median", False), _per_task(out, "mean", False)
    qty["per-task median duration (5 values per mapping)"] = (raw_med[NA], raw_med[TPS], "task")
    qty["per-task mean duration (5 values per mapping)"] = (raw_mean[NA], raw_mean[TPS], "task")
    cells = _paired_cells(out, "per_atm")
    qty["every participant x task duration / atm (25 values per mapping)"] = (
        cells[NA].to_numpy(), cells[TPS].to_numpy(), "cell")
    dur = _paired_cells(out, "duration_s")
    qty["every participant x task duration (25 values per mapping)"] = (
        dur[NA].to_numpy(), dur[TPS].to_numpy(), "cell")
    per_p = cells.groupby(level="participant").mean()
    qty["per-participant mean of duration / atm over tasks (5 values per mapping)"] = (
        per_p[NA].to_numpy(), per_p[TPS].to_numpy(), "participant")
    recs = []
    for name, (a, b, unit) in qty.items():
        a, b = a[np.isfinite(a)], b[np.isfinite(b)]
        tests = {"Student two-sample (pooled variance)": stats.ttest_ind(a, b, equal_var=True),
                 "Welch two-sample": stats.ttest_ind(a, b, equal_var=False)}
        if unit != "task" or len(a) == len(b):
            tests["paired"] = stats.ttest_rel(a, b) if len(a) == len(b) else None
        for test, r in tests.items():
            if r is None or len(a) < 2 or len(b) < 2:
                continue
            p = float(r.pvalue)
            recs.append({"quantity": name, "unit": unit, "test": test, "n": [len(a), len(b)],
                         "t": _f(r.statistic), "dof": _f(r.df), "p": _f(p),
                         "p_3dp_truncated": math.floor(p * 1000) / 1000,
                         "p_3dp_rounded": round(p, 3),
                         "reproduces_paper": bool(abs(p - paper_p) < 1e-3 and
                                                  math.floor(p * 1000) / 1000 == paper_p)})
    return recs


def paper_ttest(out: pd.DataFrame) -> dict[str, Any]:
    """The t-test that reproduces the paper's p = 0.899 (see ``ttest_candidates``).

    Student's two-sample t-test (pooled variance, dof 8) between the five per-task values
    median(duration of the timed success) / atm of NA-PM and of TPS-PM: the "mean/atm" row of
    Table 4 before rounding, the tasks treated as independent samples.
    """
    med = _per_task(out, "median", True)
    r = stats.ttest_ind(med[NA], med[TPS], equal_var=True)
    return {"t": _f(r.statistic), "dof": _f(r.df), "p": _f(r.pvalue),
            "quantity": "per-task median duration / atm, 5 values per mapping (Table 4 "
                        "'mean/atm' row before rounding)",
            "test": "Student two-sample t-test, pooled variance, two-sided",
            "values": {NA: med[NA].tolist(), TPS: med[TPS].tolist()}}


def table4_rows(out: pd.DataFrame, ref: dict[str, Any], tol: float) -> dict[str, Any]:
    """Recompute every summary row of Table 4 and compare it with the printed one.

    For each printed row, several statistics are computed per task and mapping; a cell
    agrees with a statistic when |statistic - printed| <= tol (1-decimal printing). The row's
    verdict names the statistic that matches every cell, and whether it is the row's label.
    """
    candidates = {
        "mean": {"mean": ("mean", False), "median": ("median", False)},
        "std": {"std (ddof=1, sample)": ("std1", False), "std (ddof=0, population)":
                ("std0", False)},
        "atm": {"minimum atomic movements (section 7.2)": ("atm", False)},
        "mean/atm": {"mean/atm": ("mean", True), "median/atm": ("median", True)},
    }
    label_stat = {"mean": "mean", "std": "std (ddof=1, sample)",
                  "atm": "minimum atomic movements (section 7.2)", "mean/atm": "mean/atm"}
    values: dict[str, dict[str, np.ndarray]] = {}
    for mapping in schema.MAPPINGS:
        g = out[out["mapping"] == mapping].groupby("task")["duration_s"]
        tasks = list(schema.TASKS)
        values[mapping] = {
            "mean": g.mean().reindex(tasks).to_numpy(float),
            "median": g.median().reindex(tasks).to_numpy(float),
            "std1": g.std(ddof=1).reindex(tasks).to_numpy(float),
            "std0": g.std(ddof=0).reindex(tasks).to_numpy(float),
            "atm": np.array([schema.ATOMIC_MOVES[t] for t in tasks], float)}
    atm = values[NA]["atm"]
    res: dict[str, Any] = {}
    for row, printed in ref["table4"]["rows"].items():
        stats_out: dict[str, Any] = {}
        for stat_name, (key, divide) in candidates[row].items():
            cells = []
            for mapping in schema.MAPPINGS:
                calc = values[mapping][key] / (atm if divide else 1.0)
                for task, p_val, c_val in zip(schema.TASKS, printed[mapping], calc, strict=True):
                    cells.append({"mapping": mapping, "task": task, "printed": p_val,
                                  "computed": _f(c_val),
                                  "agrees": bool(abs(c_val - p_val) <= tol + 1e-9)})
            stats_out[stat_name] = {"cells": cells,
                                    "n_agree": sum(c["agrees"] for c in cells),
                                    "n_cells": len(cells)}
        full = [s for s, v in stats_out.items() if v["n_agree"] == v["n_cells"]]
        label = label_stat[row]
        if label in full:
            verdict = f"agrees: every cell is the {label} of the data"
        elif full:
            verdict = (f"differs from its label: the printed row is the {full[0]} "
                       f"(every cell), the {label} matches {stats_out[label]['n_agree']} of "
                       f"{stats_out[label]['n_cells']} cells")
        else:
            best = max(stats_out, key=lambda s: stats_out[s]["n_agree"])
            verdict = (f"differs: no statistic matches every cell (best: {best}, "
                       f"{stats_out[best]['n_agree']} of {stats_out[best]['n_cells']})")
        res[row] = {"label_statistic": label, "matching_statistics": full,
                    "agrees_with_label": label in full, "verdict": verdict,
                    "statistics": stats_out}
    return res


def paper_section(out: pd.DataFrame, ref: dict[str, Any], cfg: StatsConfig) -> dict[str, Any]:
    """paper_ttest, all t-test candidates and the Table 4 row comparison, for the paper's ids."""
    ids = ref["table4"]["participants"]
    have = sorted(set(out["participant"]) & set(ids), key=ids.index)
    if have != ids:
        return {"status": "missing", "reason": f"the paper's participants {', '.join(ids)} are "
                f"not all in the real dataset (found: {', '.join(have) or 'none'})"}
    sub = out[out["participant"].isin(ids)]
    paper_p = ref["ttest"]["p"]
    pt = paper_ttest(sub)
    pt["paper_p"] = paper_p
    pt["reproduces_paper"] = bool(abs(pt["p"] - paper_p) < 1e-3 and
                                  math.floor(pt["p"] * 1000) / 1000 == paper_p)
    if pt["reproduces_paper"]:
        pt["note"] = (f"p = {pt['p']:.5f}: the paper's {paper_p} is this value truncated to 3 "
                      f"decimals (rounding gives {round(pt['p'], 3):.3f})")
    else:
        pt["note"] = (f"p = {pt['p']:.5f} does not reproduce the paper's {paper_p} (neither "
                      "truncated nor rounded to 3 decimals)")
    return {"status": "ok", "participants": ids, "paper_ttest": pt,
            "ttest_candidates": ttest_candidates(sub, paper_p),
            "table4_rows": table4_rows(sub, ref, cfg.match_tol)}


# --------------------------------------------------------------------------- paired

def dz_ci(t: float, n: int, level: float) -> tuple[float, float]:
    """Exact CI of Cohen's d_z = t / sqrt(n) by inverting the noncentral t distribution.

    Computed here because pingouin's paired ``cohen_d`` is d_av and its ``compute_esci``
    uses a normal approximation, poor at n = 5.
    """
    df = n - 1
    lo_q, hi_q = (1 + level) / 2, (1 - level) / 2

    def solve(q: float) -> float:
        f = lambda nc: stats.nct.cdf(t, df, nc) - q  # noqa: E731
        # cdf falls with nc; widen the bracket until it holds the root (nct.cdf turns NaN
        # far out in the tails, so grow it step by step instead of starting wide).
        for width in (4.0, 8.0, 16.0, 32.0, 64.0, 128.0):
            lo, hi = t - width, t + width
            flo, fhi = f(lo), f(hi)
            if np.isfinite(flo) and np.isfinite(fhi) and flo > 0 > fhi:
                return float(optimize.brentq(f, lo, hi))
        return math.nan

    return solve(lo_q) / math.sqrt(n), solve(hi_q) / math.sqrt(n)


def paired_test(na: np.ndarray, tps: np.ndarray, cfg: StatsConfig) -> dict[str, Any]:
    """Paired t-test, Wilcoxon signed-rank, d_z with exact CI and JZS Bayes factor.

    na, tps: (n,) matched values (same participants, same order). Differences TPS - NA.
    """
    import pingouin as pg  # heavy import, only when testing

    n = int(len(na))
    d = tps - na
    res: dict[str, Any] = {"n": n, "difference": DIFF, "mean_na": _f(na.mean()) if n else None,
                           "mean_tps": _f(tps.mean()) if n else None,
                           "mean_diff": _f(d.mean()) if n else None,
                           "median_diff": _f(np.median(d)) if n else None}
    if n < 3 or np.allclose(d, d[0]):
        res["status"] = f"not testable (n = {n} complete pairs, or constant differences)"
        return res
    tt = stats.ttest_rel(tps, na)
    t, dof, p = float(tt.statistic), float(tt.df), float(tt.pvalue)
    ci = [float(x) for x in tt.confidence_interval(cfg.ci)]
    dz = float(d.mean() / d.std(ddof=1))
    lo, hi = dz_ci(t, n, cfg.ci)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy warns that n is small for the exact test
        w = stats.wilcoxon(tps, na)
    res.update({
        "status": "ok",
        "ttest": {"t": _f(t), "dof": _f(dof), "p": _f(p), "mean_diff_ci": ci},
        "wilcoxon": {"W": _f(w.statistic), "p": _f(w.pvalue),
                     "min_attainable_p": _f(2.0 / 2 ** n)},
        "effect": {"dz": _f(dz), "dz_ci": [_f(lo), _f(hi)], "ci_level": cfg.ci,
                   "d_av": _f(pg.compute_effsize(tps, na, paired=True, eftype="cohen"))},
        "bf10": _f(pg.bayesfactor_ttest(t, n, paired=True, r=cfg.bf_prior_r)),
    })
    return res


def _holm(results: list[dict[str, Any]], key: str) -> None:
    """Add Holm-adjusted p values (across tasks) to results[i][key]['p_holm']."""
    import pingouin as pg

    idx = [i for i, r in enumerate(results) if r.get("status") == "ok"]
    if not idx:
        return
    p = [results[i][key]["p"] for i in idx]
    _, adj = pg.multicomp(p, method="holm")
    for i, a in zip(idx, adj, strict=True):
        results[i][key]["p_holm"] = _f(a)


def power_analysis(dz: float | None, cfg: StatsConfig) -> dict[str, Any]:
    """Participants needed for ``cfg.power`` at the observed d_z and at a medium effect."""
    from statsmodels.stats.power import TTestIndPower, TTestPower

    def n_paired(effect: float) -> float | None:
        if effect is None or not math.isfinite(effect) or abs(effect) < 1e-3:
            return None
        try:
            return float(TTestPower().solve_power(effect_size=abs(effect), alpha=cfg.alpha,
                                                  power=cfg.power, alternative="two-sided"))
        except (ValueError, RuntimeError):
            return None

    obs = n_paired(dz) if dz is not None else None
    med = n_paired(cfg.medium_d)
    ind = float(TTestIndPower().solve_power(effect_size=cfg.medium_d, alpha=cfg.alpha,
                                            power=cfg.power, alternative="two-sided"))
    return {"alpha": cfg.alpha, "power": cfg.power, "observed_dz": _f(dz),
            "n_paired_at_observed": None if obs is None else math.ceil(obs),
            "n_paired_at_observed_note": None if obs is not None else
            "observed effect too close to 0 for a finite sample size",
            "medium_d": cfg.medium_d, "n_paired_at_medium": math.ceil(med),
            "n_per_group_independent_at_medium": math.ceil(ind)}


def paired_section(out: pd.DataFrame, cfg: StatsConfig) -> dict[str, Any]:
    """Within-subject analysis of one source: per task, overall, failures and power."""
    tasks = []
    for task in schema.TASKS:
        cells = _paired_cells(out[out["task"] == task], "duration_s")
        r = paired_test(cells[NA].to_numpy(), cells[TPS].to_numpy(), cfg)
        r["task"] = task
        r["participants"] = list(cells.index.get_level_values("participant"))
        r["quantity"] = "duration of the timed success (s)"
        tasks.append(r)
    _holm(tasks, "ttest")
    _holm(tasks, "wilcoxon")
    cells = _paired_cells(out, "per_atm")
    per_p = cells.groupby(level="participant").mean()
    overall = paired_test(per_p[NA].to_numpy(), per_p[TPS].to_numpy(), cfg)
    overall["quantity"] = ("per participant: mean over tasks of duration / atm (s per atomic "
                           "movement), tasks completed with both mappings")
    overall["participants"] = list(per_p.index)
    fails = out.pivot_table(index="participant", columns="mapping", values="failures",
                            aggfunc="sum").reindex(columns=list(schema.MAPPINGS)).dropna()
    failures = paired_test(fails[NA].to_numpy(float), fails[TPS].to_numpy(float), cfg)
    failures["quantity"] = "failed attempts per participant over the five tasks"
    dz = overall.get("effect", {}).get("dz")
    return {"tasks": tasks, "overall": overall, "failures": failures,
            "power": power_analysis(dz, cfg), "sign": DIFF}


# --------------------------------------------------------------------------- Likert

def likert_section(likert: pd.DataFrame, participants: list[Participant]) -> dict[str, Any]:
    """Medians, IQR and Wilcoxon between mappings per question, for one source."""
    without = [p.id for p in participants if not p.has_likert]
    if likert.empty:
        return {"status": "absent", "participants_without_likert": without,
                "reason": "no participant of this source has a likert.csv"}
    res: dict[str, Any] = {"status": "ok", "participants_without_likert": without,
                           "questions": {}}
    for q in schema.QUESTIONS:
        sub = likert[likert["question"] == q]
        per: dict[str, Any] = {}
        for mapping in schema.MAPPINGS:
            a = sub[sub["mapping"] == mapping]["answer"].astype(float)
            per[mapping] = {"n": int(len(a)), "median": _f(a.median()),
                            "q1": _f(a.quantile(0.25)), "q3": _f(a.quantile(0.75)),
                            "iqr": _f(a.quantile(0.75) - a.quantile(0.25)),
                            "counts": {str(k): int((a == k).sum()) for k in range(1, 6)}}
        wide = sub.pivot_table(index="participant", columns="mapping",
                               values="answer").reindex(columns=list(schema.MAPPINGS)).dropna()
        d = wide[TPS] - wide[NA]
        test: dict[str, Any] = {"n_pairs": int(len(wide)), "difference": DIFF}
        if len(wide) >= 3 and (d != 0).any():
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                w = stats.wilcoxon(wide[TPS], wide[NA])
            test.update({"status": "ok", "W": _f(w.statistic), "p": _f(w.pvalue),
                         "median_diff": _f(d.median())})
        else:
            test["status"] = "not testable (fewer than 3 pairs or no difference)"
        per["wilcoxon"] = test
        res["questions"][q] = per
    return res


# --------------------------------------------------------------------------- stage

def _digest(participants: list[Participant]) -> dict[str, str]:
    """sha256 of each participant's files, so a stats file names the data it came from."""
    out = {}
    for p in participants:
        h = hashlib.sha256()
        for f in sorted(p.folder.iterdir()):
            if f.is_file() and not f.name.startswith("."):
                h.update(f.name.encode() + b"\0" + f.read_bytes())
        out[p.id] = h.hexdigest()[:16]
    return out


def cohort_info(participants: list[Participant]) -> list[dict[str, Any]]:
    """What the report's dataset summary shows of each participant (no trial data)."""
    return [{"id": p.id, "source": p.info.source, "provenance": p.info.provenance,
             "mapping_order": list(p.info.mapping_order or []),
             "n_trials": int(len(p.trials)),
             "n_failures": int((p.trials["outcome"] == "fail").sum()),
             "tasks": sorted({int(t) for t in p.trials["task"]}),
             "n_likert": int(len(p.likert)), "free_text": sorted(p.info.free_text),
             "calibration": p.info.calibration, "notes": p.info.notes} for p in participants]


def compute(real: list[Participant], simulated: list[Participant],
            cfg: StatsConfig = StatsConfig(), ref: dict[str, Any] | None = None,
            classifier: Path | None = None, run_info: Path | None = None,
            example: list[Participant] | None = None) -> dict[str, Any]:
    """All statistics as JSON-ready dicts keyed by output file stem, plus the outcomes table.

    One cohort per source (``schema.SOURCES``), each analysed on its own: the real and
    simulated participants, and the invented example folders, if any were added.
    """
    ref = ref or load_reference()
    if run_info is not None:
        read_run_info(run_info)  # a bad --run-info is refused before anything is computed
    cohorts = {"real": real, "simulated": simulated, "example": example or []}
    outs = {s: outcomes(trials_frame(ps)) for s, ps in cohorts.items()}
    summary, paired, likert = {}, {}, {}
    for source, ps in cohorts.items():
        if not ps:
            msg = {"status": "missing", "reason": f"no {source} participants found"}
            summary[source] = paired[source] = likert[source] = msg
            continue
        out = outs[source]
        summary[source] = {"status": "ok", "participants": [p.id for p in ps],
                           "rows": describe(out)}
        paired[source] = {"status": "ok", **paired_section(out, cfg)}
        likert[source] = likert_section(likert_frame(ps), ps)
    if real and likert["real"]["status"] == "absent":
        likert["real"]["reason"] = ("no real participant has Likert answers: the paper does "
                                    "not publish its participants' Q1/Q2 answers (boxplots "
                                    "only), and none were invented")
    paper = (paper_section(outs["real"], ref, cfg) if real else
             {"status": "missing", "reason": "no real participants found"})
    from analysis.models import models_section  # mixed and ordinal models (models.json)

    everyone = [p for ps in cohorts.values() for p in ps]
    lk = likert_frame(everyone)
    models = models_section(outs, {s: lk[lk["source"] == s] if "source" in lk else lk.iloc[:0]
                                   for s in cohorts})
    vs_run = paper_vs_run.build(paper, likert, [p.id for p in real + cohorts["example"]],
                                classifier, ref, run_info)
    return {
        "summary": summary, "paired": paired, "likert": likert, "paper": paper,
        "models": models, "paper_vs_run": vs_run,
        "config": {**dataclasses.asdict(cfg),
                   "inputs": {s: _digest(ps) for s, ps in cohorts.items()}},
        "participants": {s: cohort_info(ps) for s, ps in cohorts.items()},
        "outcomes": pd.concat([o for o in outs.values() if not o.empty] or [outs["real"]],
                              ignore_index=True),
        "likert_answers": lk,
    }


def write(results: dict[str, Any], out_dir: Path) -> list[Path]:
    """Write the JSON files and outcomes.csv atomically; return their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for stem in ("participants", "summary", "paired", "likert", "paper", "paper_vs_run",
                 "config", "models"):
        path = out_dir / f"{stem}.json"
        write_json(path, results[stem])
        paths.append(path)
    for stem in ("outcomes", "likert_answers"):
        path = out_dir / f"{stem}.csv"
        with atomic_path(path, suffix=".csv") as tmp:
            results[stem].to_csv(tmp, index=False)
        paths.append(path)
    return paths


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--real", type=Path, default=REAL_ROOT,
                        help=f"root of the recorded participants: source real, or example "
                             f"for an invented folder (default {REAL_ROOT})")
    parser.add_argument("--simulated", type=Path, default=SIMULATED_ROOT,
                        help=f"root of the simulated participants (default {SIMULATED_ROOT})")
    parser.add_argument("--classifier", type=Path, default=None,
                        help="the classifier stage's classifier_summary.json, for the paper "
                             "vs run record (absent: its rows say missing)")
    parser.add_argument("--run-info", type=Path, default=None,
                        help="run.json written by Make (which episodes the classifier used)")
    parser.add_argument("--out", type=Path, default=Path("reports/stats"),
                        help="output folder (default reports/stats)")


def run(args: argparse.Namespace) -> int:
    if args.run_info is not None:
        read_run_info(args.run_info)  # refused before the participants are read
    outputs.claim_dir(args.out, "analysis stats", inputs=[args.real, args.simulated])
    recorded = load_root(args.real, source=ROOT_SOURCE[REAL_ROOT])
    simulated = load_root(args.simulated, source=ROOT_SOURCE[SIMULATED_ROOT])
    if not recorded and not simulated:
        raise UserError(f"no participants under {args.real} or {args.simulated}: expected "
                        "folders <id>/participant.json (see docs/study.md)")
    real = [p for p in recorded if p.info.source == "real"]
    example = [p for p in recorded if p.info.source == "example"]
    results = compute(real, simulated, classifier=args.classifier, run_info=args.run_info,
                      example=example)
    for path in write(results, args.out):
        print(f"wrote {path}")
    paper = results["paper"]
    if paper["status"] == "ok":
        pt = paper["paper_ttest"]
        print(f"paper t-test: t = {pt['t']:.4f}, dof = {pt['dof']:.0f}, p = {pt['p']:.5f} "
              f"(paper: {pt['paper_p']}; "
              f"{'reproduced' if pt['reproduces_paper'] else 'NOT reproduced'})")
    return 0
