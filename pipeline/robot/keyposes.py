"""The default robot keyposes: the 16 gripper targets of the paper's study (§4.2.3).

``data/robot_keyposes.csv`` is the ``robot.csv`` published by the paper's first author in the
public repository bglima/tps-3d (commit 9daa4871), unchanged: robot base frame, metres, two
layers of 8 points (z = 0 and z = 0.3) on the boundary of the workspace, in ring order.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Final

import numpy as np

from study.errors import UserError

DEFAULT_PATH: Final[Path] = Path(str(resources.files("pipeline.robot") / "data"
                                     / "robot_keyposes.csv"))
N_KEYPOSES: Final[int] = 16


def read_keypose_csv(path: str | Path, n: int | None = N_KEYPOSES) -> np.ndarray:
    """Points (n, 3) from a CSV with a header row and three numeric columns x, y, z (metres)."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such keypose file")
    try:
        arr = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as exc:
        raise UserError(f"{path}: not a CSV of numbers x,y,z after one header row ({exc})") \
            from None
    if arr.shape[1] != 3:
        raise UserError(f"{path}: has {arr.shape[1]} columns, expected 3 (x, y, z in metres)")
    if n is not None and arr.shape[0] != n:
        raise UserError(f"{path}: has {arr.shape[0]} keyposes, expected {n}")
    if not np.isfinite(arr).all():
        raise UserError(f"{path}: holds NaN or infinite values; expected finite metres")
    return arr


def default_robot_keyposes() -> np.ndarray:
    """(16, 3) robot gripper targets of the author's calibration (robot base frame, metres)."""
    return read_keypose_csv(DEFAULT_PATH)
