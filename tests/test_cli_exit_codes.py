"""Commands that would check nothing refuse with one line and exit code 2 instead of "ok"."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from _fixtures_data import small_episode

from pipeline.episode import write_episode

REPO = Path(__file__).resolve().parents[1]


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=120)


def one_line_exit_2(r: subprocess.CompletedProcess) -> str:
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


def test_participant_validate_of_a_folder_without_participants(tmp_path):
    (tmp_path / "trials.csv").write_text("task,mapping,attempt,outcome,duration_s\n")
    line = one_line_exit_2(run("analysis", "participant", "validate", str(tmp_path)))
    assert "holds no participant folders" in line
    # a file is neither a participant folder nor a root
    line = one_line_exit_2(run("analysis", "participant", "validate",
                               str(tmp_path / "trials.csv")))
    assert "not a participant folder" in line


def test_synth_with_no_people_writes_nothing(tmp_path):
    out = tmp_path / "eps"
    line = one_line_exit_2(run("pipeline", "synth", "--out", str(out), "--people", "-1"))
    assert "at least 1 person" in line
    assert not out.exists() or not list(out.iterdir())


def test_synth_removes_its_stale_episodes_and_keeps_foreign_files(tmp_path):
    out = tmp_path / "eps"
    r = run("pipeline", "synth", "--out", str(out), "--people", "2", "--frames", "8",
            "--jobs", "1")
    assert r.returncode == 0, r.stderr
    assert len(list(out.glob("*.mcap"))) == 4  # quick profile: 2 episodes per person
    r = run("pipeline", "synth", "--out", str(out), "--people", "1", "--frames", "8",
            "--jobs", "1")
    assert r.returncode == 0, r.stderr
    listed = {e["file"] for e in json.loads((out / "manifest.json").read_text())["episodes"]}
    assert {p.name for p in out.glob("*.mcap")} == listed and len(listed) == 2
    (out / "mine.mcap").write_bytes(b"a recording of someone")
    line = one_line_exit_2(run("pipeline", "synth", "--out", str(out), "--people", "1",
                               "--frames", "8", "--jobs", "1"))
    assert "did not write" in line and "mine.mcap" in line
    assert (out / "mine.mcap").read_bytes() == b"a recording of someone"


def test_ingest_with_no_valid_frame_exits_2_and_writes_nothing(tmp_path):
    ep, _ = small_episode(n_frames=6)
    blank = dataclasses.replace(ep, depth_mm=np.zeros_like(ep.depth_mm))  # no hand anywhere
    path = write_episode(tmp_path / "x.mcap", blank)
    out = tmp_path / "hands"
    line = one_line_exit_2(run("pipeline", "ingest", str(path), "--out", str(out)))
    assert "none of the 6 frames" in line and "nothing written" in line
    assert not out.exists()


def test_calibrate_index_lists_exactly_this_runs_maps(tmp_path):
    cal, maps = tmp_path / "cal", tmp_path / "maps"
    r = run("pipeline", "calibration-synth", "--out", str(cal), "--people", "2", "--jobs", "1",
            "--no-hand-prompts")  # the index is about maps; hand prompts cost 30 s
    assert r.returncode == 0, r.stderr
    r = run("pipeline", "calibrate", str(cal), "--maps", str(maps), "--exit-zero")
    assert r.returncode == 0, r.stderr
    first = json.loads((maps / "index.json").read_text())["maps"]
    assert len(first) == 2
    one = sorted(cal.glob(f"{sorted(first)[0]}_*.mcap"))
    dropped = maps / f"{sorted(first)[1]}.hand.json"  # a hand calibration of an earlier run
    dropped.write_text("{}")
    r = run("pipeline", "calibrate", *map(str, one), "--maps", str(maps), "--exit-zero")
    assert r.returncode == 0, r.stderr
    second = json.loads((maps / "index.json").read_text())["maps"]
    assert sorted(second) == sorted(first)[:1]
    assert sorted(p.stem for p in maps.glob("*.json") if p.name != "index.json"
                  and not p.name.endswith(".hand.json")) == sorted(second)
    assert not dropped.exists()  # the dropped participant's hand calibration went too
