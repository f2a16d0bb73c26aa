"""Safety rules between the pose map and the robot: hold, clamp, limit the step; count each.

:class:`SafetyGate` takes the mapped target (robot base frame, metres) or ``None`` per frame
and holds, clamps into the :class:`Workspace` and limits the step to ``max_step_m``
(:class:`SafetyConfig`), setting :class:`Flag` bits; :class:`InterventionCounts` counts every
intervention, the gripper holds and debounce suppressions the loop decides included.

Method: docs/teleop.md, *Stages* ("safety") and *The output bag* ("Flags").
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from enum import IntFlag
from typing import Annotated, Protocol

import numpy as np
from annotated_types import Interval

from study.errors import UserError


class Flag(IntFlag):
    """Interventions of one frame, published as the ``/teleop/flags`` bitmask (std_msgs/UInt8)."""

    POSITION_HELD = 1  # arm not measurable (joints NaN / skeleton lost): last target held
    GRIPPER_HELD = 2  # no valid hand crop (hand lost): last gripper state held
    CLAMPED = 4  # target projected into the reachable workspace
    STEP_LIMITED = 8  # move shortened to max_step_m
    DEBOUNCED = 16  # the plain reading (P >= 0.5) disagrees with the command (hysteresis/debounce)
    NO_TARGET = 32  # no target commanded yet (nothing to hold): no pose published this frame
    NO_INPUT = 64  # live: no frame for the hold timeout; nothing new commanded (robot holds)


class Workspace(Protocol):
    """Reachable set of gripper positions (robot base frame, metres) for the task orientation."""

    def clamp(self, xyz: np.ndarray) -> np.ndarray:
        """The reachable point nearest ``xyz`` (3,); ``xyz`` itself when it is reachable."""
        ...


@dataclass(frozen=True)
class SafetyConfig:
    """Safety rules of the loop."""

    # ranges: checked when read from a profile (pipeline.profiles) and by __post_init__
    max_step_m: Annotated[float, Interval(gt=0.0, le=10.0)] = 0.05  # largest move per frame,
    #                               metres (0.05 m at 30 FPS = 1.5 m/s)
    clamp_tol_m: Annotated[float, Interval(ge=0.0, le=1.0)] = 1e-6  # a clamp moving the
    #                               target less than this is not an intervention

    def __post_init__(self) -> None:
        if not (isinstance(self.max_step_m, int | float) and math.isfinite(self.max_step_m)
                and self.max_step_m > 0):
            raise UserError(f"safety: max_step_m = {self.max_step_m!r}; expected a positive "
                            "number of metres")
        if not (isinstance(self.clamp_tol_m, int | float) and self.clamp_tol_m >= 0):
            raise UserError(f"safety: clamp_tol_m = {self.clamp_tol_m!r}; expected >= 0")

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


@dataclass
class InterventionCounts:
    """Frames with each flag, and events (runs of consecutive flagged frames)."""

    frames: dict[str, int] = field(default_factory=lambda: {f.name: 0 for f in Flag})
    events: dict[str, int] = field(default_factory=lambda: {f.name: 0 for f in Flag})
    n_frames: int = 0
    _prev: int = 0

    def add(self, flags: int) -> None:
        self.n_frames += 1
        if flags:
            for f in Flag:
                if flags & f:
                    self.frames[f.name] += 1  # type: ignore[index]
                    if not self._prev & f:
                        self.events[f.name] += 1  # type: ignore[index]
        self._prev = flags

    def to_dict(self) -> dict[str, object]:
        return {"n_frames": self.n_frames, "frames": dict(self.frames),
                "events": dict(self.events)}


class SafetyGate:
    """Stateful hold / clamp / step-limit rule set (see the module docstring)."""

    def __init__(self, workspace: Workspace | None, cfg: SafetyConfig = SafetyConfig()) -> None:
        self.workspace = workspace
        self.cfg = cfg
        self.last: np.ndarray | None = None  # last commanded target (3,)

    def reset(self) -> None:
        self.last = None

    def step(self, target: np.ndarray | None) -> tuple[np.ndarray | None, int]:
        """Commanded target (3,) or None (nothing to command yet), and this frame's flags."""
        if target is None or not np.isfinite(target).all():
            if self.last is None:
                return None, Flag.NO_TARGET | Flag.POSITION_HELD
            return self.last, int(Flag.POSITION_HELD)
        flags = 0
        out = self._clamp(target)
        if out is not target:
            flags |= Flag.CLAMPED
        if self.last is not None:
            d = out - self.last
            dist = math.sqrt(float(d @ d))
            if dist > self.cfg.max_step_m:
                limited = self.last + d * (self.cfg.max_step_m / dist)
                out = self._clamp(limited)
                flags |= Flag.STEP_LIMITED
        self.last = out
        return out, flags

    def _clamp(self, xyz: np.ndarray) -> np.ndarray:
        """``xyz`` itself if reachable (within clamp_tol_m), else the clamped copy."""
        if self.workspace is None:
            return xyz
        c = np.asarray(self.workspace.clamp(xyz), dtype=np.float64)
        d = c - xyz
        if float(d @ d) <= self.cfg.clamp_tol_m ** 2:
            return xyz
        return c
