"""Pairing body frames and labels with depth frames by stamp (docs/episode-format.md, Time).

Each depth frame takes the body frame with the nearest stamp within a tolerance (half the
depth frame period), as the episode reader matches its side topics; a depth frame with none
gets NaN joints ("skeleton not tracked"). A body stream that overlaps no depth frame is an
error that names both time ranges.
"""

from __future__ import annotations

import numpy as np

from pipeline.importers import ImportFailure
from pipeline.kinect import FPS


def frame_period_ns(stamps_ns: np.ndarray) -> float:
    """Median interval of ``stamps_ns`` (ns); 1/30 s for a single frame."""
    if len(stamps_ns) < 2:
        return 1e9 / FPS
    return float(np.median(np.diff(stamps_ns)))


def nearest(targets_ns: np.ndarray, stamps_ns: np.ndarray, tol_ns: float) -> np.ndarray:
    """For each target (T,), the index of the nearest of sorted ``stamps_ns`` within
    ``tol_ns``, else -1; (T,) int64."""
    stamps_ns = np.asarray(stamps_ns, np.int64)
    if len(stamps_ns) == 0:
        return np.full(len(targets_ns), -1, np.int64)
    i = np.searchsorted(stamps_ns, targets_ns)
    lo = np.clip(i - 1, 0, len(stamps_ns) - 1)
    hi = np.clip(i, 0, len(stamps_ns) - 1)
    d_lo = np.abs(targets_ns - stamps_ns[lo])
    d_hi = np.abs(stamps_ns[hi] - targets_ns)
    best = np.where(d_hi < d_lo, hi, lo)
    dist = np.minimum(d_lo, d_hi)
    return np.where(dist <= tol_ns, best, -1).astype(np.int64)


def time_range(stamps_ns: np.ndarray) -> str:
    return f"{stamps_ns[0] / 1e9:.3f}-{stamps_ns[-1] / 1e9:.3f} s"


def match_to_frames(frame_stamps: np.ndarray, stamps_ns: np.ndarray, what: str,
                    frames_what: str, tol_ns: float | None = None,
                    hint: str = "") -> np.ndarray:
    """Indices (T,) into ``stamps_ns`` for each frame, -1 unmatched; refuses no overlap."""
    tol = 0.5 * frame_period_ns(frame_stamps) if tol_ns is None else tol_ns
    idx = nearest(frame_stamps, stamps_ns, tol)
    if (idx < 0).all():
        raise ImportFailure(f"{what} ({time_range(stamps_ns)}) does not overlap {frames_what} "
                            f"({time_range(frame_stamps)}) within {tol / 1e6:.1f} ms"
                            + (f"; {hint}" if hint else ""))
    return idx


def take(values: np.ndarray, idx: np.ndarray, fill: float | int) -> np.ndarray:
    """values[idx] with ``fill`` where idx is -1 (first axis)."""
    out = np.full((len(idx), *values.shape[1:]), fill, dtype=values.dtype)
    ok = idx >= 0
    out[ok] = values[idx[ok]]
    return out
