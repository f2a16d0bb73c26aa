"""Hand crops from depth frames, paper §5.1.

:func:`crop_hand` cuts the square of side ``b = K / d`` pixels around the projected right
hand joint of a depth frame ((H, W) uint16 mm), keeps the readings within ``T`` metres behind
its closest one and returns a binary (50, 50) crop (:class:`Crop`); :class:`CropConfig`
holds ``k``, ``threshold_m``, ``size`` and ``depth_window``, :func:`focal_scale` the
sensor's factor on ``K``.

Method: docs/hand-dataset.md, *The crop*; docs/episode-format.md ("Resolution and the hand crop").
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Annotated, Final

import cv2
import numpy as np
from annotated_types import Interval

from pipeline.kinect import JOINT, KINECT_V2, Intrinsics

HAND: Final[int] = JOINT["HandRight"]

# reasons a frame cannot be cropped (kept in the index; nothing is dropped silently)
NO_SKELETON: Final[str] = "skeleton not tracked"
NO_HAND_JOINT: Final[str] = "hand joint not tracked"
HAND_OUTSIDE: Final[str] = "hand outside the image"
NO_DEPTH: Final[str] = "no depth at the hand"


@dataclass(frozen=True)
class CropConfig:
    """Hand-crop parameters (paper §5.1)."""

    # ranges (checked when read from a profile, pipeline.profiles): the crop side bounds the
    # memory of a hands dataset (frames x size^2 bytes) and of every model reading it
    k: Annotated[float, Interval(gt=0.0, le=1000.0)] = 60.0  # b = K / d, Kinect v2 pixel *
    #                       metre (scaled by f / f_KinectV2 elsewhere)
    threshold_m: Annotated[float, Interval(gt=0.0, le=10.0)] = 0.2  # T: depth band kept
    #                       behind the closest point, metres
    size: Annotated[int, Interval(ge=8, le=512)] = 50  # output side, pixels
    depth_window: Annotated[int, Interval(ge=1, le=101)] = 5  # side of the window whose
    #                       median gives d(p_rh), pixels

    def to_dict(self) -> dict[str, float | int]:
        return asdict(self)


@dataclass(frozen=True)
class Crop:
    """One preprocessed frame: a binary image or the reason there is none.

    image: (size, size) uint8 in {0, 1} (all zeros when invalid); u, v: projected hand pixel;
    depth_m: d(p_rh); side_px: b.
    """

    image: np.ndarray
    valid: bool
    reason: str
    u: float
    v: float
    depth_m: float
    side_px: float


def focal_scale(intr: Intrinsics) -> float:
    """f / f_KinectV2 for the mean focal length of ``intr`` (1.0 on Kinect v2)."""
    return (intr.fx + intr.fy) / (KINECT_V2.fx + KINECT_V2.fy)


def hand_depth_m(depth_mm: np.ndarray, u: float, v: float, window: int) -> float:
    """Median valid depth (m) in a ``window`` x ``window`` patch at pixel (u, v); NaN if none."""
    h, w = depth_mm.shape
    ui, vi, r = int(round(u)), int(round(v)), window // 2
    patch = depth_mm[max(vi - r, 0):min(vi + r + 1, h), max(ui - r, 0):min(ui + r + 1, w)]
    vals = patch[patch > 0]
    return float(np.median(vals)) / 1000.0 if vals.size else float("nan")


def cut_square(depth_mm: np.ndarray, u: float, v: float, side: int) -> np.ndarray:
    """The ``side`` x ``side`` square centred at (u, v), zero-padded outside the image."""
    h, w = depth_mm.shape
    u0 = int(round(u - side / 2.0))
    v0 = int(round(v - side / 2.0))
    out = np.zeros((side, side), dtype=depth_mm.dtype)
    su0, sv0 = max(u0, 0), max(v0, 0)
    su1, sv1 = min(u0 + side, w), min(v0 + side, h)
    if su0 < su1 and sv0 < sv1:
        out[sv0 - v0:sv1 - v0, su0 - u0:su1 - u0] = depth_mm[sv0:sv1, su0:su1]
    return out


def binarize(square_mm: np.ndarray, threshold_m: float) -> np.ndarray:
    """1 where 0 < d <= D_min + T (paper Eq. 10), D_min the closest reading; uint8 (side, side)."""
    valid = square_mm > 0
    if not valid.any():
        return np.zeros(square_mm.shape, dtype=np.uint8)
    d_min = int(square_mm[valid].min())
    limit = d_min + int(round(threshold_m * 1000.0))
    return (valid & (square_mm <= limit)).astype(np.uint8)


def resample(binary: np.ndarray, size: int) -> np.ndarray:
    """Binary (s, s) -> binary (size, size) uint8."""
    interp = cv2.INTER_AREA if binary.shape[0] >= size else cv2.INTER_LINEAR
    img = cv2.resize(binary.astype(np.float32), (size, size), interpolation=interp)
    return (img >= 0.5).astype(np.uint8)


def crop_hand(depth_mm: np.ndarray, joints: np.ndarray, intr: Intrinsics,
              cfg: CropConfig = CropConfig()) -> Crop:
    """Preprocess one frame: depth (H, W) uint16 mm and joints (25, 3) m -> :class:`Crop`.

    ``intr`` is the depth camera's (any resolution); b = K * f / f_KinectV2 / d pixels.
    """
    blank = np.zeros((cfg.size, cfg.size), dtype=np.uint8)
    nan = float("nan")
    if np.isnan(joints).all():
        return Crop(blank, False, NO_SKELETON, nan, nan, nan, nan)
    p = joints[HAND]
    if not np.isfinite(p).all() or p[2] <= 0:
        return Crop(blank, False, NO_HAND_JOINT, nan, nan, nan, nan)
    u, v = intr.project(p)
    h, w = depth_mm.shape
    if not (0 <= u < w and 0 <= v < h):
        return Crop(blank, False, HAND_OUTSIDE, float(u), float(v), nan, nan)
    d = hand_depth_m(depth_mm, u, v, cfg.depth_window)
    if not np.isfinite(d):
        return Crop(blank, False, NO_DEPTH, float(u), float(v), nan, nan)
    side = cfg.k * focal_scale(intr) / d
    square = cut_square(depth_mm, u, v, max(int(round(side)), 1))
    image = resample(binarize(square, cfg.threshold_m), cfg.size)
    return Crop(image, True, "", float(u), float(v), d, float(side))
