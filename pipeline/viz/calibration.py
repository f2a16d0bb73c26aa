"""Rerun log of a calibration: user keyposes, robot keyposes, the TPS-warped user grid."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Final

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from pipeline.cli import add_force_argument
from pipeline.mapping.mapfile import PoseMap, load_map
from study import outputs

APP_ID: Final[str] = "tps_lrcn_teleop"
GRID_LINES: Final[int] = 7  # grid lines per axis over the user's keypose box
GRID_POINTS: Final[int] = 40  # samples along each grid line (the warp bends them)
_USER_COLOR: Final[tuple[int, int, int]] = (66, 135, 245)
_ROBOT_COLOR: Final[tuple[int, int, int]] = (235, 87, 52)
_OK_COLOR: Final[tuple[int, int, int]] = (60, 180, 75)


def grid_strips(lo: np.ndarray, hi: np.ndarray, n_lines: int = GRID_LINES,
                n_points: int = GRID_POINTS) -> list[np.ndarray]:
    """Polylines (n_points, 3) of a regular 3-D grid over the box [lo, hi]."""
    ticks = [np.linspace(lo[k], hi[k], n_lines) for k in range(3)]
    strips = []
    for axis in range(3):
        a, b = [k for k in range(3) if k != axis]
        t = np.linspace(lo[axis], hi[axis], n_points)
        for u in ticks[a]:
            for v in ticks[b]:
                s = np.empty((n_points, 3))
                s[:, axis], s[:, a], s[:, b] = t, u, v
                strips.append(s)
    return strips


def ring_strips(P: np.ndarray) -> list[np.ndarray]:
    """Closed polylines through the two rings of 8 keyposes (the paper's layout)."""
    if len(P) != 16:
        return []
    return [np.vstack([P[i:i + 8], P[i:i + 1]]) for i in (0, 8)] + \
        [P[[k, k + 8]] for k in range(8)]


def blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(rrb.Horizontal(
        rrb.Spatial3DView(origin="user", name="user space (u_rs, mirrored)"),
        rrb.Spatial3DView(origin="robot", name="robot space (base frame)"),
    ), collapse_panels=True)


def log_calibration(pm: PoseMap, out: str | Path) -> Path:
    """Write ``out`` (.rrd) showing ``pm``'s keyposes and warped grid; returns the path."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(APP_ID, recording_id=f"calibration-{pm.participant}")
    rec.save(out, default_blueprint=blueprint())
    X, Y = pm.user_keyposes, pm.robot_keyposes
    labels = [str(k) for k in range(len(X))]
    # user frame (h, v, n) is left, up, forward of the person; robot base is x fwd, z up
    rec.log("user", rr.ViewCoordinates.LUF, static=True)
    rec.log("robot", rr.ViewCoordinates.FLU, static=True)
    rec.log("user/keyposes", rr.Points3D(X, labels=labels, colors=_USER_COLOR, radii=0.008),
            static=True)
    rec.log("user/rings", rr.LineStrips3D(ring_strips(X), colors=_USER_COLOR, radii=0.001),
            static=True)
    rec.log("robot/keyposes", rr.Points3D(Y, labels=labels, colors=_ROBOT_COLOR, radii=0.008),
            static=True)
    rec.log("robot/rings", rr.LineStrips3D(ring_strips(Y), colors=_ROBOT_COLOR, radii=0.001),
            static=True)
    lo, hi = X.min(0), X.max(0)
    strips = grid_strips(lo, hi)
    rec.log("user/grid", rr.LineStrips3D(strips, colors=(150, 150, 150), radii=0.0005),
            static=True)
    warped = [pm.tps.predict(s) for s in strips]
    rec.log("robot/warped_grid", rr.LineStrips3D(warped, colors=(150, 150, 150),
                                                 radii=0.0005), static=True)
    mapped = pm.tps.predict(X)
    rec.log("robot/mapped_keyposes", rr.Points3D(mapped, colors=_OK_COLOR, radii=0.004),
            static=True)
    qa = pm.qa
    text = (f"# Calibration of {pm.participant} ({pm.session})\n\n"
            f"QA: **{'accepted' if pm.qa_accepted else 'rejected'}**\n\n"
            + "\n".join(f"- {r['code']}: {r['message']}" for r in qa.get("reasons", []))
            + f"\n\nkernel {pm.tps.kernel}, lambda {pm.tps.smoothing}")
    rec.log("qa", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)
    rec.flush()
    return out


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("map", type=Path, help="map file (dataset/derived/maps/<id>.json)")
    p.add_argument("--out", type=Path, required=True, help=".rrd file to write")
    add_force_argument(p)


def run(args: argparse.Namespace) -> int:
    outputs.claim_file(args.out, "pipeline viz calibration", force=args.force, inputs=[args.map])
    out = log_calibration(load_map(args.map), args.out)
    print(f"viz calibration: {out}")
    return 0
