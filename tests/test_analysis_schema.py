"""The participant folder schema: every rule rejects its bad input naming file, row and rule."""

from __future__ import annotations

import json
import math
import re

import pytest
from _fixtures_analysis import TRIALS_HEADER, complete_trials, write_participant

from analysis import schema
from analysis.participants import load_participant, load_root
from study.errors import UserError


def _trials(*rows: str) -> str:
    return TRIALS_HEADER + "\n".join(rows) + "\n"


# (trials.csv text, expected row, expected rule, a word of the message)
BAD_TRIALS = {
    "unknown task": (_trials("6,NA-PM,1,success,10"), 1, "task", "task number 1-5"),
    "task not an integer": (_trials("1.5,NA-PM,1,success,10"), 1, "task", "task number"),
    "unknown mapping": (_trials("1,TPS,1,success,10"), 1, "mapping", "NA-PM|TPS-PM"),
    "mapping wrong case": (_trials("1,na-pm,1,success,10"), 1, "mapping", "NA-PM|TPS-PM"),
    "attempt zero": (_trials("1,NA-PM,0,success,10"), 1, "attempt", "integer 1-3"),
    "attempt not a number": (_trials("1,NA-PM,one,success,10"), 1, "attempt", "integer"),
    "unknown outcome": (_trials("1,NA-PM,1,ok,10"), 1, "outcome", "success|fail"),
    "duration zero": (_trials("1,NA-PM,1,success,0"), 1, "duration-positive", "> 0"),
    "duration negative": (_trials("1,NA-PM,1,success,-3.2"), 1, "duration-positive", "> 0"),
    "duration infinite": (_trials("1,NA-PM,1,success,inf"), 1, "duration-positive", "finite"),
    "duration NaN": (_trials("1,NA-PM,1,success,nan"), 1, "duration-positive", "finite"),
    "duration not numeric": (_trials("1,NA-PM,1,success,12s"), 1, "duration-number",
                             "number of seconds"),
    "success without duration": (_trials("1,NA-PM,1,success,"), 1, "duration-required",
                                 "needs its duration"),
    "duplicate attempt": (_trials("1,NA-PM,1,fail,", "1,NA-PM,1,success,9"), 2,
                          "attempt-unique", "already given in row 1"),
    "gap in attempts": (_trials("1,NA-PM,1,fail,", "1,NA-PM,3,success,9"), 2,
                        "attempt-sequence", "without gaps"),
    "two successes": (_trials("1,NA-PM,1,success,8", "1,NA-PM,2,success,9"), 2,
                      "after-success", "a success ends the task"),
    "attempt after success": (_trials("1,NA-PM,1,success,8", "1,NA-PM,2,fail,"), 2,
                              "after-success", "after the success"),
    "success after third failure": (_trials("2,TPS-PM,1,fail,", "2,TPS-PM,2,fail,",
                                            "2,TPS-PM,3,fail,", "2,TPS-PM,4,success,20"), 4,
                                    "after-third-failure", "success after a third failure"),
    "fourth failure": (_trials("2,TPS-PM,1,fail,", "2,TPS-PM,2,fail,", "2,TPS-PM,3,fail,",
                               "2,TPS-PM,4,fail,"), 4, "max-attempts", "at most 3 attempts"),
    "ends with an early failure": (_trials("3,NA-PM,1,fail,", "3,NA-PM,2,fail,"), 2,
                                   "incomplete", "no attempt 3 follows"),
    "wrong field count": (_trials("1,NA-PM,1,success"), 1, "columns", "4 fields, expected 5"),
}


@pytest.mark.parametrize("case", sorted(BAD_TRIALS))
def test_each_bad_trial_row_is_rejected_with_file_row_and_rule(tmp_path, case):
    text, row, rule, words = BAD_TRIALS[case]
    path = tmp_path / "trials.csv"
    path.write_text(text)
    with pytest.raises(UserError) as info:
        schema.read_trials(path)
    msg = str(info.value)
    assert str(path) in msg
    assert f"row {row}" in msg
    assert f"[{rule}]" in msg
    assert words in msg
    assert "\n" not in msg


def test_rows_are_rejected_wherever_they_sit_in_the_file(tmp_path):
    good = complete_trials().splitlines()
    text = "\n".join(good[:4] + ["5,TPS-PM,2,success,-1"] + good[4:]) + "\n"
    path = tmp_path / "trials.csv"
    path.write_text(text)
    with pytest.raises(UserError, match=r"row 4: duration_s .*\[duration-positive\]"):
        schema.read_trials(path)


@pytest.mark.parametrize("header", ["task,mapping,attempt,outcome",
                                    "task,mapping,attempt,outcome,duration",
                                    "task,mapping,attempt,outcome,duration_s,extra"])
def test_header_must_name_exactly_the_columns(tmp_path, header):
    path = tmp_path / "trials.csv"
    path.write_text(header + "\n")
    with pytest.raises(UserError, match=r"\[columns\]"):
        schema.read_trials(path)


def test_empty_and_missing_trials_files(tmp_path):
    path = tmp_path / "trials.csv"
    with pytest.raises(UserError, match="missing file"):
        schema.read_trials(path)
    path.write_text("")
    with pytest.raises(UserError, match=r"empty file.*\[columns\]"):
        schema.read_trials(path)
    path.write_text(TRIALS_HEADER)
    with pytest.raises(UserError, match=r"no trials.*\[empty\]"):
        schema.read_trials(path)


def test_good_trials_parse_and_failed_attempts_may_lack_a_time(tmp_path):
    path = tmp_path / "trials.csv"
    path.write_text(_trials("4,TPS-PM,1,fail,", "4,TPS-PM,2,fail,12.5", "4,TPS-PM,3,success,31",
                            "1,NA-PM,1,success,13.3", "5,NA-PM,1,fail,", "5,NA-PM,2,fail,",
                            "5,NA-PM,3,fail,"))
    df = schema.read_trials(path)
    assert list(df.columns) == list(schema.TRIAL_COLUMNS)
    assert len(df) == 7
    t4 = df[(df.task == 4)]
    assert list(t4.attempt) == [1, 2, 3] and list(t4.outcome) == ["fail", "fail", "success"]
    assert math.isnan(t4.duration_s.iloc[0]) and t4.duration_s.iloc[1] == 12.5
    # three failures and no success is a complete (failed) task
    assert list(df[df.task == 5].outcome) == ["fail"] * 3


def test_row_order_in_the_file_does_not_matter(tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    rows = ["3,NA-PM,1,fail,", "3,NA-PM,2,success,36.1", "1,TPS-PM,1,success,19.1"]
    a.write_text(_trials(*rows))
    b.write_text(_trials(*reversed(rows)))
    assert schema.read_trials(a).equals(schema.read_trials(b))


BAD_LIKERT = {
    "answer 0": ("NA-PM,Q1,0", "likert-range", "integer 1-5"),
    "answer 6": ("NA-PM,Q1,6", "likert-range", "integer 1-5"),
    "answer 3.5": ("NA-PM,Q2,3.5", "likert-range", "integer 1-5"),
    "answer text": ("NA-PM,Q2,good", "likert-range", "integer 1-5"),
    "unknown question": ("NA-PM,Q3,2", "question", "Q1|Q2"),
    "unknown mapping": ("AFFINE,Q1,2", "mapping", "NA-PM|TPS-PM"),
}


@pytest.mark.parametrize("case", sorted(BAD_LIKERT))
def test_each_bad_likert_row_is_rejected(tmp_path, case):
    row, rule, words = BAD_LIKERT[case]
    path = tmp_path / "likert.csv"
    path.write_text("mapping,question,answer\nTPS-PM,Q1,3\n" + row + "\n")
    with pytest.raises(UserError) as info:
        schema.read_likert(path)
    msg = str(info.value)
    assert str(path) in msg and "row 2" in msg and f"[{rule}]" in msg and words in msg


def test_likert_answer_given_twice_is_rejected(tmp_path):
    path = tmp_path / "likert.csv"
    path.write_text("mapping,question,answer\nNA-PM,Q1,3\nNA-PM,Q1,4\n")
    with pytest.raises(UserError, match=r"row 2: Q1 for NA-PM already answered in row 1 "
                                        r"\[likert-unique\]"):
        schema.read_likert(path)


@pytest.mark.parametrize("pid", ["p1", "p5", "sim01", "syn07", "abcd1234", "x0", "P1",
                                 "subject-07", "lab_A3", "u" * 64])
def test_documented_ids_are_accepted(pid):
    assert schema.check_participant_id(pid) == pid


@pytest.mark.parametrize("pid", ["", "p1/", "../p1", "p1/../p2", "/p1", "p 1", "p1\n", "p1.json",
                                 ".p1", "..", "john.smith", "-p1", "_p1", "p1\\p2", "p1:", "u" * 65,
                                 "con", "NUL", "com1", "pé", None, 7])
def test_malformed_ids_are_refused(pid):
    with pytest.raises(UserError, match=re.escape(schema.ID_FORM)):
        schema.check_participant_id(pid)


def test_one_id_rule_for_participants_and_episodes():
    from pipeline.episode import check_id as episode_check_id
    from study import ids

    assert episode_check_id is ids.check_id and schema.check_participant_id is \
        ids.check_participant_id


INFO_CASES = {
    "unknown source": ({"source": "pilot"}, "source"),
    "missing provenance": ({"provenance": None}, "provenance"),
    "blank provenance": ({"provenance": "  "}, "provenance"),
    "malformed id": ({"id": "p1/.."}, "id"),
    "unknown field": ({"name": "Jane Doe"}, "name"),
    "order with one mapping": ({"mapping_order": ["NA-PM", "NA-PM"]}, "mapping_order"),
    "calibration with a path": ({"calibration": "../calib.mcap"}, "calibration"),
    "free text of Q1": ({"free_text": {"Q1": "smooth"}}, "free_text"),
    "schema version": ({"schema_version": 2}, "schema_version"),
}


@pytest.mark.parametrize("case", sorted(INFO_CASES))
def test_participant_json_rules(tmp_path, case):
    change, field = INFO_CASES[case]
    meta = {"schema_version": 1, "id": "p1", "source": "real", "provenance": "x", **change}
    meta = {k: v for k, v in meta.items() if v is not None}
    path = tmp_path / "participant.json"
    path.write_text(json.dumps(meta))
    with pytest.raises(UserError, match=rf"{re.escape(str(path))}: field '{field}.*"
                                        r"\[participant-json\]"):
        schema.read_participant_json(path)


def test_participant_json_not_json(tmp_path):
    path = tmp_path / "participant.json"
    path.write_text("{id: p1")
    with pytest.raises(UserError, match="not valid JSON"):
        schema.read_participant_json(path)


def test_folder_rules(tmp_path):
    d = write_participant(tmp_path, "p7", folder="p8")
    with pytest.raises(UserError, match=r"id 'p7' differs from the folder name 'p8' "
                                        r"\[id-folder\]"):
        load_participant(d)
    d = write_participant(tmp_path, "p9")
    (d / "notes.txt").write_text("x")
    with pytest.raises(UserError, match=r"unexpected entry 'notes.txt'.*\[files\]"):
        load_participant(d)
    (d / "notes.txt").unlink()
    (d / ".DS_Store").write_text("x")  # hidden files are ignored
    assert load_participant(d).id == "p9"
    d = write_participant(tmp_path, "p10", calibration="calibration.mcap")
    with pytest.raises(UserError, match=r"calibration 'calibration.mcap' but the file is "
                                        r"missing \[calibration\]"):
        load_participant(d)
    (d / "trials.csv").unlink()
    with pytest.raises(UserError, match="trials.csv: missing file"):
        load_participant(tmp_path / "p10")


def test_roots_hold_one_source_and_skip_hidden_and_plain_files(tmp_path):
    write_participant(tmp_path, "p2")
    write_participant(tmp_path, "p10")
    write_participant(tmp_path, "p1")
    (tmp_path / "PROVENANCE.md").write_text("notes")
    (tmp_path / ".p3.tmp123").mkdir()  # leftover of an interrupted add
    assert [p.id for p in load_root(tmp_path, source="real")] == ["p1", "p2", "p10"]
    write_participant(tmp_path, "sim1", source="simulated")
    with pytest.raises(UserError, match=r"source 'simulated' .*\[source-root\]"):
        load_root(tmp_path, source="real")
    (tmp_path / "bad.name").mkdir()
    with pytest.raises(UserError, match="folder name is not a participant id"):
        load_root(tmp_path)
    assert load_root(tmp_path / "absent") == []


def test_committed_paper_participants_are_table4_exactly():
    from _fixtures_analysis import PAPER_ROOT

    ps = {p.id: p for p in load_root(PAPER_ROOT, source="real")}
    assert sorted(ps) == ["p1", "p2", "p3", "p4", "p5"]
    for p in ps.values():
        assert not p.has_likert  # not published, not invented
        assert "Table 4" in p.info.provenance["citation"]
        assert p.info.mapping_order == ("NA-PM", "TPS-PM")
    # p3's TPS-PM task 4 is "F, F, 31.0"; p5's TPS-PM task 2 is "F, 15.0"
    t = ps["p3"].trials
    cell = t[(t.task == 4) & (t.mapping == "TPS-PM")]
    assert list(cell.outcome) == ["fail", "fail", "success"] and cell.duration_s.iloc[2] == 31.0
    t = ps["p5"].trials
    cell = t[(t.task == 2) & (t.mapping == "TPS-PM")]
    assert list(cell.outcome) == ["fail", "success"] and cell.duration_s.iloc[1] == 15.0
    n_fail = sum(int((p.trials.outcome == "fail").sum()) for p in ps.values())
    assert n_fail == 7  # the seven F of Table 4
