"""Calibration sessions: from a recording's prompts and skeletons to 16 user keyposes.

A calibration session (episode kind "calibration") prompts keyposes on
``/calibration/keypose``: values 0-15 ask the user to hold keypose k, value 16
(:data:`STRETCH_PROMPT`) asks for a straight, stretched right arm (the NA-PM calibration).
For every keypose the frames of its (last) prompt, minus the first ``settle_s`` seconds,
form the hold; the keypose is the arm vector of the hold's median skeleton (the median of
each joint coordinate, §4.2.3), mirrored if the interface mirrors.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from pipeline.arm import arm_vector, tracked
from pipeline.mapping.config import MappingConfig
from pipeline.mapping.napm import stretch_arm_length
from study.errors import UserError

if TYPE_CHECKING:  # the MCAP reader is imported by read_session only: the QA and the maps
    from pipeline.episode import Episode  # that use Hold need no episode I/O

N_KEYPOSES: Final[int] = 16
STRETCH_PROMPT: Final[int] = 16


@dataclass(frozen=True)
class Hold:
    """Statistics of one keypose hold (times in seconds, distances in metres)."""

    keypose: int
    prompted_s: float  # duration of the prompt
    settled_s: float  # tracked time after settling (what the median is taken over)
    n_frames: int  # settled, tracked frames
    tracked_fraction: float  # of the settled frames
    spread_m: float  # median distance of the settled hand positions from the keypose

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass
class CalibrationSession:
    """User keyposes of one session: X (16, 3) metres (u_rs, mirrored if configured)."""

    participant: str
    episode: str
    keyposes: np.ndarray
    holds: list[Hold]
    arm_length_m: float | None  # from the stretch prompt, None without one
    source: str = ""
    meta: dict[str, str] = field(default_factory=dict)


def _runs(values: np.ndarray) -> list[tuple[int, int, int]]:
    """(value, start, stop) of the maximal runs of equal values."""
    edges = np.flatnonzero(np.diff(values)) + 1
    starts = np.r_[0, edges]
    stops = np.r_[edges, len(values)]
    return [(int(values[s]), int(s), int(e)) for s, e in zip(starts, stops, strict=True)]


def holds_from_episode(ep: Episode, cfg: MappingConfig, where: str = "") -> CalibrationSession:
    """Keyposes and hold statistics of a calibration episode (see the module docstring)."""
    where = where or ep.meta.key
    if ep.keyposes is None:
        raise UserError(f"{where}: no /calibration/keypose prompts; expected a calibration "
                        "session")
    prompts = np.asarray(ep.keyposes, dtype=np.int64)
    bad = sorted(set(prompts[(prompts > STRETCH_PROMPT)].tolist()))
    if bad:
        raise UserError(f"{where}: prompt value(s) {bad} on /calibration/keypose; expected "
                        f"0-15 (keyposes) or {STRETCH_PROMPT} (arm stretch)")
    t = (ep.stamps_ns - ep.stamps_ns[0]) / 1e9
    dt = 1.0 / ep.meta.fps
    last: dict[int, tuple[int, int]] = {}
    for value, s, e in _runs(prompts):
        if value >= 0:
            last[value] = (s, e)  # a repeated prompt replaces the earlier one
    seen = sorted(k for k in last if k < N_KEYPOSES)
    missing = [k for k in range(N_KEYPOSES) if k not in last]
    if missing:
        if seen and missing == list(range(max(seen) + 1, N_KEYPOSES)):
            raise UserError(f"{where}: has only {len(seen)} keypose holds, expected "
                            f"{N_KEYPOSES} (the prompts stop after keypose {max(seen)})")
        raise UserError(f"{where}: keypose(s) {missing} never prompted; expected a hold for "
                        f"each of keyposes 0-{N_KEYPOSES - 1}")
    hand = cfg.hand_joint
    X = np.empty((N_KEYPOSES, 3))
    holds: list[Hold] = []
    for k in range(N_KEYPOSES):
        s, e = last[k]
        frames = np.arange(s, e)
        settled = frames[t[frames] - t[s] >= cfg.hold.settle_s]
        ok = settled[tracked(ep.joints[settled], hand)] if len(settled) else settled
        prompted = float(t[e - 1] - t[s] + dt)
        if len(ok) == 0:
            X[k] = np.nan
            holds.append(Hold(k, prompted, 0.0, 0, 0.0, float("nan")))
            continue
        median_skeleton = np.median(ep.joints[ok], axis=0)
        X[k] = arm_vector(median_skeleton, hand, mirror=cfg.mirror)
        per_frame = arm_vector(ep.joints[ok], hand, mirror=cfg.mirror)
        spread = float(np.median(np.linalg.norm(per_frame - X[k], axis=1)))
        holds.append(Hold(k, prompted, float(len(ok) * dt), int(len(ok)),
                          float(len(ok) / max(len(settled), 1)), spread))
    arm_len = None
    if STRETCH_PROMPT in last:
        s, e = last[STRETCH_PROMPT]
        try:
            arm_len = stretch_arm_length(ep.joints[s:e], hand)
        except UserError as exc:
            raise UserError(f"{where}: {exc}") from None
    return CalibrationSession(ep.meta.participant, ep.meta.episode, X, holds, arm_len,
                              where, dict(ep.meta.extra))


def read_session(path: str | os.PathLike[str], cfg: MappingConfig) -> CalibrationSession:
    """Read a calibration MCAP and extract its keyposes."""
    path = Path(path)
    from pipeline.episode import read_episode  # the MCAP stack: see TYPE_CHECKING above

    ep = read_episode(path, kind="calibration")
    return holds_from_episode(ep, cfg, str(path))
