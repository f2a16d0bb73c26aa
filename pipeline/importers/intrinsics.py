"""``--intrinsics``: the depth camera's pinhole intrinsics for a recording without a CameraInfo.

Either numbers, ``fx fy cx cy [width height]`` (pixels; without a size the depth images' own
is used), or one file as ROS ``camera_calibration`` writes it (YAML: ``image_width``,
``image_height``, ``camera_matrix: {rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0,
1]}``; distortion is not applied, as for a CameraInfo). A CameraInfo in any SOURCE is used
when there is one, and ``--intrinsics`` beside it is refused (one of them would be ignored).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from pipeline.episode import MAX_SIDE
from pipeline.importers import ImportFailure
from pipeline.kinect import Intrinsics

#: a camera_calibration YAML is a few hundred bytes; anything far larger is not one
MAX_CALIBRATION_BYTES: Final[int] = 1 << 20


@dataclass(frozen=True)
class GivenIntrinsics:
    """What ``--intrinsics`` said: fx, fy, cx, cy and the size they belong to (None: the
    depth images' size), and a description for the summary and the episode's metadata."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int | None
    height: int | None
    source: str

    def for_size(self, width: int, height: int) -> Intrinsics:
        return Intrinsics(fx=self.fx, fy=self.fy, cx=self.cx, cy=self.cy,
                          width=self.width or width, height=self.height or height)


def _check(values: list[float], where: str) -> None:
    fx, fy, cx, cy = values[:4]
    if not (all(math.isfinite(v) for v in values) and fx > 0 and fy > 0):
        raise ImportFailure(f"{where}: fx, fy, cx, cy = {fx:g}, {fy:g}, {cx:g}, {cy:g} is not a "
                            "pinhole camera (finite, fx and fy > 0); give the depth camera's "
                            "intrinsics in pixels")


def _size(w: Any, h: Any, where: str) -> tuple[int, int]:
    try:
        width, height = int(w), int(h)
        exact = float(w) == width and float(h) == height
    except (TypeError, ValueError, OverflowError):
        exact = False
    if not exact or not (0 < width <= MAX_SIDE and 0 < height <= MAX_SIDE):
        raise ImportFailure(f"{where}: image size {w!r} x {h!r} is not 1-{MAX_SIDE} whole pixels "
                            "a side")
    return width, height


def parse_intrinsics(values: list[str]) -> GivenIntrinsics:
    """``--intrinsics`` as given on the command line (numbers, or one calibration file)."""
    if len(values) == 1:
        return read_calibration_yaml(Path(values[0]))
    where = f"--intrinsics {' '.join(values)}"
    if len(values) not in (4, 6):
        raise ImportFailure(f"{where}: expected fx fy cx cy [width height] (4 or 6 numbers) "
                            "or one camera_calibration YAML file")
    try:
        nums = [float(v) for v in values[:4]]
    except ValueError:
        raise ImportFailure(f"{where}: expected numbers fx fy cx cy [width height], or one "
                            "camera_calibration YAML file") from None
    _check(nums, where)
    w = h = None
    if len(values) == 6:
        w, h = _size(values[4], values[5], where)
    return GivenIntrinsics(*nums, w, h, f"--intrinsics {' '.join(values)}")


def read_calibration_yaml(path: Path) -> GivenIntrinsics:
    """A camera_calibration YAML (``ost.yaml`` / ``camera_info_manager``'s file)."""
    import yaml

    where = f"--intrinsics {path}"
    if not path.is_file():
        raise ImportFailure(f"{where}: no such file (expected fx fy cx cy [width height] or a "
                            "camera_calibration YAML file)")
    if path.stat().st_size > MAX_CALIBRATION_BYTES:
        raise ImportFailure(f"{where}: {path.stat().st_size} bytes is too large for a camera "
                            "calibration file")
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ImportFailure(f"{where}: not a readable YAML camera calibration "
                            f"({type(exc).__name__})") from None
    try:
        k = [float(v) for v in data["camera_matrix"]["data"]]
        w, h = _size(data["image_width"], data["image_height"], where)
    except (KeyError, TypeError, ValueError):
        raise ImportFailure(f"{where}: not a camera_calibration YAML (expected image_width, "
                            "image_height and camera_matrix.data, as camera_calibration writes "
                            "them)") from None
    if len(k) != 9:
        raise ImportFailure(f"{where}: camera_matrix holds {len(k)} numbers, expected 9 "
                            "(3 x 3)")
    values = [k[0], k[4], k[2], k[5]]
    _check(values, where)
    return GivenIntrinsics(*values, w, h, f"--intrinsics {path.name}")
