"""The motor model: reaching movements in the user's arm space, planned through the map.

:class:`Belief` is the participant's internal model of the map, the true map blended with an
affine guess (:func:`affine_gain`) and anchored at what they see, inverted numerically to
plan; :func:`hand_path` builds a movement's minimum-jerk legs (:func:`min_jerk`) of
Fitts-like duration (:func:`fitts_duration`) with signal-dependent noise. Hand positions are
arm vectors u_rs in metres, targets robot base frame metres.

Method: docs/simulation.md, *Motor model*.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Final

import numpy as np

from pipeline.synth.participants import SimParticipant

HandMap = Callable[[np.ndarray], np.ndarray]  # hand u_rs (n, 3) -> gripper (n, 3), metres
ACROSS_NOISE: Final[float] = 0.7  # noise across the movement relative to along (van Beers 2004)
_FD_STEP: Final[float] = 1e-4  # finite-difference step of the inversion, metres


def min_jerk(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk position profile of normalised time s in [0, 1] (Flash & Hogan 1985)."""
    s = np.clip(s, 0.0, 1.0)
    return 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5


def fitts_duration(distance_m: float, tolerance_m: float, participant: SimParticipant,
                   stretch: float = 0.0) -> float:
    """Seconds of a (sub-)movement of ``distance_m`` into ``tolerance_m`` (Fitts 1954)."""
    t = participant.traits
    ident = np.log2(1.0 + max(distance_m, 0.0) / max(tolerance_m, 1e-4))
    return float((t.fitts_a + t.fitts_b * ident) * (1.0 + t.stretch_slowdown * stretch))


def affine_gain(f: HandMap, inside: Callable[[np.ndarray], np.ndarray],
                participant: SimParticipant, n: int = 400, seed: int = 0) -> np.ndarray:
    """Least-squares linear part A (3, 3) of the map ``f`` over the participant's
    comfortable space: hand positions in front of the shoulder within comfortable reach
    whose target is ``inside`` the workspace (where the gripper follows the map)."""
    rng = np.random.default_rng(seed)
    c = participant.comfort_m
    U = np.column_stack([rng.uniform(-0.6, 0.4, 4 * n), rng.uniform(-0.6, 0.1, 4 * n),
                         rng.uniform(0.25, 0.95, 4 * n)]) * c
    U = U[np.linalg.norm(U, axis=1) <= c][:n]
    R = f(U)
    keep = np.asarray(inside(R), dtype=bool)
    if keep.sum() >= 12:
        U, R = U[keep], R[keep]
    X = np.hstack([U, np.ones((len(U), 1))])
    coef, *_ = np.linalg.lstsq(X, R, rcond=None)
    return coef[:3].T


class Belief:
    """A participant's internal model of the map ``f`` and its numerical inverse."""

    def __init__(self, f: HandMap, participant: SimParticipant, alpha: float,
                 A: np.ndarray) -> None:
        self.f = f
        self.participant = participant
        self.alpha = float(alpha)
        self.A = A

    def predict(self, U: np.ndarray, u0: np.ndarray, r0: np.ndarray, f0: np.ndarray
                ) -> np.ndarray:
        """f_b at hand positions U (n, 3), anchored at (u0, r0); f0 = f(u0)."""
        out = r0 + (1.0 - self.alpha) * (U - u0) @ self.A.T
        if self.alpha > 0:
            out = out + self.alpha * (self.f(U) - f0)
        return out

    def invert(self, target: np.ndarray, u0: np.ndarray, r0: np.ndarray,
               iterations: int = 30, tol: float = 1e-6) -> np.ndarray:
        """Hand position (3,) the participant believes sends the gripper to ``target``.

        Levenberg-Marquardt from the affine guess, finite-difference Jacobians, every iterate
        projected onto the reachable set; returns the best point found (the nearest the
        participant can get when the target is out of their reach).
        """
        p = self.participant
        f0 = self.f(u0[None])[0]
        E = np.eye(3) * _FD_STEP

        def resid(u: np.ndarray) -> np.ndarray:
            return self.predict(u[None], u0, r0, f0)[0] - target

        u = p.clamp(u0 + np.linalg.lstsq(self.A, target - r0, rcond=None)[0])
        res = resid(u)
        err = float(res @ res)
        lam = 1e-3
        for _ in range(iterations):
            if err < tol * tol:
                break
            vals = self.predict(u + E, u0, r0, f0) - target
            J = (vals - res).T / _FD_STEP  # (3, 3), column k = d f / d u_k
            H = J.T @ J
            step = np.linalg.solve(H + lam * np.diag(np.diag(H)) + 1e-12 * np.eye(3),
                                   -J.T @ res)
            u_new = p.clamp(u + step)
            r_new = resid(u_new)
            e_new = float(r_new @ r_new)
            if e_new < err:
                u, res, err = u_new, r_new, e_new
                lam = max(lam / 3.0, 1e-9)
            else:
                lam *= 4.0
                if lam > 1e6:
                    break
        return u


def hand_path(points: np.ndarray, durations_s: np.ndarray | list[float],
              participant: SimParticipant, rng: np.random.Generator,
              fps: float = 30.0) -> np.ndarray:
    """Planned hand path through ``points`` (m, 3) (the first is the start) -> frames (k, 3).

    One minimum-jerk leg per pair of consecutive points (``durations_s``, one per leg): a
    continuous movement that slows down at its via points (lift, carry, lower), plus
    signal-dependent noise accumulated along the whole path (see the module docstring).
    The first frame is one step after the start; the last is the noisy endpoint.
    """
    pts = np.asarray(points, dtype=np.float64)
    legs = []
    for a, b, T in zip(pts[:-1], pts[1:], durations_s, strict=True):
        k = max(int(round(T * fps)), 2)
        legs.append(a + (b - a) * min_jerk(np.arange(1, k + 1) / k)[:, None])
    nominal = np.vstack(legs)
    k = len(nominal)
    t = participant.traits
    if t.sdn <= 0:
        return nominal
    prev = np.vstack([pts[:1], nominal[:-1]])
    v = (nominal - prev) * fps  # m/s
    speed2 = (v * v).sum(1)
    d = v / np.maximum(np.sqrt(speed2), 1e-12)[:, None]
    gain = 1.0 + t.stretch_noise * participant.stretch(nominal) ** 2
    xi = rng.standard_normal((k, 3))
    along = (xi * d).sum(1, keepdims=True) * d
    xi = along + ACROSS_NOISE * (xi - along)
    incr = t.sdn * gain[:, None] * np.sqrt(speed2 / fps)[:, None] * xi
    dev = np.cumsum(incr, axis=0)
    return participant.clamp(nominal + dev)
