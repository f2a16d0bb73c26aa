"""Fit the participant model on one mapping's timings of the paper, predict the other's.

The free parameters θ (``time``, ``noise``, ``jitter``, ``tol``, ``affine``, ``learn``,
``spread``, ``affinity``) multiply every simulated participant's traits; each grid point's
:class:`Pool` runs a mapping's session, and :func:`fit_and_predict` takes the θ of highest
synthetic log likelihood of the paper's median s/atm, between-person spread and failed
attempts (Wood 2010) and predicts the other mapping, judged by the hit rule
(:func:`median_half_width`); :func:`model_says` gives the power and boundary effect it
implies. The joint fit: :mod:`.loto`.

Method: docs/simulation.md, *Fitting the participant model to the paper*.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import pandas as pd

from pipeline.mapping.mapfile import map_from_dict
from pipeline.profiles import load_section_config
from pipeline.simulate.cohort import attempt_rng, calibrate, cohort_workspace, plan_factor
from pipeline.simulate.config import FitConfig, SimulateConfig
from pipeline.simulate.gripper import IdealHandState, closure_shift
from pipeline.simulate.maps import MAPPINGS, from_pose_map
from pipeline.simulate.tasks import MAX_ATTEMPTS, TASKS
from pipeline.simulate.trial import Attempt, AttemptRunner, History, RunnerConfig, next_caution
from pipeline.teleop.config import TeleopConfig
from study.atomic import atomic_path, write_json
from study.errors import UserError
from study.folders import load_root, trials_frame

COHORT_N: Final[int] = 5  # the paper's participants
ATM: Final[dict[int, int]] = {1: 4, 2: 12, 3: 8, 4: 8, 5: 8}  # paper §7.2
TASK_IDS: Final[tuple[int, ...]] = (1, 2, 3, 4, 5)
PARAMS: Final[tuple[str, ...]] = ("time", "noise", "tol", "affine", "learn", "spread",
                                  "jitter", "affinity")
TIME_TRAITS: Final[tuple[str, ...]] = ("fitts_a", "fitts_b", "plan_s", "react_s", "check_s",
                                       "grip_check_s")
CENTRAL_TASKS: Final[tuple[int, ...]] = (1, 2, 4)
BOUNDARY_TASK: Final[int] = 5


def paper_targets(root: Path) -> dict[str, Any]:
    """Per mapping: median/atm (5,) per task, failed attempts (5,), attempts (5,)."""
    # the study contract's reader (the simulation does not import analysis); the timed
    # duration of a task is its successful attempt's, as in analysis.stats.outcomes
    people = [p for p in load_root(root, source=("real", "example"))  # an added example
              if p.info.source == "real"]                             # is not a participant
    if not people:
        raise UserError(f"simulate fit: no paper participants under {root}; expected "
                        "dataset/participants/p1..p5 (docs/study.md)")
    tr = trials_frame(people)
    out = tr[tr["outcome"] == "success"]
    res: dict[str, Any] = {"participants": [p.id for p in people]}
    for m in ("NA-PM", "TPS-PM"):
        o = out[out["mapping"] == m]
        med = [float(o[o["task"] == t]["duration_s"].median()) / ATM[t] for t in TASK_IDS]
        t_m = tr[tr["mapping"] == m]
        fails = [int((t_m[t_m["task"] == t]["outcome"] == "fail").sum()) for t in TASK_IDS]
        per_person = [(o[o["task"] == t].groupby("participant")["duration_s"].median()
                       / ATM[t]).tolist() for t in TASK_IDS]
        res[m] = {"median_per_atm": med, "failures": fails,
                  "attempts": [int((t_m["task"] == t).sum()) for t in TASK_IDS],
                  "per_person_atm": per_person}
    return res


def log_sd(values: Any) -> float:
    """Between-person spread: SD (ddof 1) of the log of the finite positive ``values``
    (s per atomic movement, one per person); NaN below two values."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v) & (v > 0)]
    return float(np.log(v).std(ddof=1)) if len(v) >= 2 else math.nan


def order_stat_quantiles(n: int = COHORT_N, level: float = 0.95) -> tuple[float, float]:
    """The ``level`` interval of the median of n standard normals (n odd), exact from the
    ((n+1)/2)-th order statistic: ``norm.ppf(beta.ppf(q, k, n + 1 - k))``."""
    from scipy.stats import beta, norm

    k = (n + 1) // 2
    lo, hi = (float(norm.ppf(beta.ppf(q, k, n + 1 - k))) for q in
              ((1 - level) / 2, (1 + level) / 2))
    return lo, hi


def median_half_width(sd: float, n: int = COHORT_N, level: float = 0.95) -> float:
    """Relative half-width of the ``level`` interval of the median of ``n`` people (n odd)
    drawn from a log-normal population of between-person log-SD ``sd``: (hi - lo) / 2 over
    the population median, exact from :func:`order_stat_quantiles`."""
    if not np.isfinite(sd):
        return math.nan
    lo, hi = order_stat_quantiles(n, level)
    return float((math.exp(sd * hi) - math.exp(sd * lo)) / 2)


def spread_cells(cells: list[dict[str, Any]], paper_per_person: list[list[float]],
                 sessions: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """``cells`` with the between-person spread beside each interval and the hit rule: the
    paper's and the pool's log-SD of per-person s/atm, the half-width a cohort of 5 has at
    the paper's spread, and ``hit``: the paper's value inside an interval no wider than
    that."""
    D = np.array([s["duration_s"] for s in sessions], dtype=float)
    out = []
    for i, c in enumerate(cells):
        sd_p = log_sd(paper_per_person[i])
        hw = median_half_width(sd_p)
        out.append({**c, "log_sd_paper": sd_p, "log_sd_sim": log_sd(D[:, i]),
                    "half_width_at_paper_spread": hw,
                    "hit": bool(c.get("inside", False) and np.isfinite(hw)
                                and c["half_width_rel"] <= hw)})
    return out


def scale_traits(sp: Any, theta: dict[str, float], mapping: str | None = None) -> Any:
    """The participant with its traits multiplied by θ (see the module docstring); with a
    ``mapping``, also by the person's pace under it (:func:`mapping_pace`)."""
    t = sp.traits
    k = theta["time"] * pace_factor(sp, theta.get("spread", 0.0))
    if mapping is not None:
        k *= mapping_pace(sp, mapping, theta.get("affinity", 0.0))
    new = dataclasses.replace(
        t, **{name: getattr(t, name) * k for name in TIME_TRAITS},
        sdn=t.sdn * theta["noise"], perceive_m=t.perceive_m * theta["noise"],
        jitter_m=t.jitter_m * theta.get("jitter", theta["noise"]),
        tol_scale=t.tol_scale * theta["tol"],
        alpha0=1.0 - (1.0 - t.alpha0) * theta["affine"],
        learn_tau_s=t.learn_tau_s * theta["learn"])
    return dataclasses.replace(sp, traits=new)


def pace_factor(sp: Any, spread: float) -> float:
    """The person's own pace, exp(spread * z) with z ~ N(0, 1) drawn from their body's seed
    (the same z at every grid point and in both mappings): how much slower or faster than
    the generator's traits they move, pause and check. 0: the generator's spread only."""
    z = np.random.default_rng(np.random.SeedSequence([sp.person.seed, 0x9ACE])).standard_normal()
    return float(math.exp(spread * z))


def mapping_pace(sp: Any, mapping: str, affinity: float) -> float:
    """The person's pace under one mapping, exp(affinity * z_m), z_m ~ N(0, 1) drawn from
    their body's seed and the mapping (the same z_m at every grid point, independent between
    the mappings): some people take to one mapping more than to the other, which spreads
    their paired TPS-PM − NA-PM difference. 0: both mappings at the person's own pace."""
    seq = np.random.SeedSequence([sp.person.seed, 0xAFF1, MAPPINGS.index(mapping)])
    return float(math.exp(affinity * np.random.default_rng(seq).standard_normal()))


def accepted_map(args: tuple[Any, str]) -> Any:
    """The participant's accepted pose map, None if the QA accepted none (then left out)."""
    try:
        # as its map-file dict: a pickled PoseMap's TPS predicts wrongly after unpickling
        return calibrate(args[0], args[1])[0].to_dict()
    except UserError:
        return None


def _session(args: tuple[Any, Any, dict[str, float], str, SimulateConfig, Any, str]
             ) -> dict[str, Any]:
    """One participant's session of ``mapping`` at θ: per task duration (NaN: 3 failures),
    failed attempts."""
    sp, pm_doc, theta, mapping, cfg, scene, profile = args
    pm = map_from_dict(pm_doc, sp.pid)
    ws, clamp = cohort_workspace(profile)
    spt = scale_traits(sp, theta, mapping)
    m = from_pose_map(pm, mapping, spt, ws, clamp)
    tcfg = load_section_config(profile, "teleop", TeleopConfig)
    trial = dataclasses.replace(cfg.trial, keep_log=False)
    practice, dur, fails = cfg.playground_s, [], []
    for done, (number, task) in enumerate(TASKS.items()):
        d, f, caution = math.nan, 0, 1.0
        for attempt in range(1, MAX_ATTEMPTS + 1):
            rng = attempt_rng(cfg, sp, MAPPINGS.index(mapping), number, attempt)
            hands = IdealHandState(int(round(sp.person.closing_frames)))
            r = AttemptRunner(Attempt(task, scene, spt, m, hands, closure_shift(sp.person), rng),
                              RunnerConfig(tcfg, trial, cfg.physics),
                              History(practice, plan_factor(done, cfg), attempt, caution)).run()
            caution = next_caution(caution, r, trial)
            practice += r.duration_s
            if r.outcome == "success":
                d = r.duration_s
                break
            f += 1
        dur.append(d)
        fails.append(f)
    return {"id": sp.pid, "duration_s": dur, "failures": fails}


def acting(theta: dict[str, float], mapping: str) -> dict[str, float]:
    """θ as it acts on ``mapping``: NA-PM is affine inside the workspace, so ``affine`` and
    ``learn`` (the internal model's start and learning) are 1 for it."""
    return dict(theta, affine=1.0, learn=1.0) if mapping == "NA-PM" else dict(theta)


@dataclass
class Pool:
    """The fit's simulated participants with their accepted calibrations, and the workers.

    Sessions are kept per (mapping, acting θ): the pool and its seeds are the same at every
    grid point, so a session run once is the same session wherever a fit asks for it."""

    people: list[Any]
    maps: list[Any]
    cfg: SimulateConfig
    scene: Any
    profile: str
    executor: ProcessPoolExecutor | None
    runs: dict[tuple[str, tuple[tuple[str, float], ...]], list[dict[str, Any]]] = \
        dataclasses.field(default_factory=dict)

    def run(self, theta: dict[str, float], mapping: str) -> list[dict[str, Any]]:
        """Every participant's session of ``mapping`` at θ (in pool order)."""
        th = acting(theta, mapping)
        key = (mapping, tuple(sorted(th.items())))
        if key not in self.runs:
            args = [(sp, pm, th, mapping, self.cfg, self.scene, self.profile)
                    for sp, pm in zip(self.people, self.maps, strict=True)]
            self.runs[key] = (list(self.executor.map(_session, args))
                              if self.executor is not None else [_session(a) for a in args])
        return self.runs[key]


def _resampled(sessions: list[dict[str, Any]], n_cohorts: int,
               rng: np.random.Generator) -> np.ndarray:
    """(n_cohorts, 5 people, 5 tasks) durations of cohorts of 5 resampled from the pool."""
    D = np.array([s["duration_s"] for s in sessions], dtype=float)  # (pool, 5)
    return D[rng.integers(0, len(D), (n_cohorts, COHORT_N))]


def quietly(reduce: Any, x: np.ndarray) -> np.ndarray:
    """``reduce(x)`` over the cohort's people without NaN warnings (a task all failed)."""
    import warnings

    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return reduce(x)


def cohort_medians(sessions: list[dict[str, Any]], n_cohorts: int,
                   rng: np.random.Generator) -> np.ndarray:
    """(n_cohorts, 5) median/atm per task of cohorts of 5 resampled from the pool (NaN where
    all five failed a task)."""
    med = quietly(lambda x: np.nanmedian(x, axis=1), _resampled(sessions, n_cohorts, rng))
    return med / np.array([ATM[t] for t in TASK_IDS])


def cohort_log_sds(sessions: list[dict[str, Any]], n_cohorts: int,
                   rng: np.random.Generator) -> np.ndarray:
    """(n_cohorts, 5) between-person log-SD of s/atm per task in the same resampled cohorts
    as :func:`cohort_medians` for the same ``rng`` state (NaN below two successes)."""
    return quietly(lambda x: np.nanstd(np.log(x), axis=1, ddof=1),  # the atm scale cancels
                    _resampled(sessions, n_cohorts, rng))


def synthetic_loglik(y: np.ndarray, sims: np.ndarray) -> float:
    """Gaussian synthetic log likelihood of the five values ``y`` under simulated (k, 5)."""
    mu = np.nanmean(sims, axis=0)
    sd = np.maximum(np.nanstd(sims, axis=0, ddof=1), 0.05 * np.abs(mu) + 1e-3)
    if not np.all(np.isfinite(mu)):
        return -math.inf
    return float(np.sum(-0.5 * ((y - mu) / sd) ** 2 - np.log(sd)))


def failure_counts(sessions: list[dict[str, Any]]) -> tuple[int, int]:
    """(failed attempts, attempts) of sessions: every failure, plus one success per task
    done (a task failed three times has no success)."""
    f = sum(sum(s["failures"]) for s in sessions)
    return f, f + sum(int(np.isfinite(d)) for s in sessions for d in s["duration_s"])


def failure_loglik(failed: int, attempts: int, sessions: list[dict[str, Any]]) -> float:
    """Binomial log likelihood of ``failed`` of ``attempts`` paper attempts under the pool's
    failed fraction of attempts (Jeffreys prior: (f + 0.5) / (n + 1) of the pool's f of n)."""
    f, n = failure_counts(sessions)
    p = (f + 0.5) / (n + 1.0)
    return float(failed * math.log(p) + (attempts - failed) * math.log(1.0 - p))


def interval_cells(y: np.ndarray, sims: np.ndarray) -> list[dict[str, Any]]:
    """Per task: paper value, simulated median and 95 % interval, relative half-width,
    whether the paper's value is inside (the hit rule is :func:`spread_cells`')."""
    cells = []
    for i, t in enumerate(TASK_IDS):
        col = sims[:, i][np.isfinite(sims[:, i])]
        lo, mid, hi = (np.percentile(col, [2.5, 50, 97.5]) if len(col) else (np.nan,) * 3)
        cells.append({"task": t, "paper": float(y[i]), "sim_median": float(mid),
                      "lo95": float(lo), "hi95": float(hi),
                      "half_width_rel": float((hi - lo) / 2 / y[i]),
                      "inside": bool(lo <= y[i] <= hi)})
    return cells


def theta_grid(fc: FitConfig, mapping: str) -> list[dict[str, float]]:
    """The grid points of ``mapping``'s fit; an empty jitter axis ties it to ``noise``."""
    axes = {"time": fc.time, "noise": fc.noise, "tol": fc.tol,
            "affine": fc.affine if mapping == "TPS-PM" else (1.0,),
            "learn": fc.learn if mapping == "TPS-PM" else (1.0,), "spread": fc.spread,
            "jitter": fc.jitter or (math.nan,), "affinity": fc.affinity}
    grid = [dict(zip(PARAMS, v, strict=True))
            for v in itertools.product(*(axes[p] for p in PARAMS))]
    return [dict(g, jitter=g["noise"]) if math.isnan(g["jitter"]) else g for g in grid]


def fit_and_predict(fit_mapping: str, targets: dict[str, Any], pool: Pool, fc: FitConfig
                    ) -> dict[str, Any]:
    """Grid fit on ``fit_mapping``'s paper values, prediction of the other mapping."""
    other = "TPS-PM" if fit_mapping == "NA-PM" else "NA-PM"
    y = np.array(targets[fit_mapping]["median_per_atm"])
    y_sd = np.array([log_sd(v) for v in targets[fit_mapping]["per_person_atm"]])
    paper_failed = int(sum(targets[fit_mapping]["failures"]))
    paper_attempts = int(sum(targets[fit_mapping]["attempts"]))
    grid = []
    best: tuple[float, dict[str, float], list[dict[str, Any]]] | None = None
    for theta in theta_grid(fc, fit_mapping):
        sess = pool.run(theta, fit_mapping)
        sims = cohort_medians(sess, fc.cohorts, np.random.default_rng(fc.seed))
        sds = cohort_log_sds(sess, fc.cohorts, np.random.default_rng(fc.seed))
        ll_time = synthetic_loglik(y, sims)
        ll_spread = synthetic_loglik(y_sd, sds)
        ll_fail = failure_loglik(paper_failed, paper_attempts, sess)
        ll = ll_time + ll_spread + ll_fail
        grid.append({**theta, "loglik": ll, "loglik_timings": ll_time,
                     "loglik_spread": ll_spread, "loglik_failures": ll_fail,
                     "failed_fraction": _failed_fraction(sess),
                     "sim_mean": np.nanmean(sims, axis=0).round(4).tolist()})
        if best is None or ll > best[0]:
            best = (ll, theta, sess)
    assert best is not None
    ll, theta, fit_sess = best
    pred_sess = pool.run(theta, other)
    rng = np.random.default_rng(fc.seed + 1)
    y_o = np.array(targets[other]["median_per_atm"])
    pred = spread_cells(interval_cells(y_o, cohort_medians(pred_sess, fc.cohorts, rng)),
                        targets[other]["per_person_atm"], pred_sess)
    fitted = spread_cells(interval_cells(y, cohort_medians(fit_sess, fc.cohorts, rng)),
                          targets[fit_mapping]["per_person_atm"], fit_sess)
    fails, n_att = {}, {}
    for m, ses in ((fit_mapping, fit_sess), (other, pred_sess)):
        fails[m], n_att[m] = failure_counts(ses)
    pred_fail = [float(np.mean([s["failures"][i] for s in pred_sess])) * COHORT_N
                 for i in range(len(TASK_IDS))]
    return {"fit_on": fit_mapping, "predict": other, "theta": theta, "loglik": ll,
            "grid": grid, "fitted": fitted, "predicted": pred,
            "hits": int(sum(c["hit"] for c in pred)),
            "predicted_failures_per_5": pred_fail,
            "paper_failures": targets[other]["failures"],
            "failed_attempt_fraction": {m: fails[m] / max(n_att[m], 1) for m in n_att},
            "sessions": {fit_mapping: fit_sess, other: pred_sess}}


def _failed_fraction(sessions: list[dict[str, Any]]) -> float:
    f, n = failure_counts(sessions)
    return f / max(n, 1)


def model_says(res: dict[str, Any], alpha: float = 0.05, power: float = 0.8) -> dict[str, Any]:
    """Paired power per task and the boundary-vs-central TPS effect from one fit's pool."""
    from statsmodels.stats.power import TTestPower

    s = res["sessions"]
    na = np.array([x["duration_s"] for x in s["NA-PM"]], float) / [ATM[t] for t in TASK_IDS]
    tps = np.array([x["duration_s"] for x in s["TPS-PM"]], float) / [ATM[t] for t in TASK_IDS]
    diff = tps - na  # (pool, 5) s per atomic movement
    per_task = []
    for i, t in enumerate(TASK_IDS):
        d = diff[:, i][np.isfinite(diff[:, i])]
        dz = float(d.mean() / d.std(ddof=1)) if len(d) > 2 and d.std(ddof=1) > 0 else math.nan
        n = (TTestPower().solve_power(effect_size=abs(dz), alpha=alpha, power=power,
                                      alternative="two-sided")
             if np.isfinite(dz) and abs(dz) > 0.05 else math.inf)
        per_task.append({"task": t, "n_pairs": int(len(d)), "mean_diff_s_per_atm":
                         float(d.mean()) if len(d) else math.nan, "dz": dz,
                         "n_for_power": float(math.ceil(n)) if np.isfinite(n) else None})
    central = diff[:, [TASK_IDS.index(t) for t in CENTRAL_TASKS]]
    boundary = diff[:, TASK_IDS.index(BOUNDARY_TASK)]
    return {"alpha": alpha, "power": power, "per_task": per_task,
            "boundary_vs_central": {
                "boundary_task": BOUNDARY_TASK, "central_tasks": list(CENTRAL_TASKS),
                "tps_minus_na_boundary_s_per_atm": float(np.nanmean(boundary)),
                "tps_minus_na_central_s_per_atm": float(np.nanmean(central)),
                "difference": float(np.nanmean(boundary) - np.nanmean(central))}}


def table_rows(doc: dict[str, Any]) -> pd.DataFrame:
    """The 10 out-of-sample cells, the 10 fitted ones and the 5 leave-one-task-out paired
    differences (``mapping`` "TPS-PM − NA-PM") as one table."""
    rows = []
    for key in ("tps_from_na", "na_from_tps"):
        r = doc[key]
        for kind in ("fitted", "predicted"):
            for c in r[kind]:
                rows.append({"fit on": r["fit_on"], "mapping": r["fit_on"] if kind == "fitted"
                             else r["predict"], "kind": kind, **c})
    for c in doc.get("joint", {}).get("loto", {}).get("cells", []):
        rows.append({"fit on": "both, other tasks", "mapping": "TPS-PM − NA-PM",
                     "kind": "leave one task out", "task": c["task"], "paper": c["paper_diff"],
                     "sim_median": c["sim_diff"], "lo95": c["lo95"], "hi95": c["hi95"],
                     "inside": c["inside"], "hit": c["hit"],
                     "half_width": c["half_width"],
                     "half_width_at_paper_spread": c["half_width_at_paper_spread"]})
    return pd.DataFrame(rows)


def figure(doc: dict[str, Any], path: Path) -> Path:
    """Paper vs simulated median/atm per task and mapping for the two one-mapping fits, and
    the leave-one-task-out paired difference (95 % intervals), as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    loto = doc.get("joint", {}).get("loto")
    fig, axes = plt.subplots(1, 3 if loto else 2, figsize=(13 if loto else 9, 3.6))
    for ax, key in zip(axes, ("tps_from_na", "na_from_tps"), strict=False):
        r = doc[key]
        for k, (kind, col) in enumerate((("fitted", "tab:blue"), ("predicted", "tab:orange"))):
            cells = r[kind]
            x = np.array(TASK_IDS) + (k - 0.5) * 0.3
            mid = np.array([c["sim_median"] for c in cells])
            err = np.array([[c["sim_median"] - c["lo95"] for c in cells],
                            [c["hi95"] - c["sim_median"] for c in cells]])
            name = r["fit_on"] if kind == "fitted" else r["predict"]
            ax.errorbar(x, mid, yerr=err, fmt="o", color=col, capsize=3,
                        label=f"simulated {name} ({kind})")
            ax.plot(x, [c["paper"] for c in cells], "kx", ms=8,
                    label="paper" if k == 0 else None)
        ax.set_title(f"fit on {r['fit_on']}: {r['hits']}/5 hits predicting {r['predict']}",
                     fontsize=9)
        ax.set_xticks(TASK_IDS)
        ax.set_xlabel("task")
        ax.set_ylabel("median duration / atomic movement (s)")
        ax.legend(fontsize=7)
    if loto:
        ax = axes[2]
        cells = loto["cells"]
        x = np.array(TASK_IDS, float)
        mid = np.array([c["sim_diff"] for c in cells])
        ax.errorbar(x, mid, yerr=[[c["sim_diff"] - c["lo95"] for c in cells],
                                  [c["hi95"] - c["sim_diff"] for c in cells]],
                    fmt="o", color="tab:green", capsize=3, label="held out, simulated")
        ax.errorbar(x + 0.2, [c["paper_diff"] for c in cells],
                    yerr=[c["half_width_at_paper_spread"] for c in cells], fmt="kx", ms=8,
                    capsize=2, label="paper (± 5-person half-width)")
        ax.axhline(0.0, color="grey", lw=0.8)
        ax.set_title(f"leave one task out, both mappings: {loto['hits']}/5 hits", fontsize=9)
        ax.set_xticks(TASK_IDS)
        ax.set_xlabel("held-out task")
        ax.set_ylabel("TPS-PM − NA-PM (s / atomic movement)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return path


def write_fit(doc: dict[str, Any], out: Path) -> list[Path]:
    """fit.json, fit.csv (the table) and fit.png (the figure) under ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "fit.json", doc)
    with atomic_path(out / "fit.csv", suffix=".csv") as tmp:
        table_rows(doc).to_csv(tmp, index=False)
    return [out / "fit.json", out / "fit.csv", figure(doc, out / "fit.png")]
