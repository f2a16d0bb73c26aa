"""Training augmentation of binary hand crops, one transform per window (``classifier.augment``).

Rotation, scale, shift, erosion/dilation, edge and pixel dropouts and occluders (what each
imitates: docs/classifier.md). Geometric and morphological parameters are drawn once per
window (or block of windows that share frames), dropouts per frame; labels are untouched.
cv2 does the warps and morphology; crops are re-binarised at 0.5 as
``pipeline.hands.resample`` does.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Annotated, Any

import cv2
import numpy as np
from annotated_types import Interval

from study.errors import UserError

Fraction = Annotated[float, Interval(ge=0.0, le=1.0)]


@dataclass(frozen=True)
class AugmentConfig:
    """Ranges of the augmentation (all drawn uniformly per group; 0 turns a factor off)."""

    # ranges: checked when read from a profile (pipeline.profiles) and by __post_init__
    rotation_deg: Annotated[float, Interval(ge=0.0, le=180.0)] = 90.0  # in-plane rotation,
    #                  +- degrees
    scale: Annotated[float, Interval(ge=0.0, lt=1.0)] = 0.15  # crop-side error, relative (+-)
    shift_px: Annotated[float, Interval(ge=0.0, le=25.0)] = 3.0  # crop-centre shift, +-
    #                  pixels of the 50 x 50 crop
    morph_px: Annotated[int, Interval(ge=0, le=7)] = 2  # erosion (negative) or dilation
    #                  (positive) radius, up to this, pixels (the disks of _DISKS)
    edge_dropout: Fraction = 0.3  # up to this fraction of silhouette-edge pixels missing
    pixel_dropout: Fraction = 0.01  # up to this fraction of all hand pixels missing
    occluder: Fraction = 0.0  # chance that an augmented group gets an occluder merged in
    occluder_gap: Annotated[float, Interval(ge=0.0, lt=0.5)] = 0.2  # occluders keep this
    #                  fraction of the crop side off the centre
    probability: Fraction = 0.5  # chance that a group is augmented at all (else left as is)
    # temporal augmentation of a window's frame rows (temporal_rows; 0 / 1 turn each off)
    still_window: Fraction = 0.0  # chance that a window shows its last frame n times
    frame_repeat: Fraction = 0.0  # chance per frame that a stalled stream repeats the last one
    slow_rate: Annotated[float, Interval(gt=0.0, le=1.0)] = 1.0  # slowest frame step: a
    #                  window's frames step by a rate drawn in [slow_rate, 1] (a faster sensor)

    def __post_init__(self) -> None:
        bad = [f.name for f in fields(self) if getattr(self, f.name) < 0]
        if bad or self.scale >= 1 or self.probability > 1 or self.edge_dropout > 1 \
                or self.pixel_dropout > 1 or self.occluder > 1 or self.occluder_gap >= 0.5 \
                or self.still_window > 1 or self.frame_repeat > 1 \
                or not 0 < self.slow_rate <= 1:
            raise UserError(f"classifier.augment: expected non-negative ranges (scale < 1, "
                            f"probabilities <= 1, occluder_gap < 0.5, 0 < slow_rate <= 1); "
                            f"got {asdict(self)}")

    @property
    def temporal(self) -> bool:
        """Whether any temporal factor is on (:func:`temporal_rows` changes windows)."""
        return self.still_window > 0 or self.frame_repeat > 0 or self.slow_rate < 1

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> AugmentConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise UserError(f"classifier.augment: unknown keys {sorted(unknown)}; expected "
                            f"some of {sorted(known)}")
        return cls(**d)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _affine(angle_deg: float, scale: float, dx: float, dy: float, size: int) -> np.ndarray:
    """2 x 3 matrix: rotate and scale about the crop centre, then shift."""
    c = (size - 1) / 2.0
    m = cv2.getRotationMatrix2D((c, c), angle_deg, scale)
    m[:, 2] += (dx, dy)
    return m


def occluder_mask(rng: np.random.Generator, size: int, gap: float) -> np.ndarray:
    """(size, size) uint8 {0, 1}: a half-plane (chest, table) or an ellipse (other hand,
    forearm, object), none of it within ``gap`` x size of the crop centre."""
    c = (size - 1) / 2.0
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32) - c
    theta = rng.uniform(0.0, 2.0 * np.pi)
    nx, ny = np.cos(theta), np.sin(theta)
    r_gap = gap * size
    if rng.random() < 0.5:  # half-plane beyond a line at distance s from the centre
        s = rng.uniform(max(r_gap, 0.28 * size), 0.5 * size)
        return ((xx * nx + yy * ny) > s).astype(np.uint8)
    a = rng.uniform(0.12, 0.3) * size  # semi-axes of the ellipse
    b = rng.uniform(0.5, 1.0) * a
    ex, ey = (r_gap + a + rng.uniform(0.0, 0.15 * size)) * np.array([nx, ny])
    phi = rng.uniform(0.0, np.pi)
    u = (xx - ex) * np.cos(phi) + (yy - ey) * np.sin(phi)
    v = -(xx - ex) * np.sin(phi) + (yy - ey) * np.cos(phi)
    inside = (u / a) ** 2 + (v / b) ** 2 <= 1.0
    return (inside & (xx * xx + yy * yy > r_gap * r_gap)).astype(np.uint8)


_DISKS = {r: cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
          for r in range(1, 8)}


def augment_crops(crops: np.ndarray, groups: np.ndarray, cfg: AugmentConfig,
                  rng: np.random.Generator) -> np.ndarray:
    """Augmented copy (M, S, S) uint8 {0, 1} of ``crops`` (M, S, S); ``groups`` (M,) int.

    Crops of one group get the same rotation, scale, shift and erosion/dilation.
    """
    crops = np.asarray(crops, dtype=np.uint8)
    out = crops.copy()
    if len(crops) == 0:
        return out
    size = crops.shape[-1]
    ids, inv = np.unique(np.asarray(groups), return_inverse=True)
    g = len(ids)
    on = rng.random(g) < cfg.probability
    angle = rng.uniform(-cfg.rotation_deg, cfg.rotation_deg, g)
    scale = 1.0 + rng.uniform(-cfg.scale, cfg.scale, g)
    shift = rng.uniform(-cfg.shift_px, cfg.shift_px, (g, 2))
    morph = rng.integers(-cfg.morph_px, cfg.morph_px + 1, g) if cfg.morph_px else np.zeros(g, int)
    edge_p = rng.uniform(0.0, cfg.edge_dropout, g)
    pix_p = rng.uniform(0.0, cfg.pixel_dropout, g)
    occ = {} if cfg.occluder == 0 else {  # no draw when off: the same stream as without
        int(k): occluder_mask(rng, size, cfg.occluder_gap)
        for k in np.flatnonzero(on & (rng.random(g) < cfg.occluder))}
    mats = [_affine(a, s, dx, dy, size) for a, s, (dx, dy) in zip(angle, scale, shift,
                                                                   strict=True)]
    for i in range(len(crops)):
        k = inv[i]
        if not on[k]:
            continue
        img = cv2.warpAffine(crops[i].astype(np.float32), mats[k], (size, size),
                             flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                             borderValue=0.0)
        b = (img >= 0.5).astype(np.uint8)
        r = int(morph[k])
        if r > 0:
            b = cv2.dilate(b, _DISKS[min(r, 7)])
        elif r < 0:
            b = cv2.erode(b, _DISKS[min(-r, 7)])
        if k in occ:  # merged into the silhouette before the sensor's dropouts
            b |= occ[k]
        if edge_p[k] > 0 or pix_p[k] > 0:
            edge = b & (1 - cv2.erode(b, _DISKS[1]))
            u = rng.random(b.shape)
            drop = ((edge == 1) & (u < edge_p[k])) | ((b == 1) & (u < pix_p[k]))
            b[drop] = 0
        out[i] = b
    return out


def temporal_rows(rows: np.ndarray, cfg: AugmentConfig, rng: np.random.Generator
                  ) -> np.ndarray:
    """Windows' frame rows (B, n) int, re-timed; the last frame (the labelled one) stays.

    In this order: with ``slow_rate`` < 1, window b steps through its frames at a rate r_b
    drawn in [slow_rate, 1] (frame k shows row n-1 - round(r_b (n-1-k)): repeated frames, as
    from a faster sensor or a slower hand); each earlier frame repeats the one before it with
    chance ``frame_repeat`` (a stalled stream); a window becomes ``still_window`` with that
    chance (every frame its last). Nothing is drawn for a factor that is off.
    """
    rows = np.asarray(rows)
    b, n = rows.shape
    if n < 2 or not cfg.temporal:
        return rows
    k = np.arange(n)
    pos = np.broadcast_to(k, (b, n))
    if cfg.slow_rate < 1:
        rate = rng.uniform(cfg.slow_rate, 1.0, (b, 1))
        pos = (n - 1) - np.rint(rate * (n - 1 - k)).astype(np.int64)
    if cfg.frame_repeat > 0:
        stall = rng.random((b, n)) < cfg.frame_repeat
        stall[:, 0] = stall[:, -1] = False  # the first has none before it; the last is labelled
        # each stalled frame shows the latest frame before it that was not stalled
        keep = np.where(stall, 0, k)
        pos = np.take_along_axis(pos, np.maximum.accumulate(keep, axis=1), axis=1)
    if cfg.still_window > 0:
        pos = np.where(rng.random((b, 1)) < cfg.still_window, n - 1, pos)
    return np.take_along_axis(rows, pos, axis=1)


def profile_augment(section: dict[str, Any] | None) -> AugmentConfig | None:
    """The ``classifier.augment`` section as a config; None when absent or ``enabled`` false."""
    if not section:
        return None
    sec = dict(section)
    if not sec.pop("enabled", True):
        return None
    return AugmentConfig.from_dict(sec)
