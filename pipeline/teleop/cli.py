"""Teleoperate from a recorded (or live) stream: gripper targets + commands as a ROS 2 bag.

``python -m pipeline teleop --replay EPISODE.mcap --map MAP.json --classifier MODEL
--out OUT.mcap`` writes ``OUT.mcap`` (docs/teleop.md) and beside it ``OUT.latency.json``
(per-stage and end-to-end latency, summary and per frame) and ``OUT.summary.json``
(interventions, agreement with the labels, inputs, resolved configuration).
"""

from __future__ import annotations

import argparse
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Final

from pipeline.cli import add_force_argument
from pipeline.episode import open_episode
from pipeline.live.cli import (
    add_live_arguments,
    live_bag_writer,
    live_sinks,
    live_summary,
    open_live_source,
)
from pipeline.profiles import load_section_config
from pipeline.teleop.components import load_mapping, load_streaming_classifier
from pipeline.teleop.config import TeleopConfig
from pipeline.teleop.loop import LoopResult, TeleopLoop, run_loop
from pipeline.teleop.output import TeleopBagWriter
from pipeline.teleop.sources import FrameSource, ReplaySource
from study import outputs
from study.atomic import write_json
from study.errors import UserError
from study.ids import is_id
from study.jsonio import read_json
from study.vocabulary import mapping_name

#: the live viewer of ``--spawn``: rerun's default port, listening on the loopback interface
#: only (``rr.spawn`` starts ``rerun`` without ``--bind``, and the viewer then listens on
#: 0.0.0.0, so anyone on the network could read or inject the stream)
VIEWER_PORT: Final[int] = 9876
VIEWER_BIND: Final[str] = "127.0.0.1"


def add_arguments(p: argparse.ArgumentParser) -> None:
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--replay", type=Path, nargs="+", metavar="EPISODE.mcap",
                     help="replay a recorded 'hands' episode; with --maps, several may be "
                          "given and the first whose participant has a map is replayed")
    src.add_argument("--live", action="store_true",
                     help="subscribe to a ROS 2 graph over DDS (depth, camera info, body; "
                          "docs/teleop.md, Running live)")
    maps = p.add_mutually_exclusive_group(required=True)
    maps.add_argument("--map", type=Path, metavar="MAP.json",
                      help="participant's map file (python -m pipeline calibrate)")
    maps.add_argument("--maps", type=Path, metavar="DIR",
                      help="folder of maps (python -m pipeline calibrate --maps DIR): the map "
                           "of the replayed episode's participant")
    p.add_argument("--classifier", type=Path, required=True, metavar="MODEL",
                   help="hand-state model (.safetensors beside its .json), or a models folder: "
                        "the family chosen there on real hands (docs/classifier.md)")
    p.add_argument("--mapping", default=None, metavar="NAME",
                   help="pose map: TPS-PM (alias tps) or NA-PM (alias napm); default from the "
                        "profile")
    p.add_argument("--realtime", action="store_true",
                   help="pace the replay by the frame stamps (default: as fast as possible)")
    p.add_argument("--speed", type=float, default=1.0, help="replay speed factor for --realtime")
    viz = p.add_mutually_exclusive_group()
    viz.add_argument("--rrd", type=Path, metavar="FILE", help="also write a rerun log (.rrd)")
    viz.add_argument("--spawn", action="store_true", help="also log to a live rerun viewer")
    p.add_argument("--force-map", action="store_true",
                   help="drive with a map whose calibration QA rejected it")
    add_force_argument(p, "replace the output bag, its sidecar JSON files and --rrd if they "
                          "exist")
    p.add_argument("--skip-unmapped", action="store_true",
                   help="with --maps: when no replayed episode's participant has a map, say so "
                        "in one line and exit 0 without writing (for Make)")
    p.add_argument("--out", type=Path, required=True, metavar="OUT.mcap", help="output bag")
    p.add_argument("--profile", default="quick", help="profile with the teleop section")
    p.add_argument("--device", choices=("auto", "cpu", "cuda", "mps"), default="auto",
                   help="where the classifier runs: auto (CUDA when torch sees it), cpu, cuda, "
                        "mps")

    add_live_arguments(p)


def _participant(episode: Path) -> str:
    return open_episode(episode, kind="hands").meta.participant


def sidecar(out: Path, kind: str) -> Path:
    """``OUT.<kind>.json`` beside the bag ``OUT.mcap``."""
    return out.with_name(f"{out.stem}.{kind}.json")


def map_of(maps: Path, participant: str | None, listed: dict[str, Any] | None = None) -> Path:
    """The map file of ``participant`` in a calibrate ``--maps`` folder (listed in index.json;
    ``listed``: that index, already read)."""
    if not participant:
        raise UserError(f"--maps {maps}: the source names no participant; give --map FILE")
    listed = listed_maps(maps) if listed is None else listed
    if participant not in listed:
        raise UserError(f"{maps}: no map of participant {participant!r} (maps of "
                        f"{', '.join(sorted(listed)) or 'nobody'}); calibrate {participant} "
                        "first")
    entry = listed[participant]
    name = str(entry.get("file", "")) if isinstance(entry, dict) else ""
    if not (name.endswith(".json") and is_id(name.removesuffix(".json"))):
        raise UserError(f"{maps / 'index.json'}: the map of {participant!r} is listed as "
                        f"{name[:80]!r}; expected a file name <id>.json in {maps}")
    return maps / name


def listed_maps(maps: Path) -> dict[str, Any]:
    """participant -> map entry of a calibrate ``--maps`` folder's index.json."""
    index = maps / "index.json"
    try:
        listed = read_json(index).get("maps", {})
    except (UserError, AttributeError):
        raise UserError(f"{index}: missing or unreadable; run python -m pipeline calibrate "
                        f"--maps {maps} first") from None
    return listed if isinstance(listed, dict) else {}


def viewer_executable() -> str:
    """The ``rerun`` viewer on PATH (``--spawn``), or one UserError line saying how to get it."""
    exe = shutil.which("rerun")
    if exe is None:
        raise UserError("--spawn: rerun viewer not found on PATH; it is installed with the "
                        "project as .venv/bin/rerun (activate .venv or add .venv/bin to PATH), "
                        "or write --rrd FILE and open it later with .venv/bin/rerun FILE")
    return exe


def viewer_command(exe: str, port: int = VIEWER_PORT) -> list[str]:
    """The argv that starts the live viewer: rerun.spawn's options, bound to the loopback."""
    return [exe, f"--port={port}", f"--bind={VIEWER_BIND}", "--memory-limit=75%",
            "--server-memory-limit=1GiB", "--expect-data-soon"]


def _listening(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.2)
        return s.connect_ex((VIEWER_BIND, port)) == 0


def spawn_viewer(exe: str, port: int = VIEWER_PORT, timeout_s: float = 15.0) -> str:
    """Start the live viewer listening on 127.0.0.1:``port`` (unless one already listens
    there) and return the URL a recording connects to."""
    url = f"rerun+http://{VIEWER_BIND}:{port}/proxy"
    if _listening(port):
        return url
    try:
        proc = subprocess.Popen(viewer_command(exe, port), stdin=subprocess.DEVNULL,
                                env={**os.environ, "RERUN_APP_ONLY": "true"},
                                start_new_session=True)  # detached, as rr.spawn does
    except OSError as exc:
        raise UserError(f"--spawn: cannot start the rerun viewer {exe} ({exc})") from None
    deadline = time.monotonic() + timeout_s
    while not _listening(port):
        if proc.poll() is not None or time.monotonic() > deadline:
            raise UserError(f"--spawn: the rerun viewer ({exe}) did not start listening on "
                            f"{VIEWER_BIND}:{port}; use --rrd FILE instead")
        time.sleep(0.1)
    return url


def choose_replay(episodes: list[Path], listed: dict[str, Any] | None) -> Path | None:
    """The episode to replay: the only one given, or with ``listed`` (a ``--maps`` index) the
    first whose participant has a map (None when none has)."""
    if listed is None:
        if len(episodes) > 1:
            raise UserError("--replay: several episodes need --maps (the first with a map "
                            "of its participant is replayed); with --map give one")
        return episodes[0]
    for path in episodes:
        if _participant(path) in listed:
            return path
    return None


def open_source(args: argparse.Namespace, episode: Path | None) -> FrameSource:
    """The frame source the arguments ask for."""
    if getattr(args, "live", False):
        return open_live_source(args)
    return ReplaySource(episode, realtime=args.realtime, speed=args.speed)


def run(args: argparse.Namespace) -> int:
    if args.out.suffix != ".mcap":
        raise UserError(f"--out {args.out}: expected a .mcap file name")
    viewer = viewer_executable() if args.spawn else None  # refused before anything is written
    from pipeline.classify.deployed.load import deployed_model  # the package loads torch

    args.classifier = deployed_model(args.classifier)
    inputs = [*(args.replay or []), args.classifier, *(p for p in (args.map, args.maps) if p)]
    for flag, path in (("--out", args.out), ("--out", sidecar(args.out, "latency")),
                       ("--out", sidecar(args.out, "summary")), ("--rrd", args.rrd)):
        if path is not None:
            outputs.claim_file(path, "pipeline teleop", force=args.force, inputs=inputs,
                               flag=flag)
    cfg = load_section_config(args.profile, "teleop", TeleopConfig)
    which = mapping_name(args.mapping, "--mapping") if args.mapping else cfg.mapping
    # everything that can be refused is checked before the first frame
    listed = listed_maps(args.maps) if args.maps is not None else None
    episode = None if args.live else choose_replay(args.replay, listed)
    if episode is None and not args.live:  # with --maps: no episode's participant has a map
        who = sorted({_participant(p) for p in args.replay})
        why = (f"no map of participant {', '.join(map(repr, who))} in {args.maps} (maps of "
               f"{', '.join(sorted(listed)) or 'nobody'})")
        if not args.skip_unmapped:
            raise UserError(f"{why}; calibrate {who[0] if len(who) == 1 else 'one of them'} "
                            "first")
        print(f"teleop: skipped: {why}", file=sys.stderr)
        return 0
    # live: subscribe once the model and the map are loaded, so no frame waits for them
    source = None if args.live else open_source(args, episode)
    if args.map is None:
        args.map = map_of(args.maps, source.participant if source else None, listed)
    classifier = load_streaming_classifier(args.classifier, cfg, device=args.device)
    loaded = load_mapping(args.map, which, force=args.force_map, profile=args.profile)
    if source is None:
        source = open_source(args, episode)
    if source.participant and source.participant != loaded.participant:
        print(f"warning: {source.name} shows {source.participant}, but {args.map} is the map of "
              f"{loaded.participant}", file=sys.stderr)
    if not loaded.qa_accepted:
        print(f"warning: driving with a QA-rejected map ({args.map}) because of --force-map",
              file=sys.stderr)
    from dataclasses import replace

    from pipeline.classify.evaluation.adapt import teleop_hand  # the package loads torch

    gripper, crop, hand_cal = teleop_hand(cfg.gripper, cfg.crop, args.map, args.classifier)
    cfg = replace(cfg, gripper=gripper, crop=crop)  # the user's hand calibration
    loop = TeleopLoop(classifier, loaded.mapping, loaded.workspace, source.intrinsics, cfg,
                      hand=loaded.hand)
    inputs = {"source": source.name, "participant": source.participant or "",
              "map": str(args.map), "map_participant": loaded.participant,
              "mapping": which, "classifier": str(args.classifier),
              "classifier_window": str(classifier.n), "forced": str(bool(args.force_map)),
              "qa_accepted": str(loaded.qa_accepted), "realtime": str(bool(args.realtime)),
              "profile": args.profile,
              "hand_threshold": "" if hand_cal is None else f"{hand_cal.threshold:.4f}",
              "hand_crop_scale": "" if hand_cal is None else f"{hand_cal.crop_scale:.4f}"}
    sinks: list[Any] = []
    viz = None
    if args.rrd or args.spawn:
        from pipeline.viz.teleop import RerunSink, blueprint  # rerun: only when asked

        name = args.out.stem
        viz = RerunSink(args.rrd, name, keyposes=loaded.workspace.workspace.keyposes)
        if viewer is not None:  # rr.spawn would bind every interface: our own, on loopback
            viz.rec.connect_grpc(spawn_viewer(viewer), default_blueprint=blueprint())

    writer = live_bag_writer(args) if args.live else TeleopBagWriter
    with writer(args.out, meta=inputs) as bag:
        sinks = live_sinks(args, source, bag) + [bag] + ([viz] if viz is not None else [])
        result = run_loop(source, loop, sinks)
        summary = {**result.summary(), **live_summary(sinks)}
        bag.finish({"n_frames": str(result.n_frames), "complete": str(result.complete).lower(),
                    "stop_reason": result.stop_reason or "",
                    "interventions": summary["interventions"]})
    if viz is not None:
        viz.close()
    latency = result.latency.summary(source.fps)
    write_json(sidecar(args.out, "latency"),
               {**latency, "per_frame_ms": {k: v.round(6).tolist()
                                            for k, v in result.latency.arrays_ms().items()}})
    write_json(sidecar(args.out, "summary"),
               {"inputs": inputs, "fps": source.fps, **summary, "config": cfg.to_dict(),
                "outputs": {"bag": str(args.out), "rrd": str(args.rrd) if args.rrd else None}})
    _report(args, result, latency)
    if result.interrupted:
        return 130
    if result.stop_reason is not None:
        raise UserError(f"{result.stop_reason}; the partial output {args.out} "
                        f"({result.n_frames} frames) is closed and readable")
    return 0


def _report(args: argparse.Namespace, result: LoopResult, latency: dict[str, Any]) -> None:
    iv = result.counts.frames
    agree = result.label_agreement()["agreement"]
    print(f"teleop: {args.out} ({result.n_frames} frames); e2e latency median "
          f"{latency['median_ms']:.3f} ms, p99 {latency['p99_ms']:.3f} ms "
          f"({latency['median_over_frame_interval']:.3f} of the frame interval); "
          f"held {iv['POSITION_HELD']}/{iv['GRIPPER_HELD']} (pose/gripper), clamped "
          f"{iv['CLAMPED']}, step-limited {iv['STEP_LIMITED']}"
          + (f"; gripper agrees with labels on {100 * agree:.1f}% of frames"
             if agree is not None else ""))
