"""Per-frame latency of the teleoperation loop on one core, against the 33.3 ms frame interval.

The loop runs on recorded episodes with the project's classifier and a participant's map,
once per pose map (TPS-PM, NA-PM), with torch on one thread. Frames are decoded into memory
first (decode is timed on its own, from the file), and the first episode is run once as a
warm-up, so the figures are the steady state of a live session:

- ``median_ms``, ``p99_ms``: end-to-end latency per frame of the default map (TPS-PM): from
  a decoded frame to its gripper target and command (crop, classify, arm, filter, map,
  safety, gripper); ``median_over_frame_interval`` = median / (1000 / fps);
- ``share_<stage>``: each stage's share of the mean end-to-end time;
- ``cpu_median_ms``, ``cpu_p99_ms``: the loop thread's CPU time over the same span; where
  p99 (wall) is far above cpu_p99, the tail is the loop being preempted by other processes
  on a shared machine (``load_average_1min`` is recorded), not work it does;
- ``napm_*``: the same for NA-PM; ``decode_*``: decoding a frame from the episode file;
  ``write_*``: writing the frame's messages to the output bag (not part of end-to-end).

Writes flat JSON (``bench/results/teleop.json``) and prints the figures.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from pipeline.classify.deployed.load import deployed_model
from pipeline.episode import open_episode
from pipeline.profiles import load_section_config
from pipeline.teleop.cli import map_of
from pipeline.teleop.components import load_mapping, load_streaming_classifier
from pipeline.teleop.config import TeleopConfig
from pipeline.teleop.loop import COMPUTE_STAGES, TeleopLoop, run_loop
from pipeline.teleop.output import TeleopBagWriter
from pipeline.teleop.sources import FrameListSource
from study.atomic import write_json


def decode_ms(path: Path) -> tuple[list, np.ndarray, object, float]:
    """Frames of an episode, ms per frame of decoding them (time between frames of a pass)."""
    reader = open_episode(path, kind="hands")
    frames, dts = [], []
    t = time.perf_counter_ns()
    for f in reader.frames():
        now = time.perf_counter_ns()
        dts.append(now - t)
        frames.append(f)
        t = time.perf_counter_ns()
    return frames, np.array(dts) / 1e6, reader.intrinsics, reader.meta.fps


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=Path, nargs="+", required=True)
    maps = ap.add_mutually_exclusive_group(required=True)
    maps.add_argument("--map", type=Path)
    maps.add_argument("--maps", type=Path, help="maps folder: the first episode's participant's")
    ap.add_argument("--classifier", type=Path, required=True)
    ap.add_argument("--profile", default="quick")
    ap.add_argument("--out", type=Path, default=Path("bench/results/teleop.json"))
    args = ap.parse_args()

    cfg = load_section_config(args.profile, "teleop", TeleopConfig)
    torch.set_num_threads(1)
    args.classifier = deployed_model(args.classifier)  # a models folder: its chosen family
    clf = load_streaming_classifier(args.classifier, cfg)  # also sets torch to cfg.torch_threads
    torch.set_num_threads(1)  # the benchmark is defined on one core, whatever the profile
    decoded = [decode_ms(p) for p in args.episodes]
    if args.map is None:
        args.map = map_of(args.maps, open_episode(args.episodes[0]).meta.participant)
    fps = decoded[0][3]
    res: dict[str, object] = {
        "episodes": " ".join(str(p) for p in args.episodes),
        "classifier": str(args.classifier), "classifier_window": clf.n,
        "map": str(args.map), "torch_threads": torch.get_num_threads(),
        "fps": fps, "frame_interval_ms": 1000.0 / fps,
        "decode_median_ms": float(np.median(np.concatenate([d[1] for d in decoded]))),
        "decode_mean_ms": float(np.mean(np.concatenate([d[1] for d in decoded]))),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "load_average_1min": os.getloadavg()[0],
        "e2e_spans": "+".join(COMPUTE_STAGES),
    }
    with tempfile.TemporaryDirectory() as tmp:
        for which in ("tps", "napm"):
            loaded = load_mapping(args.map, which, profile=args.profile)
            e2e, cpu, write, stage = [], [], [], {s: [] for s in COMPUTE_STAGES}
            for k, (frames, _, intr, _) in enumerate([decoded[0], *decoded]):
                clf.reset()
                loop = TeleopLoop(clf, loaded.mapping, loaded.workspace, intr, cfg,
                                  hand=loaded.hand)
                with TeleopBagWriter(Path(tmp) / f"{which}_{k}.mcap") as bag:
                    result = run_loop(FrameListSource(frames, intr, fps), loop, [bag])
                if k == 0:
                    continue  # warm-up pass
                ms = result.latency.arrays_ms()
                e2e.append(ms["e2e"])
                cpu.append(ms["e2e_cpu"])
                write.append(ms["write"])
                for s in COMPUTE_STAGES:
                    stage[s].append(ms[s])
            e2e_all = np.concatenate(e2e)
            pre = "" if which == "tps" else "napm_"
            res[f"{pre}n_frames"] = int(e2e_all.size)
            res[f"{pre}median_ms"] = float(np.median(e2e_all))
            res[f"{pre}p99_ms"] = float(np.percentile(e2e_all, 99))
            res[f"{pre}max_ms"] = float(e2e_all.max())
            res[f"{pre}median_over_frame_interval"] = res[f"{pre}median_ms"] / (1000.0 / fps)
            res[f"{pre}p99_over_frame_interval"] = res[f"{pre}p99_ms"] / (1000.0 / fps)
            cpu_all = np.concatenate(cpu)
            res[f"{pre}cpu_median_ms"] = float(np.median(cpu_all))
            res[f"{pre}cpu_p99_ms"] = float(np.percentile(cpu_all, 99))
            mean = float(e2e_all.mean())
            for s in COMPUTE_STAGES:
                v = np.concatenate(stage[s])
                res[f"{pre}share_{s}"] = float(v.mean()) / mean
                res[f"{pre}{s}_median_ms"] = float(np.median(v))
            res[f"{pre}write_median_ms"] = float(np.median(np.concatenate(write)))
    write_json(args.out, res)
    print(f"teleop bench ({res['machine']}, load {res['load_average_1min']:.2f}, 1 torch "
          f"thread, classifier n={clf.n}):")
    for pre, name in (("", "TPS-PM"), ("napm_", "NA-PM")):
        shares = ", ".join(f"{s} {100 * res[f'{pre}share_{s}']:.0f}%" for s in COMPUTE_STAGES)
        print(f"  {name}: e2e median {res[f'{pre}median_ms']:.3f} ms, p99 "
              f"{res[f'{pre}p99_ms']:.3f} ms = {res[f'{pre}median_over_frame_interval']:.4f} / "
              f"{res[f'{pre}p99_over_frame_interval']:.4f} of the "
              f"{1000 / fps:.1f} ms frame interval ({res[f'{pre}n_frames']} frames); {shares}; "
              f"CPU time median {res[f'{pre}cpu_median_ms']:.3f} ms, p99 "
              f"{res[f'{pre}cpu_p99_ms']:.3f} ms")
    print(f"  decode (from the bag, not in e2e): median {res['decode_median_ms']:.3f} ms, "
          f"mean {res['decode_mean_ms']:.3f} ms per frame; bag write median "
          f"{res['write_median_ms']:.3f} ms")
    print(f"  -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
