"""Shape statistics of binary hand crops, and how far two sets of crops are apart.

:func:`crop_stats` gives per (50, 50) binary crop ``area``, ``hole_fraction``,
``raggedness`` and ``border_fraction``; :func:`set_distance` compares two sets per feature
with the 1-Wasserstein distance and the two-sample KS statistic (scipy).

Method: docs/real-hands.md, *Crop statistics*.
"""

from __future__ import annotations

from typing import Final

import cv2
import numpy as np
from scipy.stats import ks_2samp, wasserstein_distance

FEATURES: Final[tuple[str, ...]] = ("area", "hole_fraction", "raggedness", "border_fraction")


def crop_stats(crop: np.ndarray) -> dict[str, float]:
    """The four statistics of one binary crop (size, size) {0, 1}; NaN shape figures for an
    empty crop (area 0)."""
    sil = (np.asarray(crop) > 0).astype(np.uint8)
    n = int(sil.sum())
    ring = np.concatenate([sil[0], sil[-1], sil[1:-1, 0], sil[1:-1, -1]])
    out = {"area": n / sil.size, "border_fraction": float(ring.mean())}
    if n == 0:
        return out | {"hole_fraction": float("nan"), "raggedness": float("nan")}
    contours, _ = cv2.findContours(sil, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    filled = np.zeros_like(sil)
    cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
    filled |= sil  # single-pixel contours draw nothing inside; keep them
    n_filled = int(filled.sum())
    # a pixel grid's boundary: the contour through the pixel centres plus half a pixel all
    # round, so a lone pixel has perimeter 4 (not 0) and area 1
    perimeter = sum(cv2.arcLength(c, True) for c in contours) + np.pi * len(contours)
    out["hole_fraction"] = (n_filled - n) / n_filled
    out["raggedness"] = float(perimeter) ** 2 / n_filled
    return out


def stats_table(crops: np.ndarray) -> dict[str, np.ndarray]:
    """{feature: (N,) float} of crops (N, size, size)."""
    rows = [crop_stats(c) for c in crops]
    return {f: np.array([r[f] for r in rows], dtype=float) for f in FEATURES}


def feature_distance(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    """Wasserstein-1 distance and KS statistic of two samples (NaNs dropped)."""
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    if a.size == 0 or b.size == 0:
        return {"wasserstein": float("nan"), "ks": float("nan"), "ks_p": float("nan")}
    ks = ks_2samp(a, b)
    return {"wasserstein": float(wasserstein_distance(a, b)), "ks": float(ks.statistic),
            "ks_p": float(ks.pvalue)}


def set_distance(a: dict[str, np.ndarray], la: np.ndarray, b: dict[str, np.ndarray],
                 lb: np.ndarray) -> dict[str, dict[str, float]]:
    """Per feature, the distance of two labelled sets of crop statistics, class by class.

    a, b: :func:`stats_table` outputs; la, lb: (N,) labels (0 open, 1 closed). Each class
    present in both sets is compared; a feature's figures are the mean over those classes
    weighted by ``b``'s count of each (``b`` is the reference, e.g. a real set). Returns
    {feature: {"wasserstein", "ks", "classes"}}.
    """
    la, lb = np.asarray(la), np.asarray(lb)
    classes = [c for c in (0, 1) if (la == c).any() and (lb == c).any()]
    out: dict[str, dict[str, float]] = {}
    for f in FEATURES:
        w = np.array([(lb == c).sum() for c in classes], dtype=float)
        per = [feature_distance(a[f][la == c], b[f][lb == c]) for c in classes]
        if not per:
            out[f] = {"wasserstein": float("nan"), "ks": float("nan"), "classes": 0}
            continue
        out[f] = {k: float(np.average([p[k] for p in per], weights=w))
                  for k in ("wasserstein", "ks")} | {"classes": len(classes)}
    return out
