"""Participants for 80 % power from the variance structure of the paper's own data.

Per task, the mixed model ``per_atm ~ C(mapping) + (1 | participant)`` on the paper's
participants gives the residual variance, hence the SD of a paired difference; for each true
TPS-PM − NA-PM effect (s per atomic movement) :func:`paper_power` gives the participants
needed through the noncentral t, with an interval from the SD's chi-square interval.

Method: docs/simulation.md, *Power analysis* ("Power from the paper's own variance structure").
"""

from __future__ import annotations

import math
import warnings
from typing import Any, Final

import numpy as np
import pandas as pd
from scipy import stats

from analysis import schema
from analysis.sample_size import analytic_n

DEFAULT_EFFECTS: Final[tuple[float, ...]] = tuple(round(0.1 * k, 1) for k in range(1, 11))


def task_variances(out: pd.DataFrame) -> dict[str, Any]:
    """One task's mixed model of per_atm: σ²_u, σ²_e, the TPS-PM effect and its 95 % CI."""
    import statsmodels.formula.api as smf

    d = out[out["completed"]][["participant", "mapping", "per_atm"]].dropna().copy()
    both = d.groupby("participant")["mapping"].nunique()
    d = d[d["participant"].isin(both[both == 2].index)]
    n = int(d["participant"].nunique())
    if n < 3:
        return {"status": "not fitted", "reason": "fewer than 3 participants with both "
                "mappings timed", "n_participants": n}
    d["tps"] = (d["mapping"] == schema.MAPPINGS[1]).astype(float)
    fit = None
    for method in ("lbfgs", "powell", "nm"):  # as analysis.models.mixed_model
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                fit = smf.mixedlm("per_atm ~ tps", d, groups=d["participant"]).fit(
                    reml=True, method=method)
            except (np.linalg.LinAlgError, ValueError):
                continue
        if fit.converged:
            break
    if fit is None:
        return {"status": "not fitted", "reason": "the mixed model could not be fitted",
                "n_participants": n}
    ci = fit.conf_int().loc["tps"]
    return {"status": "ok", "n_participants": n,
            "participant_var": float(fit.cov_re.iloc[0, 0]), "residual_var": float(fit.scale),
            "effect_s_per_atm": float(fit.fe_params["tps"]),
            "effect_ci95": [float(ci.iloc[0]), float(ci.iloc[1])]}


def sd_interval(sd: float, df: int, level: float = 0.95) -> tuple[float, float]:
    """The ``level`` chi-square interval of an SD estimated on ``df`` degrees of freedom."""
    a = (1 - level) / 2
    return (sd * math.sqrt(df / stats.chi2.ppf(1 - a, df)),
            sd * math.sqrt(df / stats.chi2.ppf(a, df)))


def power_at(effect: float, sd_d: float, n: int, alpha: float) -> float:
    """Power of the two-sided paired t-test with n pairs at true effect δ and SD σ_d."""
    from statsmodels.stats.power import TTestPower

    if n < 2 or sd_d <= 0:
        return math.nan
    return float(TTestPower().power(effect_size=abs(effect) / sd_d, nobs=n, alpha=alpha,
                                    alternative="two-sided"))


def sample_sizes(sd_d: float, sd_ci: tuple[float, float], effects: tuple[float, ...],
                 alpha: float, target: float) -> list[dict[str, Any]]:
    """Per true effect δ: participants for ``target`` power at σ_d and at its interval's
    ends (None: more than analytic_n's ceiling)."""
    return [{"effect_s_per_atm": e, "dz": e / sd_d,
             "n": analytic_n(e / sd_d, alpha, target),
             "n_low": analytic_n(e / sd_ci[0], alpha, target),
             "n_high": analytic_n(e / sd_ci[1], alpha, target)} for e in effects]


def paper_power(out: pd.DataFrame, full_model: dict[str, Any], effects: tuple[float, ...],
                alpha: float, target: float) -> dict[str, Any]:
    """paper_power.json: per task and overall, the variances, σ_d with its interval, the
    observed effect with its CI, and the participants needed per true effect."""
    doc: dict[str, Any] = {
        "source": "the paper's participants (dataset/participants)",
        "assumption": "people vary as the paper's participants did (their mixed model's "
                      "residual variance); the true effect is the reader's choice",
        "method": "per task MixedLM per_atm ~ mapping + (1 | participant), REML; paired "
                  "SD sqrt(2 residual var); noncentral t (statsmodels TTestPower)",
        "alpha": alpha, "target_power": target, "effects_s_per_atm": list(effects),
        "tasks": {}}
    for task in sorted(out["task"].unique()):
        v = task_variances(out[out["task"] == task])
        if v["status"] == "ok":
            sd_d = math.sqrt(2 * v["residual_var"])
            ci = sd_interval(sd_d, v["n_participants"] - 1)
            v.update({"sd_diff": sd_d, "sd_diff_ci95": list(ci),
                      "sample_sizes": sample_sizes(sd_d, ci, effects, alpha, target)})
        doc["tasks"][str(int(task))] = v
    if full_model.get("status") == "ok":
        k = int(out["task"].nunique())
        sd_d = math.sqrt(2 * full_model["residual_var"] / k)
        n = int(full_model["n_participants"])
        ci = sd_interval(sd_d, n - 1)
        e = full_model["mapping_effect"]
        doc["tasks"]["overall"] = {
            "status": "ok", "n_participants": n, "tasks": k,
            "participant_var": full_model["participant_var"],
            "residual_var": full_model["residual_var"],
            "effect_s_per_atm": e["estimate_s"], "effect_ci95": e["ci95"],
            "sd_diff": sd_d, "sd_diff_ci95": list(ci),
            "sample_sizes": sample_sizes(sd_d, ci, effects, alpha, target)}
    return doc
