"""Power analysis: the paired test, resampled power against the noncentral t, summaries."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from analysis.power import (
    analytic_n,
    cohort_summary,
    paired_test,
    power_analysis,
    power_curve,
)


def test_paired_test_equals_scipy():
    rng = np.random.default_rng(0)
    na = rng.normal(30, 5, 12)
    tps = na + rng.normal(2, 3, 12)
    r = paired_test(na, tps)
    ref = stats.ttest_rel(tps, na)
    assert r["t"] == pytest.approx(ref.statistic) and r["p"] == pytest.approx(ref.pvalue)
    assert r["mean_diff"] == pytest.approx(np.mean(tps - na))
    lo, hi = r["ci95"]
    assert lo < r["mean_diff"] < hi
    assert r["dz"] == pytest.approx(np.mean(tps - na) / np.std(tps - na, ddof=1))


def test_analytic_sample_size_matches_the_noncentral_t():
    # paired t-test, d_z = 0.5, alpha 0.05 two-sided, 80 % power: 34 pairs (Cohen 1988)
    assert analytic_n(0.5, 0.05, 0.8) == 34
    assert analytic_n(-0.5, 0.05, 0.8) == 34
    assert analytic_n(1.0, 0.05, 0.8) < analytic_n(0.5, 0.05, 0.8)
    assert analytic_n(0.0, 0.05, 0.8) is None


def test_resampled_power_tracks_the_effect():
    rng = np.random.default_rng(1)
    big = rng.normal(0.8, 1.0, 4000)  # a pool with d_z about 0.8
    null = rng.normal(0.0, 1.0, 4000)
    curve = power_curve(big, (6, 12, 24), 3000, 0.05, np.random.default_rng(2))
    powers = [r["power"] for r in curve]
    assert powers[0] < powers[1] < powers[2]
    n = 12
    crit = stats.t.ppf(0.975, n - 1)
    nc = np.mean(big) / np.std(big, ddof=1) * np.sqrt(n)
    expected = stats.nct.sf(crit, n - 1, nc) + stats.nct.cdf(-crit, n - 1, nc)
    assert curve[1]["power"] == pytest.approx(expected, abs=0.04)
    assert curve[1]["ci_low"] < curve[1]["power"] < curve[1]["ci_high"]
    zero = power_curve(null, (12,), 3000, 0.05, np.random.default_rng(3))[0]["power"]
    assert zero == pytest.approx(0.05, abs=0.02)


def _trials(n: int, effect: float, seed: int) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        base = rng.normal(30, 6)
        for task in range(1, 6):
            for m, shift in (("NA-PM", 0.0), ("TPS-PM", effect)):
                rows.append({"participant": f"sim{i + 1:02d}", "source": "simulated",
                             "task": task, "mapping": m, "attempt": 1, "outcome": "success",
                             "duration_s": base + task + shift + rng.normal(0, 2)})
    return pd.DataFrame(rows)


def test_power_analysis_and_summary_documents():
    pool = _trials(16, 4.0, 0)
    rows, doc = power_analysis(pool, (4, 8, 16), 500, 0.05, 0.8, 0)
    assert {r["task"] for r in rows} == {"1", "2", "3", "4", "5", "overall"}
    assert doc["pool_participants"] == 16
    t1 = doc["tasks"]["1"]
    assert t1["pool"]["mean_diff"] == pytest.approx(4.0, abs=1.5)
    assert t1["n_for_target_resampled"] in (4, 8, 16)
    summary = cohort_summary(pool, pd.DataFrame(), 0.05)
    assert summary["tasks"]["1"]["difference_detected"]
    assert summary["tasks"]["1"]["failures"] == {"NA-PM": 0, "TPS-PM": 0}
    flat = cohort_summary(_trials(16, 0.0, 1), pd.DataFrame(), 0.05)
    assert flat["tasks"]["3"]["p"] > 0.01
