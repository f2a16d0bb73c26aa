"""The joint fit on both mappings, its leave-one-task-out test and the failures per task."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from pipeline.simulate.config import FitConfig
from pipeline.simulate.fit import acting, order_stat_quantiles
from pipeline.simulate.loto import (
    difference_half_width,
    failures_by_task,
    joint_loglik,
    leave_one_task_out,
    paired_cohorts,
    paired_log_sds,
    paper_paired_log_sds,
    predictive_study_failures,
)

FC = FitConfig(pool=4, cohorts=300, time=(0.8, 1.0), noise=(0.5,), spread=(0.0, 0.3),
               affine=(0.0, 1.0), jobs=1)


def _session(scale: float, fails: list[int]) -> dict:
    return {"duration_s": [scale * a for a in (4.0, 12.0, 8.0, 8.0, 8.0)],
            "failures": list(fails)}


class FakePool:
    """Sessions as a known function of θ (no simulation): person i takes time · (1 + i/10)
    s/atm under NA-PM and that plus 0.5 · affine under TPS-PM."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, dict]] = []

    def run(self, theta: dict, mapping: str) -> list[dict]:
        th = acting(theta, mapping)
        self.calls.append((mapping, th))
        extra = 0.5 * th["affine"] if mapping == "TPS-PM" else 0.0
        return [_session(th["time"] * (1 + i / 10) + extra, [0, 0, 1 if i == 0 else 0, 0, 0])
                for i in range(4)]


def _targets(time: float, affine: float, poison: int | None = None) -> dict:
    """Paper values made by the FakePool's law at (time, affine); task ``poison`` gets
    values no θ explains."""
    pool = FakePool()
    th = {"time": time, "noise": 0.5, "tol": 1.0, "affine": affine, "learn": 1.0,
          "spread": 0.0}
    out = {}
    for m in ("NA-PM", "TPS-PM"):
        per = np.array([s["duration_s"] for s in pool.run(th, m)] + [pool.run(th, m)[1]
                                                                      ["duration_s"]])
        per = per / [4, 12, 8, 8, 8]
        if poison is not None:
            per[:, poison - 1] = 50.0 if m == "TPS-PM" else 0.1
        out[m] = {"median_per_atm": np.median(per, axis=0).tolist(),
                  "per_person_atm": per.T.tolist(), "failures": [0, 0, 1, 0, 0],
                  "attempts": [5, 5, 6, 5, 5]}
    return out


def test_na_pm_sessions_do_not_depend_on_the_internal_model_parameters():
    th = {"time": 1.0, "noise": 0.5, "tol": 1.0, "affine": 0.0, "learn": 2.0, "spread": 0.0}
    assert acting(th, "NA-PM")["affine"] == 1.0 and acting(th, "NA-PM")["learn"] == 1.0
    assert acting(th, "TPS-PM") == th


def test_joint_fit_recovers_the_parameters_that_made_the_data():
    t = _targets(0.8, 0.0)
    from pipeline.simulate.loto import joint_fit

    theta, _, _ = joint_fit(t, FakePool(), FC, (1, 2, 3, 4, 5))
    assert theta["time"] == 0.8 and theta["affine"] == 0.0


@pytest.mark.parametrize("held", [1, 3, 5])
def test_the_held_out_task_is_never_read(held):
    # values of the held-out task that no θ explains change nothing of its fit
    clean, poisoned = _targets(1.0, 1.0), _targets(1.0, 1.0, poison=held)
    kept = tuple(t for t in (1, 2, 3, 4, 5) if t != held)
    for theta in ({"time": a, "noise": 0.5, "tol": 1.0, "affine": b, "learn": 1.0,
                   "spread": 0.0} for a, b in itertools.product((0.8, 1.0), (0.0, 1.0))):
        pool = FakePool()
        sess = {m: pool.run(theta, m) for m in ("NA-PM", "TPS-PM")}
        assert joint_loglik(clean, sess, kept, FC) == joint_loglik(poisoned, sess, kept, FC)
    a = leave_one_task_out(clean, FakePool(), FC)["cells"][held - 1]
    b = leave_one_task_out(poisoned, FakePool(), FC)["cells"][held - 1]
    assert a["theta"] == b["theta"] and a["lo95"] == b["lo95"] and a["hi95"] == b["hi95"]
    assert a["fit_on_tasks"] == list(kept)


def test_loto_predicts_the_mapping_effect_the_data_were_made_with():
    res = leave_one_task_out(_targets(1.0, 1.0), FakePool(), FC)
    for c in res["cells"]:
        assert c["theta"]["affine"] == 1.0  # the TPS-PM penalty is identified by 4 tasks
        assert c["inside"]


def test_paired_cohorts_use_the_same_people_under_both_mappings():
    na = [_session(1.0 + i, [0] * 5) for i in range(6)]
    tps = [_session(1.5 + i, [0] * 5) for i in range(6)]  # everyone +0.5 s/atm
    c = paired_cohorts(na, tps, 200, np.random.default_rng(0))
    assert np.allclose(c["diff"], 0.5) and np.allclose(c["overall"], 0.5)


def test_difference_interval_from_order_statistics_matches_simulation():
    rng = np.random.default_rng(5)
    diffs = rng.normal(0.2, 0.4, 1000)
    sd = diffs.std(ddof=1)
    med = np.median(0.2 + sd * rng.standard_normal((200_000, 5)), axis=1)
    lo, hi = np.percentile(med, [2.5, 97.5])
    assert difference_half_width(diffs) == pytest.approx((hi - lo) / 2, rel=0.02)
    qlo, qhi = order_stat_quantiles()
    assert qlo == pytest.approx(-qhi)
    assert np.isnan(difference_half_width([0.3]))


def test_failures_by_task_count_and_bound_the_paper():
    t = _targets(1.0, 1.0)
    sess = {m: FakePool().run({"time": 1.0, "noise": 0.5, "tol": 1.0, "affine": 1.0,
                               "learn": 1.0, "spread": 0.0}, m) for m in ("NA-PM", "TPS-PM")}
    res = failures_by_task(t, sess, FC)
    row = res["NA-PM"]["tasks"][2]
    assert (row["sim_failed"], row["sim_attempts"]) == (1, 5)
    assert row["sim_ci95"][0] < 0.2 < row["sim_ci95"][1]
    assert row["study_lo95"] <= row["study_hi95"] <= 15
    never = res["NA-PM"]["tasks"][0]
    assert never["sim_failed"] == 0 and never["inside"]
    # none of 5 is not "never": a small pool leaves room for a failure in a study
    assert never["study_hi95"] >= 1


def test_predicted_study_failures_follow_the_capped_geometric_law():
    rng = np.random.default_rng(3)
    sure = predictive_study_failures(0, 100_000, 2000, rng)
    assert sure.max() == 0  # a pool that never fails in 100,000 attempts predicts none
    p = 0.2  # known rate: each person fails k < 3 times with p^k (1 - p), 3 times with p^3
    per_person = sum(k * p ** k * (1 - p) for k in range(3)) + 3 * p ** 3
    x = predictive_study_failures(20_000, 100_000, 20_000, rng)
    assert x.mean() == pytest.approx(5 * per_person, rel=0.03)
    assert x.max() <= 15


class AffinityPool(FakePool):
    """FakePool's law with each person's pace under each mapping multiplied by
    exp(affinity · z), z fixed per person and mapping."""

    Z = {"NA-PM": [0.9, -1.1, 0.3, -0.4, 1.4, -0.2], "TPS-PM": [-0.6, 0.8, 1.2, -1.3, 0.1, 0.5]}

    def run(self, theta: dict, mapping: str) -> list[dict]:
        out = super().run(theta, mapping)
        k = np.exp(theta.get("affinity", 0.0) * np.array(self.Z[mapping]))
        return [dict(s, duration_s=[d * k[i] for d in s["duration_s"]])
                for i, s in enumerate(out)]


def test_paired_log_sd_of_the_paper_is_the_spread_of_each_persons_log_ratio():
    t = _targets(1.0, 1.0)
    na, tps = (np.array(t[m]["per_person_atm"]) for m in ("NA-PM", "TPS-PM"))
    assert np.allclose(paper_paired_log_sds(t), np.log(tps / na).std(axis=1, ddof=1))
    same = [_session(1.0 + i, [0] * 5) for i in range(6)]
    assert np.allclose(paired_log_sds(same, same, 50, np.random.default_rng(0)), 0.0)


def test_joint_fit_recovers_how_much_people_differ_between_the_mappings():
    pool = AffinityPool()
    th = {"time": 1.0, "noise": 0.5, "tol": 1.0, "affine": 1.0, "learn": 1.0, "spread": 0.0,
          "affinity": 0.3}
    t = {}
    for m in ("NA-PM", "TPS-PM"):
        s = pool.run(th, m)
        per = np.array([x["duration_s"] for x in s] + [s[1]["duration_s"]]) / [4, 12, 8, 8, 8]
        t[m] = {"median_per_atm": np.median(per, axis=0).tolist(),
                "per_person_atm": per.T.tolist(), "failures": [0, 0, 1, 0, 0],
                "attempts": [5, 5, 6, 5, 5]}
    from pipeline.simulate.loto import joint_fit

    fc = FitConfig(pool=4, cohorts=300, time=(1.0,), noise=(0.5,), affine=(1.0,),
                   affinity=(0.0, 0.3), jobs=1)
    theta, _, _ = joint_fit(t, AffinityPool(), fc, (1, 2, 3, 4, 5))
    assert theta["affinity"] == 0.3


def test_a_correct_model_meets_the_width_rule_as_often_as_chi_square_says():
    # exact interval of a correct model: no wider than the allowed width exactly when the
    # paper's five spread at least as much as the population, P(χ²₄ ≥ 4)
    from scipy.stats import chi2

    from pipeline.simulate.hitrule import correct_model_rates

    r = correct_model_rates(None, reps=20000, seed=1)
    se = 0.5 / np.sqrt(20000)
    assert abs(r["width"] - chi2.sf(4, 4)) < 4 * se
    assert abs(r["inside"] - 0.95) < 4 * se
    assert r["hit"] <= min(r["width"], r["inside"])
    assert r["hit_width_ci"] >= 0.95 * 0.975 - 4 * se  # the bound's own (1 + 0.95) / 2


def test_a_small_pool_under_covers_and_a_bigger_one_less():
    from pipeline.simulate.hitrule import correct_model_rates

    small = correct_model_rates(5, reps=1500, cohorts=400, seed=2)["inside"]
    big = correct_model_rates(40, reps=1500, cohorts=400, seed=2)["inside"]
    assert small < big < 0.96


def test_allowed_upper_is_the_chi_square_bound_of_an_sd():
    from scipy.stats import chi2

    from pipeline.simulate.hitrule import allowed_upper

    assert allowed_upper(1.0) == pytest.approx(np.sqrt(4 / chi2.ppf(0.025, 4)))
    assert allowed_upper(2.0) == pytest.approx(2 * allowed_upper(1.0))


def test_at_least_is_the_binomial_tail():
    from pipeline.simulate.hitrule import at_least

    assert at_least(5, 5, 0.5) == pytest.approx(1 / 32)
    assert at_least(4, 5, 0.5) == pytest.approx(6 / 32)
    assert at_least(0, 5, 0.3) == pytest.approx(1.0)


def test_loto_reports_the_rule_power_for_its_pool():
    res = leave_one_task_out(_targets(1.0, 1.0), FakePool(), FC)
    rp = res["rule_power"]
    assert rp["pool"] == 4  # FakePool runs four people
    for m in ("pool_model", "exact_model"):
        assert 0 <= rp[m]["target_chance"] <= rp[m]["target_chance_width_ci"] <= 1
    assert res["hits"] <= res["hits_width_ci"] <= 5
