"""Adding a participant: validated, atomic, refuses duplicates, bad ids and mixed sources."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from _fixtures_analysis import EXAMPLE, REPO, copy_paper, snapshot, write_participant

from analysis import participants as parts
from analysis.participants import add_participant, load_root
from study.errors import UserError


def _cli(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "analysis", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=60)


@pytest.fixture
def root(tmp_path):
    return copy_paper(tmp_path / "participants")


def test_add_copies_a_valid_folder_under_its_id(root):
    before = snapshot(root)
    target = add_participant(EXAMPLE, root, "ex1")
    assert target == root / "ex1"
    ps = {p.id: p for p in load_root(root, source=("real", "example"))}
    assert sorted(ps) == ["ex1", "p1", "p2", "p3", "p4", "p5"]
    assert ps["ex1"].info.source == "example"
    with pytest.raises(UserError, match=r"source 'example' .*\[source-root\]"):
        load_root(root, source="real")
    for name in ("participant.json", "trials.csv", "likert.csv"):
        assert (target / name).read_bytes() == (EXAMPLE / name).read_bytes()
    assert ps["ex1"].has_likert and ps["ex1"].info.free_text["Q4"]
    after = snapshot(root)
    assert {k: v for k, v in after.items() if not k.startswith("ex1")} == before
    assert not [k for k in after if k.startswith(".")]  # no temporary left behind


def test_add_defaults_the_id_to_the_one_in_the_folder(root):
    assert add_participant(EXAMPLE, root).name == "ex1"


def test_crash_mid_write_leaves_the_dataset_unchanged(root, monkeypatch):
    before = snapshot(root)
    real_copy = shutil.copyfile
    calls = []

    def crash_on_second(src, dst, *a, **k):
        calls.append(dst)
        if len(calls) == 2:
            real_copy(src, dst)  # the second file is half there when the crash comes
            raise OSError("disk full (simulated)")
        return real_copy(src, dst, *a, **k)

    monkeypatch.setattr(parts.shutil, "copyfile", crash_on_second)
    with pytest.raises(OSError, match="simulated"):
        add_participant(EXAMPLE, root, "ex1")
    assert len(calls) == 2
    assert snapshot(root) == before


def test_crash_while_replacing_keeps_the_old_participant(root, monkeypatch):
    add_participant(EXAMPLE, root, "ex1")
    before = snapshot(root)

    def crash(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(parts.shutil, "copyfile", crash)
    with pytest.raises(KeyboardInterrupt):
        add_participant(EXAMPLE, root, "ex1", replace=True)
    assert snapshot(root) == before


def test_a_copy_that_fails_validation_is_not_renamed_in(root, monkeypatch):
    before = snapshot(root)
    real_copy = shutil.copyfile

    def corrupt(src, dst, *a, **k):
        real_copy(src, dst)
        if Path(dst).name == "trials.csv":
            Path(dst).write_text("task,mapping,attempt,outcome,duration_s\n1,NA-PM,1,success,-1\n")

    monkeypatch.setattr(parts.shutil, "copyfile", corrupt)
    with pytest.raises(UserError, match=r"\[duration-positive\]"):
        add_participant(EXAMPLE, root, "ex1")
    assert snapshot(root) == before


def test_existing_id_is_refused_unless_replace(root, tmp_path):
    add_participant(EXAMPLE, root, "ex1")
    before = snapshot(root)
    with pytest.raises(UserError, match=r"participant 'ex1' already exists \(use --replace"):
        add_participant(EXAMPLE, root, "ex1")
    assert snapshot(root) == before
    src = tmp_path / "new"
    shutil.copytree(EXAMPLE, src)
    (src / "likert.csv").unlink()
    add_participant(src, root, "ex1", replace=True)
    assert not (root / "ex1" / "likert.csv").exists()
    assert not [p for p in root.iterdir() if p.name.startswith(".")]


@pytest.mark.parametrize("pid", ["../ex1", "ex1/../p1", "/tmp/ex1", "..", ".", "", "p1/",
                                 "ex1\n", "ex1 ", "ex1.json", "nul"])
def test_path_tricks_and_malformed_ids_are_refused(root, pid):
    before = snapshot(root)
    with pytest.raises(UserError, match="invalid participant id"):
        add_participant(EXAMPLE, root, pid)
    assert snapshot(root) == before


def test_id_must_match_the_folder_contents(root):
    with pytest.raises(UserError, match=r"id 'ex1' differs from the requested id 'ex2' "
                                        r"\[id-folder\]"):
        add_participant(EXAMPLE, root, "ex2")


def test_invalid_source_folder_writes_nothing(root, tmp_path):
    before = snapshot(root)
    bad = write_participant(tmp_path / "src", "ex3",
                            trials="task,mapping,attempt,outcome,duration_s\n"
                                   "7,NA-PM,1,success,3\n")
    with pytest.raises(UserError, match=r"trials.csv row 1: task .*\[task\]"):
        add_participant(bad, root, "ex3")
    with pytest.raises(UserError, match="no such folder"):
        add_participant(tmp_path / "absent", root, "ex3")
    assert snapshot(root) == before


def test_simulated_participants_cannot_enter_the_real_root(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    real = tmp_path / parts.REAL_ROOT
    real.mkdir(parents=True)
    sim = write_participant(tmp_path / "src", "sim1", source="simulated")
    with pytest.raises(UserError, match=r"source 'simulated' cannot be added .*\[source-root\]"):
        add_participant(sim, parts.REAL_ROOT, "sim1")
    assert list(real.iterdir()) == []
    assert add_participant(sim, parts.SIMULATED_ROOT, "sim1").is_dir()


def test_cli_add_and_its_user_errors(root):
    ok = _cli("participant", "add", "--id", "ex1", "--from", str(EXAMPLE), "--root", str(root))
    assert ok.returncode == 0, ok.stderr
    assert (root / "ex1" / "trials.csv").is_file()
    for args, words in [
        (["--id", "ex1"], "already exists"),
        (["--id", "../x1"], "invalid participant id"),
        (["--id", "x1"], "differs from the requested id"),
    ]:
        r = _cli("participant", "add", *args, "--from", str(EXAMPLE), "--root", str(root))
        assert r.returncode == 2
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and words in lines[0]
        assert "Traceback" not in r.stderr


def test_cli_validate(root, tmp_path):
    r = _cli("participant", "validate", str(root), str(EXAMPLE))
    assert r.returncode == 0, r.stderr
    assert "5 participants" in r.stdout and "ex1" in r.stdout
    bad = write_participant(tmp_path / "bad", "p1", likert="mapping,question,answer\n"
                                                           "NA-PM,Q1,7\n")
    r = _cli("participant", "validate", str(bad))
    assert r.returncode == 2 and "[likert-range]" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_calibration_recording_is_checked_and_copied(root, tmp_path):
    import numpy as np

    from pipeline.episode import Episode, EpisodeMeta, write_episode
    from pipeline.kinect import KINECT_V2

    def episode(pid: str) -> Episode:
        n = 3
        return Episode(meta=EpisodeMeta(participant=pid, episode="cal", kind="calibration"),
                       stamps_ns=np.arange(n, dtype=np.int64) * 33_333_333,
                       joints=np.zeros((n, 25, 3)), depth_mm=None,
                       labels=np.full(n, -1, np.int8), keyposes=np.zeros(n, np.int8),
                       intrinsics=KINECT_V2)

    src = tmp_path / "src"
    shutil.copytree(EXAMPLE, src)
    meta = json.loads((src / "participant.json").read_text())
    meta["calibration"] = "calibration.mcap"
    (src / "participant.json").write_text(json.dumps(meta))
    write_episode(src / "calibration.mcap", episode("ex2"))
    with pytest.raises(UserError, match=r"belongs to participant 'ex2', not 'ex1'"):
        add_participant(src, root, "ex1")
    write_episode(src / "calibration.mcap", episode("ex1"))
    target = add_participant(src, root, "ex1")
    assert (target / "calibration.mcap").read_bytes() == (src / "calibration.mcap").read_bytes()
    (src / "calibration.mcap").write_bytes(b"not an mcap")
    with pytest.raises(UserError, match="not an MCAP file"):
        add_participant(src, root, "ex1", replace=True)


@pytest.mark.skipif(shutil.which("make") is None, reason="needs GNU make")
def test_make_participant_adds_the_example_and_the_stats_include_it(tmp_path):
    data = tmp_path / "dataset"
    copy_paper(data / "participants")
    env = {**os.environ, "MAKEFLAGS": ""}
    common = [f"DATA={data}", "INSTALLED=", f"PY={sys.executable}"]
    r = subprocess.run(["make", "--no-print-directory", "participant", "ID=ex1",
                        f"FROM={EXAMPLE}", *common], cwd=REPO, capture_output=True, text=True,
                       timeout=60, env=env)
    assert r.returncode == 0, r.stderr
    assert (data / "participants" / "ex1" / "participant.json").is_file()
    r = subprocess.run(["make", "--no-print-directory", "participant", "ID=ex1",
                        f"FROM={EXAMPLE}", *common], cwd=REPO, capture_output=True, text=True,
                       timeout=60, env=env)
    assert r.returncode != 0 and "already exists" in r.stderr
    r = subprocess.run(["make", "--no-print-directory", "participant", *common], cwd=REPO,
                       capture_output=True, text=True, timeout=60, env=env)
    assert r.returncode != 0 and "usage: make participant" in r.stderr
    out = tmp_path / "stats"
    r = _cli("stats", "--real", str(data / "participants"), "--simulated",
             str(tmp_path / "none"), "--out", str(out))
    assert r.returncode == 0, r.stderr
    info = json.loads((out / "participants.json").read_text())
    # the invented example is its own cohort, never pooled with the real participants
    assert [p["id"] for p in info["real"]] == ["p1", "p2", "p3", "p4", "p5"]
    assert [p["id"] for p in info["example"]] == ["ex1"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["example"]["participants"] == ["ex1"]
    assert summary["real"]["participants"] == ["p1", "p2", "p3", "p4", "p5"]
    # the paper's comparison keeps to the paper's five participants, and says so
    paper = json.loads((out / "paper.json").read_text())
    assert paper["participants"] == ["p1", "p2", "p3", "p4", "p5"]
    vs_run = json.loads((out / "paper_vs_run.json").read_text())
    assert vs_run["other_participants"] == ["ex1"]
    assert any("uses p1, p2, p3, p4, p5 only" in n for n in vs_run["notes"])
    assert abs(paper["paper_ttest"]["p"] - 0.899) < 1e-3


def test_write_participant_round_trips_and_validates_before_renaming(tmp_path):
    from _fixtures_analysis import PAPER_ROOT

    from analysis.participants import load_participant, write_participant

    p3 = load_participant(PAPER_ROOT / "p3")
    info = {"schema_version": 1, "id": "sim3", "source": "simulated",
            "provenance": {"generator": "test", "seed": 3}}
    likert = pd.DataFrame({"mapping": ["NA-PM", "TPS-PM"], "question": ["Q1", "Q1"],
                           "answer": [4, 2]})
    target = write_participant(tmp_path, info, p3.trials, likert)
    back = load_participant(target)
    pd.testing.assert_frame_equal(back.trials, p3.trials)
    pd.testing.assert_frame_equal(back.likert, likert)
    assert back.info.provenance == {"generator": "test", "seed": 3}
    before = snapshot(tmp_path)
    bad = p3.trials.copy()
    bad.loc[0, "duration_s"] = -1.0
    with pytest.raises(UserError, match=r"\[duration-positive\]"):
        write_participant(tmp_path, {**info, "id": "sim4"}, bad)
    with pytest.raises(UserError, match="already exists"):
        write_participant(tmp_path, info, p3.trials)
    with pytest.raises(UserError, match="invalid participant id"):
        write_participant(tmp_path, {**info, "id": "../sim5"}, p3.trials)
    assert snapshot(tmp_path) == before
