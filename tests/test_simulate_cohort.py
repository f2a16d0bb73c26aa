"""The simulated cohort: participant folders in the study schema, exclusions, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from _fixtures_simulate import ROOT, participants, pose_map, run_cli, scene_and_clamp

from analysis.participants import load_root
from pipeline.mapping.mapfile import save_map
from pipeline.simulate import cohort as cohort_mod
from pipeline.simulate.cohort import Resources, draw_cohort, mapping_order, write_cohort
from pipeline.simulate.config import SimulateConfig
from pipeline.simulate.maps import from_pose_map
from pipeline.simulate.tasks import TASKS
from study.errors import UserError


def test_participant_without_an_accepted_calibration_is_refused(tmp_path):
    p = participants(1)[0]
    _, ws, clamp = scene_and_clamp()
    with pytest.raises(UserError, match="no accepted calibration"):
        from_pose_map(pose_map(p, accepted=False), "TPS-PM", p, ws, clamp)
    path = save_map(tmp_path / "sim01.json", pose_map(p, accepted=False))
    r = run_cli("simulate", "trial", "--task", "1", "--mapping", "NA-PM", "--map", str(path),
                "--hand-source", "ideal")
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "no accepted calibration" in r.stderr


def test_missing_classifier_model_is_refused_with_one_line(tmp_path):
    r = run_cli("simulate", "cohort", "--out", str(tmp_path / "sim"), "--classifier",
                str(tmp_path / "none.safetensors"))
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "classifier model" in r.stderr
    assert not (tmp_path / "sim").exists()


def test_pool_and_power_without_a_cohort_are_refused(tmp_path):
    r = run_cli("simulate", "pool", "--cohort", str(tmp_path), "--hand-source", "ideal")
    assert r.returncode == 2 and "no simulated cohort" in r.stderr
    r = run_analysis("power", "--cohort", str(tmp_path), "--out", str(tmp_path / "r"))
    assert r.returncode == 2 and "no simulated cohort" in r.stderr
    assert not (tmp_path / "r").exists()


def test_counterbalanced_order():
    orders = [mapping_order(i) for i in range(4)]
    assert orders[0] == orders[2] == ("NA-PM", "TPS-PM")
    assert orders[1] == orders[3] == ("TPS-PM", "NA-PM")


def test_cohort_writes_valid_simulated_participant_folders(tmp_path):
    scene = scene_and_clamp()[0]
    cfg = SimulateConfig(n_participants=1, hand_source="ideal", jobs=1)
    res = Resources(scene, cfg, "quick", None)
    records, excluded = draw_cohort(1, res, 1)
    assert not excluded and records[0]["id"] == "sim01"
    write_cohort(tmp_path, records, excluded, cfg, "quick", None, scene)
    (p,) = load_root(tmp_path / "participants", source="simulated")
    assert p.id == "sim01" and p.info.source == "simulated"
    assert "SIMULATED" in p.info.provenance["likert"]
    assert list(p.info.mapping_order) == ["NA-PM", "TPS-PM"]
    t = p.trials
    assert set(t["task"]) == set(TASKS) and set(t["mapping"]) == {"NA-PM", "TPS-PM"}
    assert sorted(zip(p.likert["mapping"], p.likert["question"], strict=True)) == [
        ("NA-PM", "Q1"), ("NA-PM", "Q2"), ("TPS-PM", "Q1"), ("TPS-PM", "Q2")]
    assert p.likert["answer"].between(1, 5).all()
    rec = json.loads((tmp_path / "records" / "sim01.json").read_text())
    assert len(rec["attempts"]) == len(t)
    assert (tmp_path / "maps" / "sim01.json").is_file()
    cohort = json.loads((tmp_path / "cohort.json").read_text())
    assert cohort["participants"] == ["sim01"] and cohort["config"]["hand_source"] == "ideal"


def test_excluded_participants_are_replaced(monkeypatch):
    def fake(index, sp, res, keep=None):
        if sp.pid == "sim02":
            raise UserError("participant sim02: no accepted calibration after 3 attempts")
        return {"id": sp.pid, "index": index}

    monkeypatch.setattr(cohort_mod, "run_participant", fake)
    res = Resources(scene_and_clamp()[0], SimulateConfig(), "quick", None)
    done, excluded = draw_cohort(3, res, jobs=1)
    assert [r["id"] for r in done] == ["sim01", "sim03", "sim04"]
    assert [e["id"] for e in excluded] == ["sim02"]
    assert "no accepted calibration" in excluded[0]["excluded"]


def test_participants_are_deterministic_for_a_seed():
    a = [p.traits for p in participants(3, seed=0)]
    b = [p.traits for p in cohort_mod.sample_participants(3, 0)]
    assert a == b
    c = [p.traits for p in cohort_mod.sample_participants(3, 1)]
    assert a != c
    assert np.allclose(participants(3, seed=0)[2].reach_m,
                       cohort_mod.sample_participants(3, 0)[2].reach_m)


def test_simulated_bodies_are_not_the_classifiers_training_people():
    from pipeline.synth.people import sample_people

    train = {(round(p.height_m, 9), round(p.hand_length_m, 9)) for p in sample_people(7, 0)}
    sim = {(round(p.person.height_m, 9), round(p.person.hand_length_m, 9))
           for p in cohort_mod.sample_participants(24, 0)}
    assert not train & sim


def test_cohort_and_power_commands_end_to_end(tmp_path):
    profile = json.loads((ROOT / "pipeline" / "profiles" / "quick.json").read_text())
    profile["simulate"] = {"n_participants": 2, "hand_source": "ideal", "power_pool": 3,
                           "power_n": [3, 6], "power_reps": 50, "jobs": 1,
                           "compare_ideal": False}
    prof = tmp_path / "tiny.json"
    prof.write_text(json.dumps(profile))
    out, rep = tmp_path / "sim", tmp_path / "reports"
    r = run_cli("simulate", "cohort", "--out", str(out), "--profile", str(prof))
    assert r.returncode == 0, r.stderr
    assert [p.id for p in load_root(out / "participants", source="simulated")] == \
        ["sim01", "sim02"]
    r = run_analysis("power", "--cohort", str(out), "--out", str(rep), "--profile", str(prof))
    assert r.returncode == 2 and "simulate pool" in r.stderr  # the pool is not drawn yet
    r = run_cli("simulate", "pool", "--cohort", str(out), "--profile", str(prof))
    assert r.returncode == 0, r.stderr
    assert [p.id for p in load_root(out / "pool" / "participants")] == ["sim03"]
    r = run_analysis("power", "--cohort", str(out), "--out", str(rep), "--profile", str(prof))
    assert r.returncode == 0, r.stderr
    power = json.loads((rep / "power.json").read_text())
    assert power["pool_participants"] == 3 and power["hand_source"] == "ideal"
    assert json.loads((out / "pool" / "pool.json").read_text())["participants"] == ["sim03"]
    summary = json.loads((rep / "summary.json").read_text())
    assert summary["participants"] == 2 and "SIMULATED" in summary["label"]
    assert set(summary["tasks"]) == {"1", "2", "3", "4", "5", "overall"}
    rows = (rep / "power.csv").read_text().splitlines()
    assert rows[0] == "hand_source,task,n,power,ci_low,ci_high,reps" and len(rows) == 1 + 6 * 2
    bad = run_cli("simulate", "pool", "--cohort", str(out), "--profile", str(prof),
                  "--hand-source", "classifier")
    assert bad.returncode == 2 and "must use the same" in bad.stderr
    bad = run_analysis("power", "--cohort", str(out), "--out", str(rep), "--profile",
                       str(prof), "--hand-source", "classifier")
    assert bad.returncode == 2 and "simulated with 'ideal'" in bad.stderr


def run_analysis(*args: str):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "analysis", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


def test_a_known_calibration_is_used_only_for_its_person_and_changes_nothing(tmp_path,
                                                                              monkeypatch):
    """The ideal pool takes the cohort's written maps: the participant's record is the one
    a fresh calibration gives; another person under the same id is calibrated again."""
    import dataclasses

    scene = scene_and_clamp()[0]
    cfg = SimulateConfig(n_participants=1, hand_source="ideal", jobs=1)
    res = Resources(scene, cfg, "quick", None)
    records, excluded = draw_cohort(1, res, 1)
    write_cohort(tmp_path, records, excluded, cfg, "quick", None, scene)
    known = cohort_mod.read_fitted_calibrations(tmp_path)
    def as_json(d):
        return json.dumps(d, sort_keys=True, default=str)

    assert set(known) == {"sim01"}
    assert json.loads(as_json(records[0]["map"])) == known["sim01"]["map"]

    def no_fit(sp, profile):
        raise AssertionError("calibrated again")

    monkeypatch.setattr(cohort_mod, "calibrate", no_fit)
    again, _ = draw_cohort(1, dataclasses.replace(res, calibrations=known), 1)
    assert as_json(again[0]) == as_json(records[0])
    other = {"sim01": {**known["sim01"], "seed": known["sim01"]["seed"] + 1}}
    with pytest.raises(AssertionError, match="calibrated again"):
        draw_cohort(1, dataclasses.replace(res, calibrations=other), 1)
