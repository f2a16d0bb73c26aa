"""Is the body this recording's body? Checked before anything is written.

:func:`check_has_body` refuses an episode with no tracked body; :func:`check_body_depth`
compares the right hand joint's depth with the depth image at its pixel on a few evenly
spread frames and refuses the import (:class:`Plausibility` holds the result) when the joint
falls outside the image too often or the median disagreement exceeds
:data:`MAX_MEDIAN_DISAGREEMENT_M`. ``--force-body`` imports anyway.

Method: docs/episode-format.md, *What the import checks*.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Final

import numpy as np

from pipeline.hands import HAND, CropConfig, hand_depth_m
from pipeline.importers import ImportFailure
from pipeline.kinect import JOINT_NAMES, Intrinsics

MAX_MEDIAN_DISAGREEMENT_M: Final[float] = 0.3
MIN_INSIDE: Final[float] = 0.5
MAX_CHECKED_FRAMES: Final[int] = 24
#: the checked frames are held until the writer takes them: at most this many bytes
MAX_CHECKED_BYTES: Final[int] = 256 * 1024 * 1024
HINT: Final[str] = ("align it with --body-time-offset, give this recording's body file, or "
                    "import anyway with --force-body")


@dataclass(frozen=True)
class Plausibility:
    """What the check found: frames with a body, with the hand inside the image, checked
    against the depth, and the median distance (m; NaN without depth)."""

    with_body: int
    hand_inside: int
    checked: int
    median_m: float
    decode_s: float = 0.0  # of the checked frames, which the writer then takes as they are

    def as_extra(self) -> dict[str, str]:
        return {"body_check": "skipped (no depth)" if self.checked == 0 else
                f"hand joint {self.median_m:.3f} m from the depth (median of "
                f"{self.checked} frames)"}


def check_has_body(joints: np.ndarray, where: str) -> int:
    """Frames with a tracked body; none is a refusal."""
    tracked = ~np.isnan(joints).all(axis=(1, 2))
    if not tracked.any():
        raise ImportFailure(f"{where}: no frame has a tracked body ({len(joints)} frames); "
                            "check the body source and --body-id, or align it with "
                            "--body-time-offset")
    return int(tracked.sum())


def check_body_depth(joints: np.ndarray, frame: Callable[[list[int]], list[np.ndarray]],
                     intr: Intrinsics, where: str, force: bool = False) -> Plausibility:
    """Compare the hand joint with the depth at its pixel (module docstring).

    joints (T, 25, 3) matched to the frames; frame(indices) -> those depth frames, (H, W)
    uint16 mm. Raises :class:`ImportFailure` unless plausible or ``force``.
    """
    n_body = check_has_body(joints, where)
    hand = joints[:, HAND]
    ok = np.isfinite(hand).all(axis=1) & (hand[:, 2] > 0)
    uv = np.full((len(hand), 2), np.nan)
    uv[ok] = intr.project(hand[ok])
    inside = ok & (uv[:, 0] >= 0) & (uv[:, 0] < intr.width) & (uv[:, 1] >= 0) \
        & (uv[:, 1] < intr.height)
    idx = np.flatnonzero(inside)
    most = max(1, min(MAX_CHECKED_FRAMES, MAX_CHECKED_BYTES // (2 * intr.width * intr.height)))
    if len(idx) > most:
        idx = idx[np.unique(np.linspace(0, len(idx) - 1, most).round().astype(int))]
    window = CropConfig().depth_window
    dist = []
    t0 = time.perf_counter()
    frames = frame(idx.tolist()) if len(idx) else []
    decode_s = time.perf_counter() - t0
    for t, depth in zip(idx.tolist(), frames, strict=True):
        d = hand_depth_m(depth, uv[t, 0], uv[t, 1], window)
        if np.isfinite(d):
            dist.append(abs(float(hand[t, 2]) - d))
    median = float(np.median(dist)) if dist else float("nan")
    result = Plausibility(n_body, int(inside.sum()), len(dist), median, decode_s)
    if force:
        return result
    name = JOINT_NAMES[HAND]
    said = f"lies a median {median:.2f} m from the depth at its pixel" if dist else \
        "has no depth reading at its pixel"
    if inside.sum() < MIN_INSIDE * n_body:
        raise ImportFailure(f"{where}: the body's {name} joint falls outside the "
                            f"{intr.width}x{intr.height} depth image in "
                            f"{n_body - int(inside.sum())} of {n_body} frames with a body "
                            f"(it {said}): the body is not from this camera or time; "
                            f"{HINT}")
    if not dist or median > MAX_MEDIAN_DISAGREEMENT_M:
        limit = f" (more than {MAX_MEDIAN_DISAGREEMENT_M:g} m)" if dist else ""
        raise ImportFailure(f"{where}: the body's {name} joint {said}{limit} over "
                            f"{len(idx)} checked frames: the body is not from this camera or "
                            f"time; {HINT}")
    return result
