"""The simulated study: physics speed, physics vs rules agreement, failures, out-of-sample fit.

Measured in one run:

- ``realtime_factor``: simulated seconds per wall second of one attempt in the MuJoCo world
  on one core (median over the attempts below; the rule world's beside it);
- ``physics_rules_agreement``: the same attempts (same participants, tasks, mappings and
  seeds, ideal hand source) run in both worlds; fraction with the same outcome
  (``physics_rules_agreement_fitted``: the same by the participants of the joint fit's θ);
- ``failed_attempt_fraction_ideal`` / ``_classifier``: failed attempts over all attempts of
  the fitted physics cohort (θ of the joint fit) with the ideal hand-state source and with
  the classifier (bank replay of ``--classifier``);
- `simulate fit` (profile ``simulate.fit``), which also writes
  reports/simulation/fit.{json,csv,png}: ``oos_hits_at_paper_spread_*`` (hits: the paper's
  value inside an interval no wider than a 5-person median's at the paper's own spread)
  with their cells ``oos_cells_*``; ``loto_hits`` (leave one task out over both mappings,
  the paired difference) with ``loto_cells``, ``loto_hits_width_ci`` (the same with the
  allowed width's upper 95 % bound) and ``loto_rule_power`` (how often either rule passes a
  model equal to the truth: :mod:`pipeline.simulate.hitrule`); ``overall_effect_*`` (the
  paper's mean paired difference against each fit's interval); ``failures_by_task`` of the
  joint fit's pool.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

from study.atomic import write_json  # noqa: E402
from study.errors import UserError  # noqa: E402


def _attempts(people: list[Any], maps: list[Any], cfg: Any, scene: Any, profile: str,
              world: str, tasks: tuple[int, ...]) -> list[dict[str, Any]]:
    """First attempts of ``tasks`` x both mappings per participant in ``world`` (one core)."""
    from pipeline.mapping.mapfile import map_from_dict
    from pipeline.profiles import load_section_config
    from pipeline.simulate.cohort import attempt_rng, cohort_workspace
    from pipeline.simulate.gripper import IdealHandState, closure_shift
    from pipeline.simulate.maps import MAPPINGS, from_pose_map
    from pipeline.simulate.tasks import TASKS
    from pipeline.simulate.trial import Attempt, AttemptRunner, History, RunnerConfig
    from pipeline.teleop.config import TeleopConfig

    ws, clamp = cohort_workspace(profile)
    tcfg = load_section_config(profile, "teleop", TeleopConfig)
    trial = dataclasses.replace(cfg.trial, keep_log=False, world=world)
    out = []
    for sp, doc in zip(people, maps, strict=True):
        pm = map_from_dict(doc, sp.pid)
        for mapping in MAPPINGS:
            m = from_pose_map(pm, mapping, sp, ws, clamp)
            for t in tasks:
                rng = attempt_rng(cfg, sp, MAPPINGS.index(mapping), t, 1)
                hands = IdealHandState(int(round(sp.person.closing_frames)))
                runner = AttemptRunner(
                    Attempt(TASKS[t], scene, sp, m, hands, closure_shift(sp.person), rng),
                    RunnerConfig(tcfg, trial, cfg.physics), History(cfg.playground_s))
                t0 = time.perf_counter()
                r = runner.run()
                wall = time.perf_counter() - t0
                out.append({"id": sp.pid, "mapping": mapping, "task": t, "outcome": r.outcome,
                            "failure": r.failure, "duration_s": r.duration_s, "wall_s": wall})
    return out


def _tracker_jitter(root: Path, cfg: Any) -> dict[str, Any]:
    """The real Kinect v2 body stream's hand jitter at rest (pipeline.simulate.jitter)
    against the model's: the fit pool's per-person jitter (SD per axis, m) before the fit's
    ``noise`` multiplier, and the grid of that multiplier."""
    from pipeline.simulate.jitter import rest_jitter
    from pipeline.synth.participants import sample_participants

    pool = sample_participants(cfg.fit.pool, cfg.fit.seed, cfg.noise_scale, prefix="fit")
    jit = [sp.traits.jitter_m for sp in pool]
    path = root / "kinectron-kinect2-body" / "recorded_skeleton.json"
    out: dict[str, Any] = {"model_jitter_m": {"min": min(jit), "max": max(jit)},
                           "fit_noise_axis": list(cfg.fit.noise)}
    if not path.is_file():
        return {**out, "real": None, "reason": f"no real body stream at {path}"}
    from pipeline.importers.bodies import read_body_file

    b = read_body_file(path)
    out["real"] = {"source": str(path), "frames": int(len(b.stamps_ns)),
                   "at_rest": {f"{v:g}": rest_jitter(b.stamps_ns, b.joints, max_speed=v)
                               for v in (0.05, 0.1, 0.2)}}
    return out


def _fraction(sessions: list[dict[str, Any]]) -> dict[str, Any]:
    from pipeline.simulate.fit import failure_counts

    fails, n = failure_counts(sessions)
    return {"failed": fails, "attempts": n, "fraction": fails / max(n, 1)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("bench/results/simulate.json"))
    ap.add_argument("--profile", default="quick")
    ap.add_argument("--real", type=Path, default=Path("dataset/participants"))
    ap.add_argument("--reports", type=Path, default=Path("reports/simulation"))
    ap.add_argument("--classifier", default="dataset/derived/models",
                    help="a model, or a models folder: the family chosen there on real hands")
    ap.add_argument("--real-bodies", type=Path, default=Path("../shared/data/real"),
                    help="folder of the real body streams (kinectron-kinect2-body/)")
    ap.add_argument("--people", type=int, default=2, help="participants of the agreement run")
    ap.add_argument("--cohort", type=int, default=3,
                    help="participants of the fitted physics cohort (failure fractions)")
    args = ap.parse_args()

    from pipeline.profiles import load_section_config
    from pipeline.simulate.config import SimulateConfig
    from pipeline.simulate.fit import Pool, accepted_map, write_fit
    from pipeline.simulate.fits import run_fit
    from pipeline.simulate.scene import load_scene
    from pipeline.synth.participants import sample_participants

    cfg = load_section_config(args.profile, "simulate", SimulateConfig)
    scene = load_scene()
    res: dict[str, Any] = {"machine": platform.processor() or platform.machine(),
                           "profile": args.profile}

    # 1. the same attempts in both worlds: speed and agreement
    people = sample_participants(args.people, cfg.seed + 101, cfg.noise_scale, prefix="bench")
    maps = [accepted_map((sp, args.profile)) for sp in people]
    kept = [(sp, m) for sp, m in zip(people, maps, strict=True) if m is not None]
    people, maps = [k[0] for k in kept], [k[1] for k in kept]
    runs = {w: _attempts(people, maps, cfg, scene, args.profile, w, (1, 2, 3, 4, 5))
            for w in ("physics", "rules")}
    rt = {w: float(np.median([a["duration_s"] / a["wall_s"] for a in runs[w]])) for w in runs}
    same = [a["outcome"] == b["outcome"] for a, b in zip(runs["physics"], runs["rules"],
                                                          strict=True)]
    res.update({
        "realtime_factor": rt["physics"], "realtime_factor_rules": rt["rules"],
        "physics_timestep_s": 1.0 / (cfg.trial.fps * cfg.trial.mujoco.substeps),
        "physics_substeps": cfg.trial.mujoco.substeps,
        "physics_iterations": cfg.trial.mujoco.iterations,
        "physics_rules_agreement": float(np.mean(same)), "agreement_attempts": len(same),
        "failed_fraction_same_attempts": {w: float(np.mean([a["outcome"] == "fail"
                                                            for a in runs[w]])) for w in runs},
        "attempts": runs})
    print(f"realtime factor physics {rt['physics']:.1f}, rules {rt['rules']:.1f}; agreement "
          f"{res['physics_rules_agreement']:.2f} of {len(same)}")

    res["tracker_jitter"] = _tracker_jitter(args.real_bodies, cfg)

    # 2. out-of-sample fit (ideal hands; the profile's simulate.fit, its world included)
    doc = run_fit(cfg, cfg.fit, args.real, scene, args.profile)
    write_fit(doc, args.reports)
    # hits: the paper's value inside an interval no wider than a 5-person median's at the
    # paper's own between-person spread (pipeline.simulate.fit.spread_cells)
    for key, d in (("tps_from_na", doc["tps_from_na"]), ("na_from_tps", doc["na_from_tps"])):
        res[f"oos_hits_at_paper_spread_{key}"] = d["hits"]
        res[f"oos_cells_{key}"] = [
            {k: c[k] for k in ("task", "paper", "sim_median", "lo95", "hi95", "half_width_rel",
                               "half_width_at_paper_spread", "inside", "hit")}
            for c in d["predicted"]]
        res[f"overall_effect_{key}"] = d["overall_effect"]
    joint = doc["joint"]
    res["loto_hits"] = joint["loto"]["hits"]
    res["loto_inside"] = joint["loto"]["inside"]
    res["loto_hits_width_ci"] = joint["loto"]["hits_width_ci"]
    res["loto_rule_power"] = joint["loto"]["rule_power"]
    res["loto_widest_over_paper"] = joint["loto"]["widest_over_paper"]
    res["loto_cells"] = [{k: c[k] for k in ("task", "theta", "paper_diff", "sim_diff", "lo95",
                                            "hi95", "half_width", "half_width_at_paper_spread",
                                            "half_width_allowed_upper95", "inside", "hit",
                                            "hit_width_ci")} for c in joint["loto"]["cells"]]
    res["fit_theta_joint"] = joint["theta"]
    res["overall_effect_joint"] = joint["overall_effect"]
    res["overall_effect_inside"] = joint["overall_effect"]["inside"]
    res["failures_by_task"] = joint["failures_by_task"]
    res["failures_tasks_inside"] = {m: v["tasks_inside"]
                                    for m, v in joint["failures_by_task"].items()}
    res["fit_theta_na"] = doc["tps_from_na"]["theta"]
    res["fit_theta_tps"] = doc["na_from_tps"]["theta"]
    res["failed_attempt_fraction_ideal_rules"] = doc["tps_from_na"]["failed_attempt_fraction"]
    print(f"hits at the paper's spread: {res['oos_hits_at_paper_spread_tps_from_na']}/5 TPS "
          f"from NA, {res['oos_hits_at_paper_spread_na_from_tps']}/5 NA from TPS; leave one "
          f"task out {res['loto_hits']}/5 (inside {res['loto_inside']}/5, width within its 95 % "
          f"bound {res['loto_hits_width_ci']}/5); overall effect "
          f"inside: {res['overall_effect_inside']}; failures per task inside: "
          f"{res['failures_tasks_inside']}")

    # the same attempts again by the fitted participants (θ of the NA-PM fit): does the rule
    # world agree with physics on the model that is used?
    from pipeline.simulate.fit import scale_traits

    theta = joint["theta"]  # the model fitted on both mappings
    fitted = [scale_traits(sp, theta) for sp in people]
    runs_f = {w: _attempts(fitted, maps, cfg, scene, args.profile, w, (1, 2, 3, 4, 5))
              for w in ("physics", "rules")}
    same_f = [a["outcome"] == b["outcome"] for a, b in zip(runs_f["physics"], runs_f["rules"],
                                                            strict=True)]
    res["physics_rules_agreement_fitted"] = float(np.mean(same_f))
    res["failed_fraction_same_attempts_fitted"] = {
        w: float(np.mean([a["outcome"] == "fail" for a in runs_f[w]])) for w in runs_f}
    print(f"fitted participants: agreement {res['physics_rules_agreement_fitted']:.2f}, failed "
          f"{res['failed_fraction_same_attempts_fitted']}")

    # 3. the fitted physics cohort: failed attempts with ideal hands and the classifier
    phys = dataclasses.replace(cfg, trial=dataclasses.replace(cfg.trial, world="physics"))
    cohort = sample_participants(args.cohort, cfg.seed + 202, cfg.noise_scale, prefix="bcoh")
    cmaps = [accepted_map((sp, args.profile)) for sp in cohort]
    ck = [(sp, m) for sp, m in zip(cohort, cmaps, strict=True) if m is not None]
    pool = Pool([k[0] for k in ck], [k[1] for k in ck], phys, scene, args.profile, None)
    sessions = [s for mp in ("NA-PM", "TPS-PM") for s in pool.run(theta, mp)]
    fi = _fraction(sessions)
    res["failed_attempt_fraction_ideal"] = fi["fraction"]
    res["failed_attempts_ideal"] = fi
    from pipeline.classify.deployed.load import deployed_model  # the package loads torch

    try:
        model: Path | None = deployed_model(args.classifier)
    except UserError:  # a models folder without the chosen model
        model = None
    if model is not None and model.is_file():
        from pipeline.simulate.cohort import Resources, run_participant

        rc = Resources(scene, dataclasses.replace(phys, hand_source="classifier"),
                       args.profile, str(model))
        recs = [run_participant(i, scale_traits(sp, theta), rc) for i, (sp, _) in enumerate(ck)]
        att = [a for r in recs for a in r["attempts"]]
        nf = sum(a["outcome"] == "fail" for a in att)
        res["failed_attempt_fraction_classifier"] = nf / max(len(att), 1)
        res["failed_attempts_classifier"] = {"failed": nf, "attempts": len(att),
                                             "classifier": str(model)}
    else:
        res["failed_attempt_fraction_classifier"] = None
        res["failed_attempts_classifier"] = {"reason": f"no classifier at {args.classifier}"}
    print(f"failed attempts, fitted physics cohort: ideal {fi['fraction']:.3f}, classifier "
          f"{res['failed_attempt_fraction_classifier']}")
    write_json(args.out, res)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
