"""Generate the synthetic Kinect v2 grab-and-release dataset (the embedded default)."""

from __future__ import annotations

import argparse
import hashlib
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, fields
from pathlib import Path

import numpy as np

from pipeline.cli import add_force_argument
from pipeline.episode import write_episode
from pipeline.generated import GENERATED_COMPRESSION, previous_files, remove_stale
from pipeline.profiles import profile_section
from pipeline.synth.episodes import GENERATOR, SynthConfig, generate_episode
from pipeline.synth.people import Person, sample_people
from study import outputs
from study.atomic import write_json
from study.errors import UserError

MANIFEST = "manifest.json"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, type=Path, help="folder for the .mcap episodes")
    p.add_argument("--seed", type=int, default=None, help="dataset seed (default: profile's)")
    p.add_argument("--profile", default="quick", help="profile name or .json (section synth)")
    p.add_argument("--people", type=int, default=None, help="number of people (default: profile)")
    p.add_argument("--frames", type=int, default=None,
                   help="mean frames per episode (default: profile)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="parallel processes")
    add_force_argument(p, "take over an unmarked folder that holds only episodes and a manifest")


def _one(person: Person, index: int, cfg: SynthConfig, out: Path) -> dict:
    ep, closure = generate_episode(person, index, cfg)
    path = write_episode(out / f"{ep.meta.key}.mcap", ep, compression=GENERATED_COMPRESSION)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    return {"file": path.name, "participant": ep.meta.participant, "episode": ep.meta.episode,
            "frames": len(ep), "closed_fraction": float(np.mean(ep.labels)), "sha256": digest,
            "mean_closure": float(closure.mean())}


def synthesize(out: Path, cfg: SynthConfig, seed: int, jobs: int = 1) -> dict:
    """Write every episode of the dataset into ``out`` and return the manifest."""
    if cfg.n_people < 1 or cfg.episodes_per_person < 1:
        raise UserError(f"synth: expected at least 1 person and 1 episode per person, got "
                        f"{cfg.n_people} people x {cfg.episodes_per_person} episodes")
    out.mkdir(parents=True, exist_ok=True)
    before = previous_files(out, MANIFEST, "episodes")
    people = sample_people(cfg.n_people, seed)
    tasks = [(p, e) for p in people for e in range(cfg.episodes_per_person)]
    t0 = time.perf_counter()
    if jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            results = list(pool.map(_one, *zip(*tasks, strict=True),
                                    [cfg] * len(tasks), [out] * len(tasks)))
    else:
        results = [_one(p, e, cfg, out) for p, e in tasks]
    manifest = {"generator": GENERATOR, "seed": seed, "config": asdict(cfg),
                "people": [asdict(p) for p in people], "episodes": results,
                "total_frames": sum(r["frames"] for r in results),
                "seconds": round(time.perf_counter() - t0, 1)}
    write_json(out / MANIFEST, manifest)
    remove_stale(out, before, {r["file"] for r in results})
    return manifest


def run(args: argparse.Namespace) -> int:
    outputs.claim_dir(args.out, "pipeline synth", force=args.force, own=("*.mcap", MANIFEST))
    section = profile_section(args.profile, "synth")
    known = {f.name for f in fields(SynthConfig)}
    cfg = SynthConfig(**{k: v for k, v in section.items() if k in known})
    if args.people is not None:
        cfg = SynthConfig(**{**asdict(cfg), "n_people": args.people})
    if args.frames is not None:
        cfg = SynthConfig(**{**asdict(cfg), "mean_frames": args.frames})
    seed = section.get("seed", 0) if args.seed is None else args.seed
    m = synthesize(args.out, cfg, seed, max(args.jobs, 1))
    print(f"synth: {len(m['episodes'])} episodes, {m['total_frames']} frames of "
          f"{cfg.n_people} people in {m['seconds']} s -> {args.out}")
    return 0
