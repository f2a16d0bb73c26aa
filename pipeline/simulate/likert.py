"""Simulated Likert answers: an explicit response model driven by measured quantities.

SIMULATED ANSWERS, NOT OPINIONS. :func:`session_measures` measures, on a participant's own
trials of a mapping, the variation of the map's local gain (:func:`local_gain`) along their
hand paths (Q1, smoothness) and the corrections, arm stretch and clamped frames near the
workspace boundary (Q2, difficulty); :func:`answers` turns them into 1-5 answers with the
stated coefficients of :class:`LikertConfig`, a response-style bias and noise.

Method: docs/simulation.md, *Simulated Likert answers*.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np
from annotated_types import Interval

from pipeline.simulate.scene import Scene, distance_to_polygon

# ranges of the settings, checked when read from a profile (pipeline.profiles)
Points = Annotated[float, Interval(ge=0.0, le=1000.0)]  # Likert points per unit
Spread = Annotated[float, Interval(ge=0.0, le=10.0)]  # std in points


@dataclass(frozen=True)
class LikertConfig:
    """Coefficients of the response model (assumptions, see the module docstring)."""

    q1_per_cv: Points = 8.0  # Q1 points lost per unit of gain coefficient of variation
    q2_per_correction: Points = 0.8  # Q2 points per corrective sub-movement at a boundary target
    q2_per_stretch: Points = 3.0  # Q2 points per unit of mean stretch beyond comfort there
    q2_per_clamped: Points = 6.0  # Q2 points per fraction of frames held at the edge
    # a target this close to the workspace edge is "near the boundary"
    boundary_m: Annotated[float, Interval(ge=0.0, le=10.0)] = 0.06
    # a horizontal clamp larger than this holds the gripper at the edge
    clamp_m: Annotated[float, Interval(ge=0.0, le=1.0)] = 0.002
    response_sd: Spread = 0.4  # std of a participant's response style (points)
    answer_sd: Spread = 0.35  # std of the noise of one answer (points)
    # m/s of hand speed above which a frame counts as moving
    moving_speed: Annotated[float, Interval(ge=0.0, le=10.0)] = 0.02
    # measure the gain on every k-th moving frame
    gain_every: Annotated[int, Interval(ge=1, le=1000)] = 3


def local_gain(f: Callable[[np.ndarray], np.ndarray], U: np.ndarray,
               eps: float = 1e-3) -> np.ndarray:
    """Mean singular value (n,) of the finite-difference Jacobian of ``f`` at U (n, 3)."""
    if len(U) == 0:
        return np.zeros(0)
    base = f(U)
    J = np.stack([(f(U + eps * e) - base) / eps for e in np.eye(3)], axis=-1)  # (n, 3, 3)
    return np.linalg.svd(J, compute_uv=False).mean(axis=1)


def session_measures(attempts: Sequence[Any], predict: Callable[[np.ndarray], np.ndarray],
                     scene: Scene, cfg: LikertConfig, fps: float = 30.0) -> dict[str, float]:
    """The response model's inputs from one mapping's attempts (AttemptResult with logs).

    predict: the map before the workspace clamp, hand u_rs (n, 3) -> robot (n, 3).
    """
    gains, stretch, corr, n_boundary = [], [], 0, 0
    clamped, frames = 0, 0
    for a in attempts:
        lg = a.log
        if len(lg.get("u", [])) < 2:
            continue
        U = np.asarray(lg["u"], dtype=np.float64)
        speed = np.linalg.norm(np.diff(U, axis=0), axis=1) * fps
        moving = np.flatnonzero(speed > cfg.moving_speed)[::cfg.gain_every] + 1
        gains.append(local_gain(predict, U[moving]))
        meas = np.asarray(lg["u_meas"], dtype=np.float64)
        target = np.asarray(lg["target"], dtype=np.float64)
        raw = predict(meas)
        clamped += int((np.linalg.norm((raw - target)[:, :2], axis=1) > cfg.clamp_m).sum())
        frames += len(U)
        moves = a.moves
        for i, m in enumerate(moves):
            if m["kind"] != "primary":
                continue
            t = np.asarray(m["target"])
            if distance_to_polygon(t[None, :2], scene.workspace_xy)[0] > cfg.boundary_m:
                continue
            n_boundary += 1
            stretch.append(m["stretch"])
            j = i + 1
            while j < len(moves) and moves[j]["kind"] == "correction":
                corr += 1
                stretch.append(moves[j]["stretch"])
                j += 1
    g = np.concatenate(gains) if gains else np.zeros(0)
    return {"gain_mean": float(g.mean()) if len(g) else float("nan"),
            "gain_cv": float(g.std() / g.mean()) if len(g) and g.mean() > 0 else 0.0,
            "boundary_moves": n_boundary,
            "boundary_corrections_per_move": corr / n_boundary if n_boundary else 0.0,
            "boundary_stretch": float(np.mean(stretch)) if stretch else 0.0,
            "clamped_fraction": clamped / frames if frames else 0.0}


def answers(measures: dict[str, dict[str, float]], cfg: LikertConfig,
            rng: np.random.Generator) -> list[dict[str, Any]]:
    """Q1 and Q2 per mapping from ``measures`` (mapping -> session_measures), seeded."""
    bias = rng.normal(0.0, cfg.response_sd, 2)
    out = []
    for mapping in sorted(measures):
        m = measures[mapping]
        q1 = 5.0 - cfg.q1_per_cv * m["gain_cv"] + bias[0]
        q2 = (1.0 + cfg.q2_per_correction * m["boundary_corrections_per_move"]
              + cfg.q2_per_stretch * m["boundary_stretch"]
              + cfg.q2_per_clamped * m["clamped_fraction"] + bias[1])
        for question, latent in (("Q1", q1), ("Q2", q2)):
            value = int(np.clip(np.rint(latent + rng.normal(0.0, cfg.answer_sd)), 1, 5))
            out.append({"mapping": mapping, "question": question, "answer": value,
                        "latent": round(float(latent), 3)})
    return out
