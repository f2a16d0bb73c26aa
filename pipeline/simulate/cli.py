"""Simulated task trials: `simulate cohort|pool|trial|scene` (docs/simulation.md)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.cli import add_force_argument
from pipeline.mapping.mapfile import load_map
from pipeline.profiles import load_section_config
from pipeline.simulate.cohort import (
    IDEAL_POOL_DIR,
    POOL_DIR,
    POOL_FILE,
    Resources,
    attempt_rng,
    calibrate,
    cohort_classifier,
    cohort_workspace,
    default_classifier,
    draw_cohort,
    fitted_calibrations,
    hand_calibration,
    natural_index,
    read_fitted_calibrations,
    write_cohort,
    write_pool,
)
from pipeline.simulate.config import SimulateConfig, read_cohort_record
from pipeline.simulate.fit import write_fit
from pipeline.simulate.fits import run_fit
from pipeline.simulate.gripper import IdealHandState, ReplayHandState, closure_shift, record_bank
from pipeline.simulate.maps import MAPPINGS, from_pose_map
from pipeline.simulate.scene import load_scene
from pipeline.simulate.tasks import get_task
from pipeline.simulate.trial import Attempt, AttemptRunner, History, RunnerConfig
from pipeline.synth.participants import sample_participants
from pipeline.teleop.config import TeleopConfig
from study import outputs
from study.atomic import write_json
from study.errors import UserError
from study.folders import load_root
from study.vocabulary import mapping_name

DEFAULT_OUT = Path("dataset/derived/simulated")
DEFAULT_REPORTS = Path("reports/simulation")


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--profile", default="quick", help="profile name or .json (default quick)")
    p.add_argument("--seed", type=int, default=None, help="cohort seed (default: profile)")
    p.add_argument("--scene", type=Path, default=None,
                   help="task scene JSON (default: the study's, pipeline/simulate/data)")
    p.add_argument("--classifier", default=None,
                   help="hand-state model, or a models folder: the family chosen there on real "
                        "hands (default dataset/derived/models)")
    p.add_argument("--hand-source", choices=("classifier", "ideal"), default=None,
                   help="replay the classifier on the participant's hand, or an ideal reader")
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default: profile)")


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    c = sub.add_parser("cohort", help="simulate the default cohort into participant folders")
    _common(c)
    c.add_argument("--out", type=Path, default=DEFAULT_OUT,
                   help=f"output folder (default {DEFAULT_OUT})")
    c.add_argument("--participants", type=int, default=None,
                   help="cohort size (default: profile)")
    w = sub.add_parser("pool", help="draw the power analysis' pool of more simulated "
                       "participants (participant folders beside the cohort)")
    _common(w)
    w.add_argument("--cohort", type=Path, default=DEFAULT_OUT,
                   help=f"folder written by `simulate cohort` (default {DEFAULT_OUT}); the "
                        "pool goes to its pool/ and pool-ideal/")
    t = sub.add_parser("trial", help="simulate one attempt (and log it to rerun)")
    _common(t)
    t.add_argument("--task", required=True, help="task 1-5 (paper §7.2)")
    t.add_argument("--mapping", required=True, help="NA-PM or TPS-PM (aliases napm, tps)")
    t.add_argument("--participant", default="sim01", help="simulated body simNN (default sim01)")
    t.add_argument("--map", type=Path, default=None,
                   help="drive with this map file (default: calibrate the participant)")
    t.add_argument("--attempt", type=int, default=1, help="attempt number (seeds the run)")
    t.add_argument("--practice", type=float, default=None,
                   help="seconds of prior use of the mapping (default: the playground time)")
    t.add_argument("--rrd", type=Path, default=None, help="write a rerun log of the attempt")
    t.add_argument("--json", type=Path, default=None, help="write the attempt record as JSON")
    t.add_argument("--world", choices=("physics", "rules"), default=None,
                   help="task world of the attempt (default: profile simulate.trial.world)")
    add_force_argument(t, "replace the --rrd and --json files if they exist")
    f = sub.add_parser("fit", help="fit the participant model on one mapping's paper timings, "
                       "predict the other's (reports/simulation/fit.json)")
    _common(f)
    f.add_argument("--real", type=Path, default=Path("dataset/participants"),
                   help="the paper's participants (default dataset/participants)")
    f.add_argument("--out", type=Path, default=DEFAULT_REPORTS,
                   help=f"reports folder (default {DEFAULT_REPORTS})")
    s = sub.add_parser("scene", help="validate a task-scene file and list its targets")
    s.add_argument("file", type=Path, nargs="?", default=None, help="scene JSON (default: study)")
    s.add_argument("--physics", action="store_true",
                   help="also build every task's MuJoCo scene (overlaps, reach, URDF)")
    s.add_argument("--urdf", type=Path, default=None,
                   help="robot URDF of the physics scene (default pipeline/robot/vp6242.urdf)")


def _config(args: argparse.Namespace) -> Any:
    cfg = load_section_config(args.profile, "simulate", SimulateConfig)
    changes: dict[str, Any] = {}
    if args.seed is not None:
        changes["seed"] = args.seed
    if getattr(args, "participants", None) is not None:
        changes["n_participants"] = args.participants
    if args.hand_source is not None:
        changes["hand_source"] = args.hand_source
    if args.jobs is not None:
        changes["jobs"] = max(args.jobs, 1)
    return dataclasses.replace(cfg, **changes) if changes else cfg


def _resources(args: argparse.Namespace, cfg: Any) -> Any:
    # the classify package loads torch: not for the commands that run no classifier
    from pipeline.classify.deployed.load import deployed_model, load_classifier

    scene = load_scene(args.scene)
    clf = None
    if cfg.hand_source == "classifier":
        clf = str(deployed_model(args.classifier or default_classifier()))
        # refuse a missing model before any work starts; the hand crops are cut as the
        # teleop loop cuts them, so the model must fit that
        tcfg = load_section_config(args.profile, "teleop", TeleopConfig)
        load_classifier(clf, tcfg.crop, tcfg.window)
    return Resources(scene, cfg, args.profile, clf)


def _cohort(args: argparse.Namespace) -> int:
    outputs.claim_dir(args.out, "pipeline simulate cohort")
    cfg = _config(args)
    res = _resources(args, cfg)
    records, excluded = draw_cohort(cfg.n_participants, res, cfg.jobs)
    cohort = write_cohort(args.out, records, excluded, cfg, args.profile, res.classifier,
                          res.scene)
    fails = sum(a["outcome"] == "fail" for r in records for a in r["attempts"])
    print(f"simulate cohort: {len(cohort['participants'])} participants "
          f"({len(excluded)} excluded), {sum(len(r['attempts']) for r in records)} attempts "
          f"({fails} failed) -> {args.out}")
    return 0


def _pool(args: argparse.Namespace) -> int:
    outputs.claim_dir(args.cohort, "pipeline simulate pool", flag="--cohort")
    cohort, cfg = read_cohort_record(args.cohort, _config(args), args.hand_source)
    people = load_root(args.cohort / "participants", source="simulated")
    drawn = max([natural_index(p) for p in cohort["participants"]]
                + [natural_index(e["id"]) for e in cohort["excluded"]])
    extra = max(cfg.power_pool - len(people), 0)
    records: list[dict[str, Any]] = []
    excluded: list[dict[str, Any]] = []
    if extra:
        records, excluded = draw_cohort(extra, _resources(args, cfg), cfg.jobs, start=drawn)
    write_pool(args.cohort / POOL_DIR, records, excluded, cfg, args.profile,
               "more participants drawn after the cohort; the power analysis pools them with "
               "the cohort")
    print(f"simulate pool: {len(records)} more participants ({len(excluded)} excluded) -> "
          f"{args.cohort / POOL_DIR}")
    if cfg.compare_ideal and cfg.hand_source != "ideal":
        # the same people with a perfect hand-state reader: the mappings' effect alone
        icfg = dataclasses.replace(cfg, hand_source="ideal")
        # their calibrations are the cohort's and this pool's (same people, same profile)
        known = read_fitted_calibrations(args.cohort) if cohort.get("profile") == args.profile \
            else {}
        ires = dataclasses.replace(_resources(args, icfg),
                                   calibrations={**known, **fitted_calibrations(records)})
        irecs, iexcl = draw_cohort(cfg.power_pool, ires, cfg.jobs)
        write_pool(args.cohort / IDEAL_POOL_DIR, irecs, iexcl, icfg, args.profile,
                   "the pool's people again with a perfect hand-state reader (no classifier "
                   "errors)")
        print(f"simulate pool: {len(irecs)} participants with ideal hands -> "
              f"{args.cohort / IDEAL_POOL_DIR}")
    else:
        _remove_stale(args.cohort / IDEAL_POOL_DIR)
    return 0


def _remove_stale(folder: Path) -> None:
    """Remove an ideal-hand pool of an earlier configuration (only what ``pool`` writes)."""
    import shutil

    if (folder / POOL_FILE).is_file():
        shutil.rmtree(folder)


def _trial(args: argparse.Namespace) -> int:
    inputs = [p for p in (args.map, args.scene, args.classifier) if p]
    for flag, path in (("--rrd", args.rrd), ("--json", args.json)):
        if path is not None:
            outputs.claim_file(path, "pipeline simulate trial", force=args.force,
                               inputs=inputs, flag=flag)

    task = get_task(args.task)
    mapping_arg = mapping_name(args.mapping, "--mapping")
    m = re.fullmatch(r"sim([0-9]{1,4})", args.participant)
    if m is None or int(m.group(1)) < 1:
        raise UserError(f"--participant {args.participant!r}: expected a simulated body "
                        "sim01, sim02, ...")
    cfg = _config(args)
    res = _resources(args, cfg)
    k = int(m.group(1))
    sp = sample_participants(k, cfg.seed, cfg.noise_scale)[k - 1]
    pm = load_map(args.map) if args.map is not None else calibrate(sp, args.profile)[0]
    ws, clamp = cohort_workspace(args.profile)
    mapping = from_pose_map(pm, mapping_arg, sp, ws, clamp)
    tcfg = load_section_config(args.profile, "teleop", TeleopConfig)
    rng = attempt_rng(cfg, sp, MAPPINGS.index(mapping_arg), task.number, args.attempt)
    hand_cal = None
    if cfg.hand_source == "classifier":
        model = cohort_classifier(str(res.classifier), tcfg)  # checked against the profile's crop
        if cfg.hand_calibration:  # the participant's own crop and threshold, as in the cohort
            tcfg, hand_cal = hand_calibration(sp, res, tcfg)
        bank = record_bank(sp, model, cfg.bank_frames, cfg.seed, tcfg.crop)
        hands: Any = ReplayHandState(bank, rng)
    else:
        hands = IdealHandState(int(round(sp.person.closing_frames)))
    practice = cfg.playground_s if args.practice is None else args.practice
    trial = dataclasses.replace(cfg.trial, keep_log=True,
                                world=args.world or cfg.trial.world)
    runner = AttemptRunner(
        Attempt(task, res.scene, sp, mapping, hands, closure_shift(sp.person), rng),
        RunnerConfig(tcfg, trial, cfg.physics), History(practice, attempt=args.attempt))
    frames = getattr(runner.world, "frames", None)  # the physics world's joint states
    if frames is not None:
        runner.world.keep_frames = args.rrd is not None
    r = runner.run()
    record = {**r.summary(), "participant": sp.pid, "map": str(args.map or "calibrated"),
              "hand_calibration": hand_cal,
              "moves": r.moves, "events": r.events}
    if args.json is not None:
        write_json(args.json, record)
    if args.rrd is not None:
        from pipeline.viz.trial import log_trial  # rerun: only with --rrd

        joints = quats = None
        if frames:
            joints = np.array([f.q for f in frames])
            quats = np.array([[f.cubes[k][1] for k in r.cube_names] for f in frames])
        log_trial(r, res.scene, args.rrd, f"{sp.pid}-task{task.number}-{mapping_arg}",
                  joints=joints, cube_quats=quats)
    print(json.dumps(r.summary(), default=float))
    return 0


def _scene(args: argparse.Namespace) -> int:
    scene = load_scene(args.file)
    for name, p in scene.targets().items():
        print(f"{name}: {np.round(p, 4).tolist()}")
    if args.physics or args.urdf is not None:
        from pipeline.simulate.physics.check import check_physics_scene  # loads mujoco

        check_physics_scene(scene, args.urdf)
    print(f"scene ok: {scene.source}", file=sys.stderr)
    return 0


def _fit(args: argparse.Namespace) -> int:
    outputs.claim_dir(args.out, "pipeline simulate fit", inputs=[args.real])
    cfg = _config(args)
    fc = dataclasses.replace(cfg.fit, jobs=cfg.jobs) if args.jobs is not None else cfg.fit
    doc = run_fit(cfg, fc, args.real, load_scene(args.scene), args.profile)
    for path in write_fit(doc, args.out):
        print(f"wrote {path}")
    print(f"hits at the paper's spread: TPS-PM from NA-PM {doc['oos_hits_tps_from_na']}/5, "
          f"NA-PM from TPS-PM {doc['oos_hits_na_from_tps']}/5, leave one task out "
          f"{doc['loto_hits']}/5")
    return 0


def run(args: argparse.Namespace) -> int:
    return {"cohort": _cohort, "pool": _pool, "trial": _trial, "scene": _scene,
            "fit": _fit}[args.action](args)
