"""Mixed and ordinal models: they recover effects planted in synthetic data."""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis.models import mixed_model, models_section, ordinal_models, report_tables


def _outcomes(effect: float, seed: int = 0, n: int = 12) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        b = rng.normal(0.0, 0.8)  # participant intercept
        for task in range(1, 6):
            for m in ("NA-PM", "TPS-PM"):
                y = 3.0 + 0.2 * task + b + (effect if m == "TPS-PM" else 0.0) \
                    + rng.normal(0.0, 0.3)
                rows.append({"participant": f"s{i}", "source": "simulated", "task": task,
                             "mapping": m, "completed": True, "per_atm": y})
    return pd.DataFrame(rows)


def test_mixed_model_recovers_the_mapping_effect_and_the_participant_variance():
    res = mixed_model(_outcomes(0.7))
    e = res["mapping_effect"]
    assert res["status"] == "ok" and res["n_obs"] == 120
    assert e["ci95"][0] < 0.7 < e["ci95"][1] and e["p"] < 0.001
    assert 0.2 < res["participant_var"] < 1.5  # planted 0.64
    null = mixed_model(_outcomes(0.0, seed=1))["mapping_effect"]
    assert null["ci95"][0] < 0.0 < null["ci95"][1]


def test_ordinal_model_sign_follows_the_shift():
    rng = np.random.default_rng(2)
    rows = []
    for i in range(30):
        for m, shift in (("NA-PM", 0.0), ("TPS-PM", 1.2)):
            for q in ("Q1", "Q2"):
                a = int(np.clip(np.round(3 + shift * (q == "Q2") + rng.normal(0, 0.8)), 1, 5))
                rows.append({"participant": f"s{i}", "source": "simulated", "mapping": m,
                             "question": q, "answer": a})
    res = ordinal_models(pd.DataFrame(rows))
    assert res["questions"]["Q2"]["log_odds_tps"] > 1.0 and res["questions"]["Q2"]["p"] < 0.01
    assert res["questions"]["Q1"]["p"] > 0.01


def test_real_participants_without_likert_say_so():
    doc = models_section({"real": _outcomes(0.3, n=5).assign(source="real")},
                         {"real": pd.DataFrame()})
    assert doc["real"]["ordinal"]["status"] == "absent"
    assert "publishes no Likert" in doc["real"]["ordinal"]["reason"]
    titles = [t for t, _, _ in report_tables(doc["real"], "Real")]
    assert any("mixed model" in t for t in titles)


def test_an_optimiser_that_raises_gives_way_to_the_next_and_all_failing_is_said(monkeypatch):
    from statsmodels.regression.mixed_linear_model import MixedLM

    real_fit = MixedLM.fit

    def singular_lbfgs(self, *args, method=None, **kwargs):
        if method == "lbfgs":
            raise np.linalg.LinAlgError("Singular matrix")
        return real_fit(self, *args, method=method, **kwargs)

    monkeypatch.setattr(MixedLM, "fit", singular_lbfgs)
    res = mixed_model(_outcomes(0.7))
    assert res["status"] == "ok" and "lbfgs" not in res["method"]
    assert res["mapping_effect"]["ci95"][0] < 0.7 < res["mapping_effect"]["ci95"][1]

    def always_singular(self, *args, **kwargs):
        raise np.linalg.LinAlgError("Singular matrix")

    monkeypatch.setattr(MixedLM, "fit", always_singular)
    res = mixed_model(_outcomes(0.7))
    assert res["status"] == "not fitted" and "Singular matrix" in res["reason"]
