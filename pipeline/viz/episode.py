"""Rerun log of one depth episode: depth image, hand crop, 3-D skeleton, label over time."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Final

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from pipeline.cli import add_force_argument
from pipeline.episode import UNKNOWN, open_episode
from pipeline.hands import CropConfig, crop_hand
from pipeline.kinect import BONES, JOINT
from study import outputs
from study.errors import UserError

APP_ID: Final[str] = "tps_lrcn_teleop"


def bone_strips(joints: np.ndarray) -> list[np.ndarray]:
    """Line segments (2, 3) of the Kinect bones whose two joints are both tracked."""
    return [joints[[a, b]] for a, b in BONES if np.isfinite(joints[[a, b]]).all()]


def blueprint() -> rrb.Blueprint:
    """Depth image with the projected hand | 3-D skeleton; crop and label below."""
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                rrb.Spatial2DView(origin="camera", name="depth"),
                rrb.Spatial3DView(origin="world", name="skeleton"),
            ),
            rrb.Horizontal(
                rrb.Spatial2DView(origin="crop", name="hand crop (50x50, binary)"),
                rrb.TimeSeriesView(origin="hand_state", name="label"),
            ),
            row_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def log_episode(path: str | Path, out: str | Path, cfg: CropConfig = CropConfig(),
                every: int = 1) -> Path:
    """Write ``out`` (.rrd) for the episode at ``path``; returns the .rrd path.

    every: log one frame in ``every`` (the .rrd of a full episode is large).
    """
    reader = open_episode(path, kind="hands")
    intr = reader.intrinsics
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(APP_ID, recording_id=f"episode-{reader.meta.key}")
    rec.save(out, default_blueprint=blueprint())
    # Kinect camera space is x-left, y-up, z-forward
    rec.log("world", rr.ViewCoordinates.LUF, static=True)
    rec.log("camera", rr.Pinhole(focal_length=[intr.fx, intr.fy],
                                 principal_point=[intr.cx, intr.cy],
                                 resolution=[intr.width, intr.height]), static=True)
    rec.log("hand_state/label", rr.SeriesLines(names="label (1 closed)"), static=True)
    t0 = None
    for i, frame in enumerate(reader.frames()):
        if i % every:
            continue
        t0 = frame.stamp_ns if t0 is None else t0
        rec.set_time("frame", sequence=i)
        rec.set_time("time", duration=(frame.stamp_ns - t0) / 1e9)
        rec.log("camera/depth", rr.DepthImage(frame.depth_mm, meter=1000.0))
        crop = crop_hand(frame.depth_mm, frame.joints, intr, cfg)
        if crop.valid:
            half = crop.side_px / 2
            rec.log("camera/hand_box", rr.Boxes2D(mins=[crop.u - half, crop.v - half],
                                                  sizes=[crop.side_px, crop.side_px]))
            rec.log("crop", rr.Image(crop.image * 255))
        else:
            rec.log("camera/hand_box", rr.Clear(recursive=False))
            rec.log("crop", rr.TextDocument(f"invalid: {crop.reason}"))
        tracked = np.isfinite(frame.joints).all(axis=1)
        rec.log("world/skeleton/joints", rr.Points3D(frame.joints[tracked], radii=0.02))
        rec.log("world/skeleton/bones", rr.LineStrips3D(bone_strips(frame.joints)))
        hand = frame.joints[JOINT["HandRight"]]
        if np.isfinite(hand).all():
            rec.log("world/skeleton/hand_right", rr.Points3D([hand], radii=0.035,
                                                             colors=[255, 120, 0]))
        if frame.label != UNKNOWN:
            rec.log("hand_state/label", rr.Scalars(float(frame.label)))
    if t0 is None:
        raise UserError(f"{path}: holds no frames")
    rec.flush()
    rec.disconnect()
    return out


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("episode", type=Path, help="episode .mcap")
    p.add_argument("--out", type=Path, required=True, help="output .rrd")
    p.add_argument("--every", type=int, default=1, help="log one frame in N")
    add_force_argument(p)


def run(args: argparse.Namespace) -> int:
    outputs.claim_file(args.out, "pipeline viz episode", force=args.force, inputs=[args.episode])
    out = log_episode(args.episode, args.out, every=max(args.every, 1))
    print(f"viz: {out} (open with `rerun {out}`)")
    return 0
