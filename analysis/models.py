"""Mixed and ordinal models of the study (beyond the paired tests), per source.

:func:`mixed_model`: the linear mixed model ``per_atm ~ C(mapping) * C(task) + (1 | participant)``
of s per atomic movement on the timed successes (statsmodels ``MixedLM``, REML);
:func:`ordinal_models`: per Likert question a proportional-odds model ``answer ~ mapping``
(``OrderedModel``, logit); :func:`models_section` writes both into ``models.json``.

Method: docs/study.md, *Statistics* (``models.json``).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pandas as pd

from analysis import schema

NA, TPS = "NA-PM", "TPS-PM"


def _f(x: Any) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


def mixed_model(out: pd.DataFrame) -> dict[str, Any]:
    """Linear mixed model of per_atm (s per atomic movement) for one source's outcomes."""
    import statsmodels.formula.api as smf

    d = out[out["completed"]].copy()
    d = d[["participant", "task", "mapping", "per_atm"]].dropna()
    n_people = d["participant"].nunique()
    if n_people < 2 or d["mapping"].nunique() < 2:
        return {"status": "not fitted", "reason": "fewer than 2 participants or 1 mapping "
                "with timed successes", "n_obs": int(len(d))}
    d["mapping"] = pd.Categorical(d["mapping"], categories=list(schema.MAPPINGS))
    d["task"] = pd.Categorical(d["task"].astype(int))
    formula = "per_atm ~ C(mapping, Treatment('NA-PM')) * C(task)"
    model = smf.mixedlm(formula, d, groups=d["participant"])
    fit, used, failures = None, "", []
    # one optimiser at a time: statsmodels tries the next one only when a fit does not
    # converge, not when it raises (a participant variance at zero can make the REML
    # score's matrix singular on the way)
    for method in ("lbfgs", "powell", "nm"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # convergence chatter on tiny cohorts
            try:
                fit, used = model.fit(reml=True, method=method), method
            except (np.linalg.LinAlgError, ValueError) as exc:
                failures.append(f"{method}: {exc}")
                continue
        if fit.converged:
            break
    if fit is None:
        return {"status": "not fitted", "reason": "the mixed model could not be fitted ("
                + "; ".join(failures) + ")", "n_obs": int(len(d))}
    ci = fit.conf_int()
    names = list(fit.fe_params.index)
    fixed = {n: {"coef": _f(fit.fe_params[n]), "se": _f(fit.bse_fe[n]),
                 "z": _f(fit.tvalues[n]), "p": _f(fit.pvalues[n]),
                 "ci95": [_f(ci.loc[n, 0]), _f(ci.loc[n, 1])]} for n in names}
    # mapping effect averaged over the tasks present: main effect + mean of interactions
    tasks = sorted(d["task"].cat.categories)
    L = np.zeros(len(names))
    main = [n for n in names if n.startswith("C(mapping") and ":" not in n]
    for n in main:
        L[names.index(n)] = 1.0
    for n in names:
        if n.startswith("C(mapping") and ":" in n:
            L[names.index(n)] = 1.0 / len(tasks)
    test = fit.t_test(L[None])
    eff = float(np.squeeze(test.effect))
    se = float(np.squeeze(test.sd))
    return {"status": "ok", "formula": formula + " + (1 | participant)",
            "method": f"statsmodels MixedLM, REML ({used})", "n_obs": int(len(d)),
            "n_participants": int(n_people), "converged": bool(fit.converged),
            "fixed": fixed,
            "participant_var": _f(fit.cov_re.iloc[0, 0]), "residual_var": _f(fit.scale),
            "mapping_effect": {"contrast": "TPS-PM - NA-PM, averaged over tasks",
                               "estimate_s": _f(eff), "se": _f(se),
                               "p": _f(np.squeeze(test.pvalue)),
                               "ci95": [_f(eff - 1.959964 * se), _f(eff + 1.959964 * se)]}}


def ordinal_models(likert: pd.DataFrame) -> dict[str, Any]:
    """Proportional-odds model answer ~ mapping per question, for one source's answers."""
    from statsmodels.miscmodels.ordinal_model import OrderedModel

    if likert.empty:
        return {"status": "absent", "reason": "no Likert answers for this source"}
    res: dict[str, Any] = {"status": "ok", "model": "statsmodels OrderedModel, logit, "
                           "answer ~ mapping (TPS-PM vs NA-PM)", "questions": {}}
    for q in schema.QUESTIONS:
        sub = likert[likert["question"] == q]
        y = sub["answer"].astype(int)
        if len(sub) < 4 or y.nunique() < 2 or sub["mapping"].nunique() < 2:
            res["questions"][q] = {"status": "not fitted",
                                   "reason": "fewer than 4 answers, one level or one mapping"}
            continue
        levels = sorted(y.unique())
        endog = pd.Series(pd.Categorical(y, categories=levels, ordered=True))
        exog = pd.DataFrame({"tps": (sub["mapping"] == TPS).astype(float).to_numpy()})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                fit = OrderedModel(endog, exog, distr="logit").fit(method="bfgs", disp=False)
            except (np.linalg.LinAlgError, ValueError) as exc:
                res["questions"][q] = {"status": "not fitted",
                                       "reason": f"the ordinal model could not be fitted ({exc})"}
                continue
        b, se = float(fit.params["tps"]), float(fit.bse["tps"])
        res["questions"][q] = {"status": "ok", "n": int(len(sub)), "levels": levels,
                               "log_odds_tps": _f(b), "se": _f(se),
                               "p": _f(fit.pvalues["tps"]),
                               "odds_ratio": _f(np.exp(b)),
                               "ci95_odds_ratio": [_f(np.exp(b - 1.959964 * se)),
                                                   _f(np.exp(b + 1.959964 * se))],
                               "thresholds": [_f(v) for v in fit.params.iloc[1:]]}
    return res


def models_section(outs: dict[str, pd.DataFrame], likert: dict[str, pd.DataFrame]
                   ) -> dict[str, Any]:
    """models.json: per source, the mixed model of per_atm and the ordinal Likert models."""
    res: dict[str, Any] = {}
    for source, out in outs.items():
        if out.empty:
            res[source] = {"status": "missing", "reason": f"no {source} participants found"}
            continue
        lk = likert.get(source, pd.DataFrame())
        ordinal = ordinal_models(lk)
        if source == "real" and ordinal["status"] == "absent":
            ordinal["reason"] = ("the paper publishes no Likert answers of its participants "
                                 "(boxplots only); none were invented")
        res[source] = {"status": "ok", "mixed_per_atm": mixed_model(out), "ordinal": ordinal}
    return res


def _g(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.3g}"


def report_tables(doc: dict[str, Any] | None, label: str) -> list[tuple[str, pd.DataFrame, str]]:
    """(title, table, caption) of one source's models.json section, for the report."""
    if not doc or doc.get("status") != "ok":
        return []
    out = []
    mm = doc["mixed_per_atm"]
    if mm["status"] == "ok":
        rows = [{"term": k, "coef (s)": v["coef"], "SE": v["se"], "z": v["z"], "p": v["p"]}
                for k, v in mm["fixed"].items()]
        e = mm["mapping_effect"]
        rows.append({"term": e["contrast"], "coef (s)": e["estimate_s"], "SE": e["se"],
                     "z": None, "p": e["p"]})
        out.append((f"{label} participants: mixed model of s per atomic movement",
                    pd.DataFrame(rows).round(4),
                    f"{mm['formula']}; {mm['method']}; n = {mm['n_obs']} timed successes of "
                    f"{mm['n_participants']} participants; participant variance "
                    f"{_g(mm['participant_var'])}, residual {_g(mm['residual_var'])}"))
    else:
        out.append((f"{label} participants: mixed model of s per atomic movement",
                    pd.DataFrame([{"status": mm["status"], "reason": mm["reason"]}]), ""))
    od = doc["ordinal"]
    if od["status"] == "ok":
        rows = [{"question": q, **({k: v[k] for k in ("n", "log_odds_tps", "se", "p",
                                                       "odds_ratio")}
                                   if v["status"] == "ok" else {"n": v["reason"]})}
                for q, v in od["questions"].items()]
        out.append((f"{label} participants: ordinal model of the Likert answers",
                    pd.DataFrame(rows).round(4), od["model"]))
    else:
        out.append((f"{label} participants: ordinal model of the Likert answers",
                    pd.DataFrame([{"status": od["status"], "reason": od["reason"]}]), ""))
    return out
