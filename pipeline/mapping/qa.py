"""Automatic calibration QA: accept or reject a user's 16 keyposes, with reasons.

:class:`CalibrationQA` fits the keyposes (m, 3) against the robot's and sets ``accepted_``,
``reasons_`` (:class:`Reason`: code, one-line message, keyposes) and ``metrics_``; the codes
are the holds, ``too_close``, ``placement``, ``fold_over``, ``bending``, ``lazy_arm`` and
``degenerate``.

Method: docs/mapping.md, *Automatic QA*.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.spatial import Delaunay, QhullError

from pipeline.mapping._checks import MappingError, as_points, check_unisolvent
from pipeline.mapping.config import HoldConfig, QAConfig
from pipeline.mapping.session import Hold
from pipeline.mapping.tps import ThinPlateSpline

if TYPE_CHECKING:
    from numpy.typing import ArrayLike


@dataclass(frozen=True)
class Reason:
    """Why a calibration is rejected: a stable code, a one-line message, keyposes involved."""

    code: str
    message: str
    keyposes: tuple[int, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {"code": self.code, "message": self.message, "keyposes": list(self.keyposes)}


@dataclass
class QAReport:
    accepted: bool
    reasons: list[Reason] = field(default_factory=list)
    metrics: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"accepted": self.accepted, "reasons": [r.to_dict() for r in self.reasons],
                "metrics": self.metrics}


def hull_samples(X: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """n points uniform in the convex hull of X (m, 3): volume-weighted Delaunay simplices."""
    tri = Delaunay(X)
    S = tri.simplices
    vol = np.abs(np.linalg.det(X[S[:, 1:]] - X[S[:, :1]]))
    k = rng.choice(len(S), n, p=vol / vol.sum())
    b = rng.dirichlet(np.ones(4), n)
    return np.einsum("nk,nkd->nd", b, X[S[k]])


def neighbour_pairs(Y: np.ndarray, k: int) -> list[tuple[int, int]]:
    """Unordered pairs (i, j) with j among the k nearest robot keyposes of i."""
    d = np.linalg.norm(Y[:, None] - Y[None], axis=2)
    np.fill_diagonal(d, np.inf)
    pairs = {tuple(sorted((i, int(j)))) for i in range(len(Y)) for j in np.argsort(d[i])[:k]}
    return sorted(pairs)


class CalibrationQA:
    """Calibration QA estimator: ``fit(X, Y)`` sets ``accepted_``, ``reasons_``, ``metrics_``.

    Parameters
    ----------
    config : QAConfig thresholds; hold_config : HoldConfig for the hold checks;
    kernel, smoothing : the TPS that will be used (the fold-over check fits it).
    """

    def __init__(self, config: QAConfig | None = None, hold_config: HoldConfig | None = None,
                 kernel: str = "r", smoothing: float = 0.0) -> None:
        self.config = config
        self.hold_config = hold_config
        self.kernel = kernel
        self.smoothing = smoothing

    def fit(self, X: ArrayLike, Y: ArrayLike, holds: list[Hold] | None = None,
            arm_length_m: float | None = None) -> CalibrationQA:
        """Judge user keyposes X (16, 3) against robot keyposes Y (16, 3)."""
        cfg = self.config or QAConfig()
        hcfg = self.hold_config or HoldConfig()
        reasons: list[Reason] = []
        metrics: dict[str, float] = {}
        Y = as_points(Y, "robot keyposes", n_min=5)
        Xa = np.asarray(X, dtype=np.float64)
        if Xa.shape != Y.shape:
            raise MappingError(f"user keyposes have shape {Xa.shape}, expected {Y.shape} (one "
                               "per robot keypose)")
        if holds is not None:
            reasons += self._hold_reasons(holds, hcfg)
            metrics["min_settled_s"] = float(min(h.settled_s for h in holds))
            metrics["max_spread_m"] = float(np.nanmax([h.spread_m for h in holds])) \
                if np.isfinite([h.spread_m for h in holds]).any() else float("nan")
        if not np.isfinite(Xa).all():
            bad = tuple(int(i) for i in np.flatnonzero(~np.isfinite(Xa).all(1)))
            reasons.append(Reason("untracked", f"keypose(s) {list(bad)} have no tracked "
                                  "frame", bad))
            return self._done(reasons, metrics)
        X = Xa
        reasons += self._separation(X, Y, cfg, metrics)
        reasons += self._placement(X, Y, cfg, metrics)
        if arm_length_m is not None and arm_length_m > 0:
            ratio = float(np.sqrt(((X - X.mean(0)) ** 2).sum(1).mean()) / arm_length_m)
            metrics["reach_ratio"] = ratio
            if ratio < cfg.min_reach_ratio:
                reasons.append(Reason("lazy_arm", f"keyposes spread over {ratio:.2f} of the "
                                      f"arm length, expected >= {cfg.min_reach_ratio}"))
        try:
            check_unisolvent(X, "user keyposes")
            hull = hull_samples(X, cfg.hull_samples, np.random.default_rng(cfg.seed))
        except (MappingError, QhullError) as exc:
            reasons.append(Reason("degenerate", str(exc).splitlines()[0]))
            return self._done(reasons, metrics)
        tps = ThinPlateSpline(self.kernel, self.smoothing).fit(X, Y)
        det_a = float(np.linalg.det(tps.affine_[1:]))
        det = np.linalg.det(tps.jacobian(hull))
        ratio = det / det_a if det_a > 0 else np.full_like(det, -np.inf)
        metrics["affine_det"] = det_a
        metrics["min_det_ratio"] = float(ratio.min())
        metrics["fold_fraction"] = float((det <= 0).mean())
        if det_a <= 0:
            reasons.append(Reason("fold_over", "the affine part of the map is a reflection "
                                  f"(det {det_a:.3g} <= 0): the keyposes are mirrored"))
        elif ratio.min() < cfg.min_det_ratio:
            frac = float((det <= 0).mean())
            what = (f"folds over (det J <= 0) in {100 * frac:.1f}% of the user's hull"
                    if frac > 0 else f"nearly folds (min det J / det A {ratio.min():.2f})")
            reasons.append(Reason("fold_over", f"the map {what}; expected det J / det A >= "
                                  f"{cfg.min_det_ratio}"))
        f, a = tps.predict(hull), tps.predict_affine(hull)
        na = f - a
        bend = float(np.sqrt(((na - na.mean(0)) ** 2).sum(1).mean())
                     / np.sqrt(((a - a.mean(0)) ** 2).sum(1).mean()))
        metrics["bending_ratio"] = bend
        metrics["bending_energy"] = tps.bending_energy()
        if bend > cfg.max_bending_ratio:
            reasons.append(Reason("bending", f"non-affine displacement is {bend:.2f} of the "
                                  f"affine spread, expected <= {cfg.max_bending_ratio}"))
        return self._done(reasons, metrics)

    def _done(self, reasons: list[Reason], metrics: dict[str, float]) -> CalibrationQA:
        self.reasons_ = reasons
        self.metrics_ = metrics
        self.accepted_ = not reasons
        return self

    @property
    def report_(self) -> QAReport:
        return QAReport(self.accepted_, list(self.reasons_), dict(self.metrics_))

    @staticmethod
    def _hold_reasons(holds: list[Hold], h: HoldConfig) -> list[Reason]:
        out: list[Reason] = []
        short = [x.keypose for x in holds if x.settled_s < h.min_hold_s]
        if short:
            worst = min(x.settled_s for x in holds)
            out.append(Reason("hold_short", f"keypose(s) {short} held too briefly (shortest "
                              f"{worst:.2f} s settled, expected >= {h.min_hold_s} s)",
                              tuple(short)))
        shaky = [x.keypose for x in holds if np.isfinite(x.spread_m)
                 and x.spread_m > h.max_spread_m]
        if shaky:
            worst = max(x.spread_m for x in holds if np.isfinite(x.spread_m))
            out.append(Reason("hold_unstable", f"hand not held still at keypose(s) {shaky} "
                              f"(spread up to {worst:.3f} m, expected <= {h.max_spread_m})",
                              tuple(shaky)))
        lost = [x.keypose for x in holds if x.n_frames > 0 and x.tracked_fraction < h.min_tracked]
        if lost:
            out.append(Reason("hold_tracking", f"arm tracked in too few frames at keypose(s) "
                              f"{lost} (expected >= {h.min_tracked:.0%})", tuple(lost)))
        return out

    @staticmethod
    def _separation(X: np.ndarray, Y: np.ndarray, cfg: QAConfig,
                    metrics: dict[str, float]) -> list[Reason]:
        iu = np.triu_indices(len(X), 1)
        du = np.linalg.norm(X[:, None] - X[None], axis=2)[iu]
        dr = np.linalg.norm(Y[:, None] - Y[None], axis=2)[iu]
        rel = (du / dr) / np.median(du / dr)
        metrics["min_separation_m"] = float(du.min())
        metrics["min_relative_separation"] = float(rel.min())
        out = []
        k = int(np.argmin(du))
        if du[k] < cfg.min_separation_m:
            i, j = int(iu[0][k]), int(iu[1][k])
            out.append(Reason("too_close", f"keyposes {i} and {j} are {du[k]:.3f} m apart, "
                              f"expected >= {cfg.min_separation_m} m", (i, j)))
        else:
            k = int(np.argmin(rel))
            if rel[k] < cfg.min_relative_separation:
                i, j = int(iu[0][k]), int(iu[1][k])
                out.append(Reason("too_close", f"keyposes {i} and {j} are {rel[k]:.2f} of the "
                                  "typical user/robot distance ratio apart, expected >= "
                                  f"{cfg.min_relative_separation}", (i, j)))
        return out

    @staticmethod
    def _placement(X: np.ndarray, Y: np.ndarray, cfg: QAConfig,
                   metrics: dict[str, float]) -> list[Reason]:
        M = np.hstack([np.ones((len(X), 1)), X])
        D, *_ = np.linalg.lstsq(M, Y, rcond=None)
        A = D[1:].T
        worst: tuple[float, int, int] = (np.inf, -1, -1)
        bad: set[int] = set()
        for i, j in neighbour_pairs(Y, cfg.neighbours):
            a, b = A @ (X[j] - X[i]), Y[j] - Y[i]
            na, nb = np.linalg.norm(a), np.linalg.norm(b)
            c = float(a @ b / (na * nb)) if na > 0 and nb > 0 else -1.0
            if c < cfg.min_neighbour_cos:
                bad |= {i, j}
            if c < worst[0]:
                worst = (c, i, j)
        metrics["min_neighbour_cos"] = worst[0]
        if not bad:
            return []
        return [Reason("placement", f"relative placement of keyposes {sorted(bad)} does not "
                       f"follow the robot keyposes (worst pair {worst[1]}-{worst[2]}: cosine "
                       f"{worst[0]:.2f}, expected >= {cfg.min_neighbour_cos})",
                       tuple(sorted(bad)))]
