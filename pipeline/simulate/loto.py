"""The participant model fitted on both mappings jointly, and its leave-one-task-out test.

:func:`joint_fit` ranks θ of the TPS-PM grid by the summed likelihood of both mappings' paper
timings, spreads and failures; :func:`leave_one_task_out` fits on four tasks and predicts the
fifth's paired TPS-PM − NA-PM difference (s/atm), judged against
:func:`difference_half_width` (and how often that rule passes a correct model:
:mod:`pipeline.simulate.hitrule`); :func:`failures_by_task` compares failed attempts per task.

Method: docs/simulation.md, *Fitting the participant model to the paper* ("Joint fit and
leave one task out", "Failures per task").
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pipeline.simulate.config import FitConfig
from pipeline.simulate.fit import (
    ATM,
    COHORT_N,
    TASK_IDS,
    Pool,
    cohort_log_sds,
    cohort_medians,
    log_sd,
    order_stat_quantiles,
    quietly,
    synthetic_loglik,
    theta_grid,
)
from pipeline.simulate.hitrule import allowed_upper, rule_power
from pipeline.simulate.tasks import MAX_ATTEMPTS

MAPS = ("NA-PM", "TPS-PM")


def _per_atm(sessions: list[dict[str, Any]]) -> np.ndarray:
    """(pool, 5) s per atomic movement of the sessions' timed successes (NaN: none)."""
    return np.array([s["duration_s"] for s in sessions], float) / [ATM[t] for t in TASK_IDS]


def difference_half_width(diffs: Any, n: int = COHORT_N, level: float = 0.95) -> float:
    """Half-width (s/atm) of the ``level`` interval of the median of n paired differences
    drawn from a normal population with the SD (ddof 1) of ``diffs``; NaN below two."""
    d = np.asarray(diffs, float)
    d = d[np.isfinite(d)]
    if len(d) < 2:
        return math.nan
    lo, hi = order_stat_quantiles(n, level)
    return float(d.std(ddof=1) * (hi - lo) / 2)


def paper_differences(targets: dict[str, Any]) -> list[list[float]]:
    """Per task the paper's per-person TPS-PM − NA-PM s/atm (people in the same order under
    both mappings: :func:`pipeline.simulate.fit.paper_targets` groups by participant)."""
    na, tps = targets["NA-PM"]["per_person_atm"], targets["TPS-PM"]["per_person_atm"]
    return [(np.asarray(b, float) - np.asarray(a, float)).tolist() for a, b in
            zip(na, tps, strict=True)]


def paired_cohorts(na: list[dict[str, Any]], tps: list[dict[str, Any]], n_cohorts: int,
                   rng: np.random.Generator) -> dict[str, np.ndarray]:
    """(n_cohorts, 5 tasks) per resampled cohort of 5 (the same people under both
    mappings): median/atm of each mapping, median of the paired difference, and
    ``overall``: (n_cohorts,) the mean paired difference over the people and tasks."""
    A, B = _per_atm(na), _per_atm(tps)
    idx = rng.integers(0, len(A), (n_cohorts, COHORT_N))
    a, b = A[idx], B[idx]  # (cohorts, 5 people, 5 tasks)
    return {"NA-PM": quietly(lambda x: np.nanmedian(x, axis=1), a),
            "TPS-PM": quietly(lambda x: np.nanmedian(x, axis=1), b),
            "diff": quietly(lambda x: np.nanmedian(x, axis=1), b - a),
            "overall": quietly(lambda x: np.nanmean(x, axis=(1, 2)), b - a)}


def paper_paired_log_sds(targets: dict[str, Any]) -> np.ndarray:
    """(5,) per task the SD (ddof 1) over the paper's people of log(TPS-PM / NA-PM) s/atm:
    how much people differ in which mapping suits them."""
    na, tps = targets["NA-PM"]["per_person_atm"], targets["TPS-PM"]["per_person_atm"]
    return np.array([quietly(lambda x: np.nanstd(x, ddof=1), np.log(np.asarray(b, float))
                             - np.log(np.asarray(a, float)))
                     for a, b in zip(na, tps, strict=True)], float)


def paired_log_sds(na: list[dict[str, Any]], tps: list[dict[str, Any]], n_cohorts: int,
                   rng: np.random.Generator) -> np.ndarray:
    """(n_cohorts, 5) the same SD in cohorts of 5 resampled from the pool (the same people
    under both mappings); NaN below two people with both tasks done."""
    r = np.log(_per_atm(tps)) - np.log(_per_atm(na))  # (pool, 5)
    idx = rng.integers(0, len(r), (n_cohorts, COHORT_N))
    return quietly(lambda x: np.nanstd(x, axis=1, ddof=1), r[idx])


def _interval(x: np.ndarray) -> tuple[float, float, float]:
    x = x[np.isfinite(x)]
    if not len(x):
        return math.nan, math.nan, math.nan
    lo, mid, hi = np.percentile(x, [2.5, 50, 97.5])
    return float(lo), float(mid), float(hi)


def joint_loglik(targets: dict[str, Any], sessions: dict[str, list[dict[str, Any]]],
                 tasks: tuple[int, ...], fc: FitConfig) -> float:
    """Summed log likelihood of both mappings' paper values on ``tasks`` only: timings,
    between-person spreads, failed attempts, and the spread of the paired log ratio TPS-PM /
    NA-PM (the other tasks' values are not read)."""
    cols = [TASK_IDS.index(t) for t in tasks]
    paired = paired_log_sds(sessions["NA-PM"], sessions["TPS-PM"], fc.cohorts,
                            np.random.default_rng(fc.seed + 1))[:, cols]
    ll = synthetic_loglik(paper_paired_log_sds(targets)[cols], paired)
    for m in MAPS:
        tg, sess = targets[m], sessions[m]
        y = np.array(tg["median_per_atm"])[cols]
        y_sd = np.array([log_sd(tg["per_person_atm"][i]) for i in cols])
        sims = cohort_medians(sess, fc.cohorts, np.random.default_rng(fc.seed))[:, cols]
        sds = cohort_log_sds(sess, fc.cohorts, np.random.default_rng(fc.seed))[:, cols]
        failed = int(sum(tg["failures"][i] for i in cols))
        attempts = int(sum(tg["attempts"][i] for i in cols))
        f = sum(s["failures"][i] for s in sess for i in cols)
        n = f + sum(int(np.isfinite(s["duration_s"][i])) for s in sess for i in cols)
        p = (f + 0.5) / (n + 1.0)  # Jeffreys, as pipeline.simulate.fit.failure_loglik
        ll += (synthetic_loglik(y, sims) + synthetic_loglik(y_sd, sds)
               + failed * math.log(p) + (attempts - failed) * math.log(1.0 - p))
    return float(ll)


def joint_fit(targets: dict[str, Any], pool: Pool, fc: FitConfig, tasks: tuple[int, ...]
              ) -> tuple[dict[str, float], float, dict[str, list[dict[str, Any]]]]:
    """(θ̂, log likelihood, sessions of both mappings at θ̂) fitted on ``tasks``."""
    best: tuple[float, dict[str, float], dict[str, list[dict[str, Any]]]] | None = None
    for theta in theta_grid(fc, "TPS-PM"):
        sess = {m: pool.run(theta, m) for m in MAPS}
        ll = joint_loglik(targets, sess, tasks, fc)
        if best is None or ll > best[0]:
            best = (ll, theta, sess)
    assert best is not None
    return best[1], best[0], best[2]


def overall_effect(targets: dict[str, Any], sessions: dict[str, list[dict[str, Any]]],
                   fc: FitConfig) -> dict[str, Any]:
    """The paper's mean paired TPS-PM − NA-PM s/atm over people and tasks against the 95 %
    interval of the same mean in resampled cohorts of 5 at θ̂."""
    paper = float(np.nanmean(np.array(paper_differences(targets), float)))
    c = paired_cohorts(sessions["NA-PM"], sessions["TPS-PM"], fc.cohorts,
                       np.random.default_rng(fc.seed + 3))
    lo, mid, hi = _interval(c["overall"])
    return {"paper_s_per_atm": paper, "sim_median": mid, "lo95": lo, "hi95": hi,
            "inside": bool(lo <= paper <= hi)}


def leave_one_task_out(targets: dict[str, Any], pool: Pool, fc: FitConfig
                       ) -> dict[str, Any]:
    """Per held-out task: θ̂ of the other four tasks of both mappings and its prediction."""
    diffs = paper_differences(targets)
    cells = []
    for k, task in enumerate(TASK_IDS):
        kept = tuple(t for t in TASK_IDS if t != task)
        theta, ll, sess = joint_fit(targets, pool, fc, kept)
        c = paired_cohorts(sess["NA-PM"], sess["TPS-PM"], fc.cohorts,
                           np.random.default_rng(fc.seed + 2))
        paper_d = float(np.median(diffs[k]))
        lo, mid, hi = _interval(c["diff"][:, k])
        hw_paper = difference_half_width(diffs[k])
        cell: dict[str, Any] = {"task": task, "fit_on_tasks": list(kept), "theta": theta,
                                "loglik": ll, "paper_diff": paper_d, "sim_diff": mid,
                                "lo95": lo, "hi95": hi, "half_width": (hi - lo) / 2,
                                "half_width_at_paper_spread": hw_paper,
                                "inside": bool(lo <= paper_d <= hi)}
        cell["hit"] = bool(cell["inside"] and np.isfinite(hw_paper)
                           and cell["half_width"] <= hw_paper)
        cell["half_width_allowed_upper95"] = upper = allowed_upper(hw_paper)
        cell["hit_width_ci"] = bool(cell["inside"] and np.isfinite(hw_paper)
                                    and cell["half_width"] <= upper)
        for m in MAPS:
            mlo, mmid, mhi = _interval(c[m][:, k])
            cell[m] = {"paper": float(targets[m]["median_per_atm"][k]), "sim_median": mmid,
                       "lo95": mlo, "hi95": mhi}
        cells.append(cell)
    ratios = [c["half_width"] / c["half_width_at_paper_spread"] for c in cells
              if c["half_width_at_paper_spread"] > 0]  # NaN compares False: left out
    return {"cells": cells, "hits": int(sum(c["hit"] for c in cells)),
            "hits_width_ci": int(sum(c["hit_width_ci"] for c in cells)),
            "rule_power": rule_power(len(sess["NA-PM"]), seed=fc.seed),  # pool size
            "inside": int(sum(c["inside"] for c in cells)),
            "widest_over_paper": float(max(ratios)) if ratios else None}


def predictive_study_failures(failed: int, attempts: int, n_studies: int,
                              rng: np.random.Generator, people: int = COHORT_N,
                              max_failures: int = MAX_ATTEMPTS) -> np.ndarray:
    """(n_studies,) failed attempts of one task in studies of ``people``, predicted from the
    pool's ``failed`` of ``attempts`` with the uncertainty of so few: per study a failure
    probability p ~ Beta(failed + 0.5, attempts - failed + 0.5) (Jeffreys, as the fit's
    likelihood), and each person failing attempts until a success, at most
    ``max_failures`` times (the paper's three trials)."""
    p = rng.beta(failed + 0.5, attempts - failed + 0.5, n_studies)
    trials = rng.geometric(np.broadcast_to(1.0 - p[:, None], (n_studies, people)))
    return np.minimum(trials - 1, max_failures).sum(axis=1)


def failures_by_task(targets: dict[str, Any], sessions: dict[str, list[dict[str, Any]]],
                     fc: FitConfig) -> dict[str, Any]:
    """Per mapping and task: paper and pool failed attempts with Wilson 95 % intervals of
    the fraction, and the 95 % interval of a 5-person study's failed attempts
    (:func:`predictive_study_failures`)."""
    from statsmodels.stats.proportion import proportion_confint

    rng = np.random.default_rng(fc.seed + 4)
    out: dict[str, Any] = {}
    for m in MAPS:
        sess, tg = sessions[m], targets[m]
        F = np.array([s["failures"] for s in sess], int)  # (pool, 5)
        done = np.isfinite(np.array([s["duration_s"] for s in sess], float))
        rows = []
        for i, t in enumerate(TASK_IDS):
            f, n = int(F[:, i].sum()), int(F[:, i].sum() + done[:, i].sum())
            pf, pn = int(tg["failures"][i]), int(tg["attempts"][i])
            study = predictive_study_failures(f, n, fc.cohorts, rng)
            lo, hi = np.percentile(study, [2.5, 97.5])
            rows.append({"task": t, "paper_failed": pf, "paper_attempts": pn,
                         "paper_ci95": [float(v) for v in
                                        proportion_confint(pf, pn, method="wilson")],
                         "sim_failed": f, "sim_attempts": n,
                         "sim_ci95": [float(v) for v in
                                      proportion_confint(f, max(n, 1), method="wilson")],
                         "study_lo95": float(lo), "study_hi95": float(hi),
                         "inside": bool(lo <= pf <= hi)})
        tot_f = sum(r["sim_failed"] for r in rows)
        tot_n = sum(r["sim_attempts"] for r in rows)
        out[m] = {"tasks": rows, "tasks_inside": int(sum(r["inside"] for r in rows)),
                  "failed_fraction": tot_f / max(tot_n, 1)}
    return out


def joint_section(targets: dict[str, Any], pool: Pool, fc: FitConfig) -> dict[str, Any]:
    """fit.json's ``joint``: the fit on all tasks of both mappings (overall effect,
    failures per task) and the leave-one-task-out test."""
    theta, ll, sess = joint_fit(targets, pool, fc, TASK_IDS)
    return {"theta": theta, "loglik": ll,
            "overall_effect": overall_effect(targets, sess, fc),
            "failures_by_task": failures_by_task(targets, sess, fc),
            "loto": leave_one_task_out(targets, pool, fc)}
