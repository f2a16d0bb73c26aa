"""Study statistics: the paper's t-test and Table 4 rows from the committed data, properties."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from _fixtures_analysis import PAPER_ROOT, TRIALS_HEADER, write_participant
from scipy import stats as sps

from analysis import schema, stats
from analysis.participants import load_root, trials_frame


@pytest.fixture(scope="module")
def paper_out():
    return stats.outcomes(trials_frame(load_root(PAPER_ROOT, source="real")))


@pytest.fixture(scope="module")
def ref():
    return stats.load_reference()


def test_paper_ttest_reproduces_p_to_three_decimals(paper_out, ref):
    pt = stats.paper_ttest(paper_out)
    assert math.floor(pt["p"] * 1000) / 1000 == ref["ttest"]["p"] == 0.899
    assert abs(pt["p"] - 0.899) < 1e-3
    assert pt["dof"] == 8
    # t from its definition: pooled two-sample t over the five per-task median/atm values
    a, b = (np.array(pt["values"][m]) for m in schema.MAPPINGS)
    sp = math.sqrt(((len(a) - 1) * a.var(ddof=1) + (len(b) - 1) * b.var(ddof=1)) / 8)
    assert pt["t"] == pytest.approx((a.mean() - b.mean()) / (sp * math.sqrt(2 / 5)), rel=1e-12)
    # the values are Table 4's printed "mean/atm" row before rounding
    for m in schema.MAPPINGS:
        assert np.round(pt["values"][m], 1).tolist() == ref["table4"]["rows"]["mean/atm"][m]


def test_only_the_median_per_atomic_reading_reproduces_p(paper_out, ref):
    cands = stats.ttest_candidates(paper_out, ref["ttest"]["p"])
    hits = {(c["quantity"], c["test"]) for c in cands if c["reproduces_paper"]}
    assert {q for q, _ in hits} == {next(c["quantity"] for c in cands
                                         if c["quantity"].startswith("per-task median "
                                                                     "duration / atm"))}
    assert ("Student two-sample (pooled variance)" in {t for _, t in hits})
    # the same test on the per-task MEAN per atomic movement disagrees sharply
    mean = next(c for c in cands if c["quantity"].startswith("per-task mean duration / atm")
                and c["test"].startswith("Student"))
    assert mean["p"] < 0.05


def test_table4_summary_rows_recomputed_and_compared(paper_out, ref):
    rows = stats.table4_rows(paper_out, ref, tol=0.05)
    assert set(rows) == {"mean", "std", "atm", "mean/atm"}
    assert rows["std"]["agrees_with_label"] and rows["atm"]["agrees_with_label"]
    assert not rows["mean"]["agrees_with_label"]
    assert rows["mean"]["matching_statistics"] == ["median"]
    assert rows["mean/atm"]["matching_statistics"] == ["median/atm"]
    assert rows["mean"]["statistics"]["mean"]["n_agree"] == 0
    assert "median" in rows["mean"]["verdict"]
    # each recomputed cell is the statistic of the five durations of that task and mapping
    for cell in rows["std"]["statistics"]["std (ddof=1, sample)"]["cells"]:
        d = paper_out[(paper_out.task == cell["task"]) & (paper_out.mapping == cell["mapping"])]
        assert cell["computed"] == pytest.approx(d.duration_s.std(ddof=1))
        assert cell["agrees"] == (abs(cell["computed"] - cell["printed"]) <= 0.05 + 1e-9)


def test_table4_comparison_detects_a_changed_printed_value(paper_out, ref):
    import copy

    changed = copy.deepcopy(ref)
    changed["table4"]["rows"]["std"]["NA-PM"][0] = 5.0
    rows = stats.table4_rows(paper_out, changed, tol=0.05)
    assert not rows["std"]["agrees_with_label"]
    assert rows["std"]["statistics"]["std (ddof=1, sample)"]["n_agree"] == 9


def test_outcomes_count_failures_and_time_the_success(tmp_path):
    t = TRIALS_HEADER + ("1,NA-PM,1,fail,\n1,NA-PM,2,success,20\n"
                         "2,NA-PM,1,fail,\n2,NA-PM,2,fail,\n2,NA-PM,3,fail,\n")
    p = load_root_one(tmp_path, t)
    out = stats.outcomes(trials_frame([p]))
    r1 = out[out.task == 1].iloc[0]
    r2 = out[out.task == 2].iloc[0]
    assert (r1.failures, r1.attempts, bool(r1.completed), r1.duration_s) == (1, 2, True, 20.0)
    assert r1.per_atm == 20.0 / schema.ATOMIC_MOVES[1]
    assert (r2.failures, bool(r2.completed)) == (3, False) and math.isnan(r2.duration_s)


def load_root_one(tmp_path, trials):
    write_participant(tmp_path, "q1", trials=trials)
    return load_root(tmp_path)[0]


def _paired(na, tps):
    return stats.paired_test(np.asarray(na, float), np.asarray(tps, float), stats.StatsConfig())


def test_paired_test_properties():
    rng = np.random.default_rng(1)
    na = rng.normal(30, 5, 8)
    tps = na + rng.normal(2, 3, 8)
    r = _paired(na, tps)
    d = tps - na
    assert r["ttest"]["t"] == pytest.approx(d.mean() / (d.std(ddof=1) / math.sqrt(8)))
    assert r["effect"]["dz"] == pytest.approx(r["ttest"]["t"] / math.sqrt(8))
    lo, hi = r["effect"]["dz_ci"]
    assert lo < r["effect"]["dz"] < hi
    # swapping the mappings flips the signs, keeps p
    s = _paired(tps, na)
    assert s["ttest"]["t"] == pytest.approx(-r["ttest"]["t"])
    assert s["effect"]["dz_ci"] == pytest.approx([-hi, -lo])
    assert s["ttest"]["p"] == pytest.approx(r["ttest"]["p"])
    assert s["wilcoxon"]["p"] == pytest.approx(r["wilcoxon"]["p"])
    # scale invariance (seconds vs seconds per atomic movement)
    k = _paired(na / 8, tps / 8)
    assert k["ttest"]["t"] == pytest.approx(r["ttest"]["t"])
    assert k["effect"]["dz"] == pytest.approx(r["effect"]["dz"])
    assert k["bf10"] == pytest.approx(r["bf10"])
    # the mean-difference CI is mean ± t_crit * SE
    se = d.std(ddof=1) / math.sqrt(8)
    assert r["ttest"]["mean_diff_ci"] == pytest.approx(
        [d.mean() - sps.t.ppf(0.975, 7) * se, d.mean() + sps.t.ppf(0.975, 7) * se])


def test_dz_ci_inverts_the_noncentral_t():
    for t, n in ((2.0, 10), (-0.5, 5), (4.0, 30)):
        lo, hi = stats.dz_ci(t, n, 0.95)
        df = n - 1
        assert sps.nct.cdf(t, df, lo * math.sqrt(n)) == pytest.approx(0.975, abs=1e-6)
        assert sps.nct.cdf(t, df, hi * math.sqrt(n)) == pytest.approx(0.025, abs=1e-6)
    # wider with fewer participants
    assert np.diff(stats.dz_ci(1.0, 5, 0.95)) > np.diff(stats.dz_ci(1.0 * math.sqrt(4), 20,
                                                                   0.95))


def test_untestable_pairs_say_so():
    r = _paired([1.0, 2.0], [1.5, 2.5])
    assert r["status"].startswith("not testable") and "ttest" not in r
    r = _paired([1.0, 2.0, 3.0], [2.0, 3.0, 4.0])  # constant difference
    assert r["status"].startswith("not testable")


def test_paired_section_on_paper_data(paper_out):
    sec = stats.paired_section(paper_out, stats.StatsConfig())
    assert [t["task"] for t in sec["tasks"]] == list(schema.TASKS)
    raw = [t["ttest"]["p"] for t in sec["tasks"]]
    holm = [t["ttest"]["p_holm"] for t in sec["tasks"]]
    assert all(h >= p - 1e-12 for p, h in zip(raw, holm, strict=True))
    assert min(holm) == pytest.approx(min(1.0, 5 * min(raw)))
    for t in sec["tasks"]:
        assert t["n"] == 5 and t["wilcoxon"]["min_attainable_p"] == pytest.approx(0.0625)
        assert t["bf10"] > 0
        na = paper_out[(paper_out.task == t["task"]) & (paper_out.mapping == "NA-PM")]
        assert t["mean_na"] == pytest.approx(na.duration_s.mean())
    ov = sec["overall"]
    assert ov["n"] == 5 and ov["status"] == "ok"
    pw = sec["power"]
    assert pw["n_paired_at_medium"] == 34  # n for d_z = 0.5, alpha 0.05, power 0.8
    assert pw["n_per_group_independent_at_medium"] == 64
    assert pw["n_paired_at_observed"] >= 2


def test_power_at_observed_effect_hits_the_target():
    from statsmodels.stats.power import TTestPower

    pw = stats.power_analysis(0.8, stats.StatsConfig())
    n = pw["n_paired_at_observed"]
    assert TTestPower().power(0.8, n, 0.05) >= 0.8 > TTestPower().power(0.8, n - 1, 0.05)
    assert stats.power_analysis(0.0, stats.StatsConfig())["n_paired_at_observed"] is None


def test_likert_medians_iqr_and_wilcoxon(tmp_path):
    rng = np.random.default_rng(3)
    ps = []
    for i in range(1, 9):
        a, b = rng.integers(3, 6), rng.integers(1, 4)
        write_participant(tmp_path, f"sim{i}", source="simulated",
                          likert=f"mapping,question,answer\nNA-PM,Q1,{a}\nTPS-PM,Q1,{b}\n"
                                 f"NA-PM,Q2,3\nTPS-PM,Q2,3\n")
    ps = load_root(tmp_path, source="simulated")
    from analysis.participants import likert_frame

    lk = stats.likert_section(likert_frame(ps), ps)
    q1 = lk["questions"]["Q1"]
    na = likert_frame(ps).query("question == 'Q1' and mapping == 'NA-PM'").answer
    assert q1["NA-PM"]["median"] == na.median()
    assert q1["NA-PM"]["iqr"] == pytest.approx(na.quantile(0.75) - na.quantile(0.25))
    assert q1["wilcoxon"]["status"] == "ok" and q1["wilcoxon"]["n_pairs"] == 8
    assert lk["questions"]["Q2"]["wilcoxon"]["status"].startswith("not testable")
    empty = stats.likert_section(likert_frame([]), [])
    assert empty["status"] == "absent"


def test_sources_are_analysed_separately(tmp_path):
    real = load_root(PAPER_ROOT, source="real")
    for i in range(1, 4):
        write_participant(tmp_path, f"sim{i}", source="simulated")
    sim = load_root(tmp_path, source="simulated")
    res = stats.compute(real, sim)
    assert res["summary"]["real"]["participants"] == ["p1", "p2", "p3", "p4", "p5"]
    assert res["summary"]["simulated"]["participants"] == ["sim1", "sim2", "sim3"]
    assert res["paired"]["real"]["overall"]["n"] == 5
    assert res["paired"]["simulated"]["overall"]["n"] == 3
    alone = stats.compute(real, [])
    assert alone["summary"]["real"] == res["summary"]["real"]
    assert alone["summary"]["simulated"]["status"] == "missing"
    assert alone["likert"]["real"]["status"] == "absent"
    assert "does not publish" in alone["likert"]["real"]["reason"]
    assert set(res["outcomes"].source) == {"real", "simulated"}


def test_describe_matches_pandas(paper_out):
    rows = pd.DataFrame(stats.describe(paper_out))
    for r in rows.itertuples():
        d = paper_out[(paper_out.task == r.task) & (paper_out.mapping == r.mapping)].duration_s
        assert r.mean_s == pytest.approx(d.mean()) and r.median_s == pytest.approx(d.median())
        assert r.mean_per_atm == pytest.approx(d.mean() / schema.ATOMIC_MOVES[r.task])
    assert int(rows.failures.sum()) == 7


def test_stats_cli_writes_every_file_and_refuses_an_empty_dataset(tmp_path):
    import subprocess
    import sys

    from _fixtures_analysis import REPO

    out = tmp_path / "stats"
    r = subprocess.run([sys.executable, "-m", "analysis", "stats", "--real", str(PAPER_ROOT),
                        "--simulated", str(tmp_path / "none"), "--out", str(out)], cwd=REPO,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "p = 0.89955" in r.stdout
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [".pipeline-output", "participants.json", "summary.json", "paired.json", "likert.json",
         "paper.json", "paper_vs_run.json", "config.json", "models.json", "outcomes.csv",
         "likert_answers.csv"])
    r = subprocess.run([sys.executable, "-m", "analysis", "stats", "--real",
                        str(tmp_path / "none"), "--simulated", str(tmp_path / "none"),
                        "--out", str(tmp_path / "x")], cwd=REPO, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "no participants" in r.stderr
    assert not (tmp_path / "x").exists()
