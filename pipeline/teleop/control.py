"""The control law of teleoperation: arm vector and P(closed) in, gripper target and command out.

:class:`ControlLaw` steps once per frame: u_rs (3,) or lost -> One-Euro filter -> map (TPS-PM
or NA-PM) -> safety (hold / clamp / step limit) -> target (3,) or None, and P(closed) -> the
gripper state machine -> closed. The teleop loop and the simulated trials both drive the
robot through it; it does no I/O (:class:`ControlConfig`, :class:`ControlStep`).

Method: docs/teleop.md (the control law, *Stages*).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from pipeline.gripper_command import GripperConfig, GripperDebouncer
from pipeline.teleop.filters import OneEuroConfig, OneEuroFilter
from pipeline.teleop.safety import Flag, SafetyConfig, SafetyGate, Workspace

#: Stages of :meth:`ControlLaw.step`, in order (the names of their latency columns).
CONTROL_STAGES: tuple[str, ...] = ("filter", "map", "safety", "gripper")


class ArmMapping(Protocol):
    """Human arm -> gripper position (e.g. ``pipeline.mapping.PoseMap`` for TPS-PM or
    ``pipeline.mapping.NaiveAffineMap`` for NA-PM, which carry their own mirroring and arm
    length)."""

    def predict_one(self, u_rs: np.ndarray) -> np.ndarray:
        """u_rs (3,) metres (paper Eq. 4, not mirrored) -> target (3,), robot base frame, m."""
        ...


@dataclass(frozen=True)
class ControlConfig:
    """Settings of the law: the hand-position filter, the gripper stage, the safety rules."""

    one_euro: OneEuroConfig = OneEuroConfig()
    gripper: GripperConfig = GripperConfig()
    safety: SafetyConfig = SafetyConfig()


@dataclass(frozen=True, slots=True)
class ControlStep:
    """What the law decided for one frame.

    u_filt: (3,) filtered arm vector, metres (NaN when the arm was lost); mapped: (3,) mapped
    target before the safety rules, or None (arm lost); target: (3,) commanded gripper
    position (robot base frame, metres), or None before the first one; closed: commanded
    gripper state; flags: :class:`~pipeline.teleop.safety.Flag` bits of this frame.
    """

    u_filt: np.ndarray
    mapped: np.ndarray | None
    target: np.ndarray | None
    closed: bool
    flags: int
    t_end_ns: int = 0  # perf_counter_ns at the end of a timed step (0 when untimed)


class ControlLaw:
    """Stateful filter -> map -> safety -> gripper step (see the module docstring).

    mapping: the arm map in use; workspace: the safety gate's reachable set (None: no clamp).
    """

    def __init__(self, mapping: ArmMapping, workspace: Workspace | None,
                 cfg: ControlConfig = ControlConfig()) -> None:
        self.mapping = mapping
        self.cfg = cfg
        self.filter = OneEuroFilter(cfg.one_euro)
        self.gripper = GripperDebouncer(cfg.gripper)
        self.safety = SafetyGate(workspace, cfg.safety)
        self._arm_was_lost = True

    def step(self, u_rs: np.ndarray | None, p_closed: float | None, stamp_ns: int,
             lat: dict[str, int] | None = None, t_start_ns: int | None = None) -> ControlStep:
        """One frame: ``u_rs`` (3,) metres or None / non-finite (arm lost), ``p_closed`` in
        [0, 1] or None / NaN (hand lost), ``stamp_ns`` the frame time (increasing, ns).

        ``lat``, when given, receives each stage's nanoseconds (:data:`CONTROL_STAGES`),
        timed with ``time.perf_counter_ns`` from ``t_start_ns`` (the caller's last clock
        read, so a caller's stages and these add up without gaps; default: now) to the
        returned ``t_end_ns``.
        """
        clock = time.perf_counter_ns if lat is not None else None
        t0 = (t_start_ns if t_start_ns is not None else clock()) if clock else 0
        arm_ok = u_rs is not None and bool(np.isfinite(u_rs).all())
        if arm_ok:
            if self._arm_was_lost:
                self.filter.reset()  # start again from the new position, not from before the gap
                self._arm_was_lost = False
            u_filt = np.array(self.filter(stamp_ns, (u_rs[0], u_rs[1], u_rs[2])))
        else:
            self._arm_was_lost = True
            u_filt = np.full(3, np.nan)
        t1 = clock() if clock else 0
        # a copy the law owns: the safety gate keeps its target, and a map may reuse its buffer
        mapped = np.array(self.mapping.predict_one(u_filt), dtype=np.float64) if arm_ok else None
        t2 = clock() if clock else 0
        target, flags = self.safety.step(mapped)
        t3 = clock() if clock else 0
        hand_ok = p_closed is not None and not math.isnan(p_closed)
        if hand_ok:
            closed = self.gripper.update(p_closed)
            if (p_closed >= self.cfg.gripper.decision_threshold) != closed:
                flags |= Flag.DEBOUNCED
        else:
            closed = self.gripper.hold()
            flags |= Flag.GRIPPER_HELD
        t4 = 0
        if clock:
            t4 = clock()
            lat.update(filter=t1 - t0, map=t2 - t1, safety=t3 - t2, gripper=t4 - t3)
        return ControlStep(u_filt, mapped, target, closed, int(flags), t4)
