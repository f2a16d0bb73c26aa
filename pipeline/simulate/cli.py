"""Simulated task trials: `simulate cohort|power|trial|scene` (docs/simulation.md)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline.atomic import atomic_path, write_json
from pipeline.errors import UserError

DEFAULT_OUT = Path("dataset/derived/simulated")
DEFAULT_REPORTS = Path("reports/simulation")


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--profile", default="quick", help="profile name or .json (default quick)")
    p.add_argument("--seed", type=int, default=None, help="cohort seed (default: profile)")
    p.add_argument("--scene", type=Path, default=None,
                   help="task scene JSON (default: the study's, pipeline/simulate/data)")
    p.add_argument("--classifier", default=None,
                   help="hand-state model (default dataset/derived/models/lrcn.safetensors)")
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
    w = sub.add_parser("power", help="power analysis and TPS-NA summary of a simulated cohort")
    _common(w)
    w.add_argument("--cohort", type=Path, default=DEFAULT_OUT,
                   help=f"folder written by `simulate cohort` (default {DEFAULT_OUT})")
    w.add_argument("--out", type=Path, default=DEFAULT_REPORTS,
                   help=f"reports folder (default {DEFAULT_REPORTS})")
    t = sub.add_parser("trial", help="simulate one attempt (and log it to rerun)")
    _common(t)
    t.add_argument("--task", required=True, help="task 1-5 (paper §7.2)")
    t.add_argument("--mapping", required=True, help="NA-PM or TPS-PM")
    t.add_argument("--participant", default="sim01", help="simulated body simNN (default sim01)")
    t.add_argument("--map", type=Path, default=None,
                   help="drive with this map file (default: calibrate the participant)")
    t.add_argument("--attempt", type=int, default=1, help="attempt number (seeds the run)")
    t.add_argument("--practice", type=float, default=None,
                   help="seconds of prior use of the mapping (default: the playground time)")
    t.add_argument("--rrd", type=Path, default=None, help="write a rerun log of the attempt")
    t.add_argument("--json", type=Path, default=None, help="write the attempt record as JSON")
    s = sub.add_parser("scene", help="validate a task-scene file and list its targets")
    s.add_argument("file", type=Path, nargs="?", default=None, help="scene JSON (default: study)")


def _config(args: argparse.Namespace) -> Any:
    from pipeline.simulate.config import load_config

    cfg = load_config(args.profile)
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
    from pipeline.simulate.cohort import Resources, default_classifier
    from pipeline.simulate.gripper import load_classifier
    from pipeline.simulate.scene import load_scene

    scene = load_scene(args.scene)
    clf = None
    if cfg.hand_source == "classifier":
        from pipeline.classify.modelfile import read_meta
        from pipeline.teleop.components import check_classifier
        from pipeline.teleop.config import load_config as teleop_config

        clf = str(args.classifier or default_classifier())
        model = load_classifier(clf)  # refuse a missing model before any work starts
        # the hand crops are cut as the teleop loop cuts them: the model must fit that
        check_classifier(read_meta(clf), int(model.config.n), teleop_config(args.profile), clf)
    return Resources(scene, cfg, args.profile, clf)


def _cohort(args: argparse.Namespace) -> int:
    from pipeline.simulate.cohort import draw_cohort, write_cohort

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


def _power(args: argparse.Namespace) -> int:
    from analysis.participants import likert_frame, load_root, trials_frame
    from pipeline.simulate.cohort import COHORT_FILE, draw_cohort, natural_index
    from pipeline.simulate.power import cohort_summary, power_analysis

    cohort_path = args.cohort / COHORT_FILE
    if not cohort_path.is_file():
        raise UserError(f"{cohort_path}: no simulated cohort (run `python -m pipeline simulate "
                        "cohort` first)")
    cohort = json.loads(cohort_path.read_text())
    cfg = _config(args)
    source = str(cohort.get("config", {}).get("hand_source", cfg.hand_source))
    if args.hand_source is not None and args.hand_source != source:
        raise UserError(f"--hand-source {args.hand_source}: the cohort in {args.cohort} was "
                        f"simulated with {source!r}; the pool must use the same")
    cfg = dataclasses.replace(cfg, seed=int(cohort["seed"]), hand_source=source)
    people = load_root(args.cohort / "participants", source="simulated")
    trials = trials_frame(people)
    drawn = max([natural_index(p) for p in cohort["participants"]]
                + [natural_index(e["id"]) for e in cohort["excluded"]])
    extra = max(cfg.power_pool - len(people), 0)
    records: list[dict[str, Any]] = []
    excluded: list[Any] = []
    extra_trials = pd.DataFrame(columns=trials.columns)
    if extra:
        res = _resources(args, cfg)
        records, excluded = draw_cohort(extra, res, cfg.jobs, start=drawn)
        rows = [{"participant": r["id"], "source": "simulated", **t}
                for r in records for t in r["trials"]]
        extra_trials = pd.DataFrame(rows)
    pool = (pd.concat([trials, extra_trials[trials.columns]], ignore_index=True) if extra
            else trials)
    # the pool files are declared outputs of this command: written on every run, even empty
    with atomic_path(args.cohort / "pool" / "trials.csv", suffix=".csv") as tmp:
        extra_trials.to_csv(tmp, index=False)
    write_json(args.cohort / "pool" / "pool.json",
               {"participants": [r["id"] for r in records], "excluded": excluded,
                "seed": cfg.seed, "profile": args.profile})
    rows, doc = power_analysis(pool, tuple(cfg.power_n), cfg.power_reps, cfg.alpha,
                               cfg.target_power, cfg.seed)
    rows = [{"hand_source": cfg.hand_source, **r} for r in rows]
    doc.update({"label": "SIMULATED participants (pipeline.simulate)",
                "hand_source": cfg.hand_source, "cohort": cohort["participants"],
                "profile": args.profile, "config": cfg.to_dict()})
    ideal_doc = None
    if cfg.compare_ideal and cfg.hand_source != "ideal":
        # the same people with a perfect hand-state reader: the mappings' effect alone
        icfg = dataclasses.replace(cfg, hand_source="ideal")
        ires = _resources(args, icfg)
        irecs, _ = draw_cohort(cfg.power_pool, ires, cfg.jobs)
        itrials = pd.DataFrame([{"participant": r["id"], "source": "simulated", **t}
                                for r in irecs for t in r["trials"]])
        irows, ideal_doc = power_analysis(itrials, tuple(cfg.power_n), cfg.power_reps,
                                          cfg.alpha, cfg.target_power, cfg.seed)
        rows += [{"hand_source": "ideal", **r} for r in irows]
        doc["ideal_hand_source"] = ideal_doc
    summary = cohort_summary(trials, likert_frame(people), cfg.alpha)
    summary.update({"label": "SIMULATED participants (pipeline.simulate); Likert answers come "
                             "from the response model of pipeline/simulate/likert.py",
                    "pool": {k: v["pool"] for k, v in doc["tasks"].items()},
                    "n_for_target_power": {k: {"resampled": v["n_for_target_resampled"],
                                               "analytic": v["n_for_target_analytic"]}
                                           for k, v in doc["tasks"].items()},
                    "target_power": cfg.target_power, "bank": cohort.get("bank", {}),
                    "profile": args.profile})
    if ideal_doc is not None:
        summary["ideal_hand_source"] = {
            "what": "the same pool with a perfect hand-state reader (no classifier errors)",
            "pool": {k: v["pool"] for k, v in ideal_doc["tasks"].items()},
            "n_for_target_power": {k: {"resampled": v["n_for_target_resampled"],
                                       "analytic": v["n_for_target_analytic"]}
                                   for k, v in ideal_doc["tasks"].items()}}
    args.out.mkdir(parents=True, exist_ok=True)
    with atomic_path(args.out / "power.csv", suffix=".csv") as tmp:
        pd.DataFrame(rows).to_csv(tmp, index=False)
    write_json(args.out / "power.json", doc)
    write_json(args.out / "summary.json", summary)
    for key, v in doc["tasks"].items():
        t = summary["tasks"][key]
        n80 = v["n_for_target_resampled"] or v["n_for_target_analytic"]
        line = (f"task {key}: cohort diff {t['mean_diff']:+.2f} (p {t['p']:.3g}), pool d_z "
                f"{v['pool']['dz']:+.2f}, n for {cfg.target_power:.0%} power: {n80}"
                if t["mean_diff"] is not None and v["pool"]["dz"] is not None
                else f"task {key}: not enough pairs")
        if ideal_doc is not None and ideal_doc["tasks"][key]["pool"]["dz"] is not None:
            iv = ideal_doc["tasks"][key]
            line += (f"; ideal hands: d_z {iv['pool']['dz']:+.2f}, n "
                     f"{iv['n_for_target_resampled'] or iv['n_for_target_analytic']}")
        print(line)
    return 0


def _trial(args: argparse.Namespace) -> int:
    from pipeline.mapping.mapfile import load_map
    from pipeline.simulate.cohort import (
        _model,
        _workspace,
        attempt_rng,
        calibrate,
    )
    from pipeline.simulate.gripper import (
        IdealHandState,
        ReplayHandState,
        closure_shift,
        record_bank,
    )
    from pipeline.simulate.maps import MAPPINGS, from_pose_map
    from pipeline.simulate.participant import sample_participants
    from pipeline.simulate.tasks import get_task
    from pipeline.simulate.trial import AttemptRunner
    from pipeline.teleop.config import load_config as teleop_config

    task = get_task(args.task)
    if args.mapping not in MAPPINGS:
        raise UserError(f"unknown mapping {args.mapping!r}: expected one of "
                        f"{', '.join(MAPPINGS)}")
    m = re.fullmatch(r"sim([0-9]{1,4})", args.participant)
    if m is None or int(m.group(1)) < 1:
        raise UserError(f"--participant {args.participant!r}: expected a simulated body "
                        "sim01, sim02, ...")
    cfg = _config(args)
    res = _resources(args, cfg)
    k = int(m.group(1))
    sp = sample_participants(k, cfg.seed, cfg.noise_scale)[k - 1]
    pm = load_map(args.map) if args.map is not None else calibrate(sp, args.profile)[0]
    ws, clamp = _workspace(args.profile)
    mapping = from_pose_map(pm, args.mapping, sp, ws, clamp)
    tcfg = teleop_config(args.profile)
    rng = attempt_rng(cfg, sp, MAPPINGS.index(args.mapping), task.number, args.attempt)
    if cfg.hand_source == "classifier":
        bank = record_bank(sp, _model(res.classifier), cfg.bank_frames, cfg.seed, tcfg.crop)
        hands: Any = ReplayHandState(bank, rng)
    else:
        hands = IdealHandState(int(round(sp.person.closing_frames)))
    practice = cfg.playground_s if args.practice is None else args.practice
    r = AttemptRunner(task, res.scene, sp, mapping, hands, closure_shift(sp.person), rng, tcfg,
                      dataclasses.replace(cfg.trial, keep_log=True), cfg.physics, practice,
                      1.0, args.attempt).run()
    record = {**r.summary(), "participant": sp.pid, "map": str(args.map or "calibrated"),
              "moves": r.moves, "events": r.events}
    if args.json is not None:
        write_json(args.json, record)
    if args.rrd is not None:
        from pipeline.viz.trial import log_trial

        log_trial(r, res.scene, args.rrd, f"{sp.pid}-task{task.number}-{args.mapping}")
    print(json.dumps(r.summary(), default=float))
    return 0


def _scene(args: argparse.Namespace) -> int:
    from pipeline.simulate.scene import load_scene

    scene = load_scene(args.file)
    for name, p in scene.targets().items():
        print(f"{name}: {np.round(p, 4).tolist()}")
    print(f"scene ok: {scene.source}", file=sys.stderr)
    return 0


def run(args: argparse.Namespace) -> int:
    return {"cohort": _cohort, "power": _power, "trial": _trial, "scene": _scene}[args.action](
        args)
