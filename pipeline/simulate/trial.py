"""One attempt of a task: a simulated participant teleoperating through the project's parts.

:class:`AttemptRunner` steps, per frame (30 Hz), the participant's hand and P(closed) through
the teleop loop's own :class:`pipeline.teleop.control.ControlLaw`, the robot's low-pass
(:func:`servo_step`) and the task world, while the participant plans, moves, corrects and
grasps (:mod:`pipeline.simulate.motor`); :class:`AttemptResult` counts atomic movements as
the paper does. :func:`next_caution` is the caution learnt from a collision.

Method: docs/simulation.md, *The signal chain* and *Tasks and rules*.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Annotated, Any, Final, Literal

import numpy as np
from annotated_types import Interval

from pipeline.simulate.gripper import HandStateSource, shift_at
from pipeline.simulate.motor import Belief, HandMap, fitts_duration, hand_path
from pipeline.simulate.physics.config import MujocoConfig
from pipeline.simulate.physics.select import make_world
from pipeline.simulate.rule_world import (
    FINGERTIP_BELOW_TCP_M,
    PLATFORM_DISPLACED,
    STROKE_M,
    PhysicsConfig,
    World,
)
from pipeline.simulate.scene import Scene
from pipeline.simulate.tasks import TaskSpec, judge, on_place, place_point
from pipeline.synth.participants import SimParticipant
from pipeline.teleop.config import TeleopConfig
from pipeline.teleop.control import ControlLaw

#: per-frame log columns of an attempt (see :class:`AttemptResult`)
LOG_COLUMNS: Final[tuple[str, ...]] = ("u", "u_meas", "target", "tcp", "gap", "closed", "p",
                                       "closure", "cubes")


# ranges of the settings, checked when read from a profile (pipeline.profiles); an
# attempt's log holds up to time_limit_s x fps frames
Speed = Annotated[float, Interval(gt=0.0, le=10.0)]  # m/s
Seconds = Annotated[float, Interval(ge=0.0, le=600.0)]
Metres = Annotated[float, Interval(ge=0.0, le=1.0)]
Tol = Annotated[float, Interval(gt=0.0, le=1.0)]  # metres
Tolerance = tuple[Tol, Tol]  # (xy, z) metres
Rate = Annotated[float, Interval(ge=1.0, le=240.0)]  # frames per second
Limit = Annotated[float, Interval(gt=0.0, le=3600.0)]  # seconds
Lag = Annotated[float, Interval(ge=0.0, le=10.0)]  # seconds
Tries = Annotated[int, Interval(ge=1, le=100)]


@dataclass(frozen=True)
class TrialConfig:
    """How an attempt is run (the ``simulate.trial`` profile section)."""

    fps: Rate = 30.0  # frame rate of the loop (Kinect v2)
    time_limit_s: Limit = 150.0  # an attempt not finished by then fails (Table 4 max: 76 s)
    # time constant of the robot's low-pass on the commanded target (servo_step): the
    # VP6242's specification gives no bandwidth for its controller path; a profile setting
    robot_tau_s: Lag = 0.12
    robot_max_speed: Speed = 0.5  # m/s: the robot's speed limit in teleoperation
    settle_speed: Speed = 0.01  # m/s: the participant waits until the gripper is this still
    settle_max_s: Seconds = 2.0  # ... or at most this long
    approach_m: Metres = 0.04  # the gripper comes down onto a target from this height
    via_tol: Tol = 0.03  # m: Fitts tolerance of a via point (lift, carry) of a movement
    via_speed: Speed = 0.01  # m/s: at a via point the hand waits until the gripper is this slow
    via_dwell_s: Seconds = 0.6  # ... or at most this long, then plans the next leg from the view
    # (xy, z) m the participant accepts before acting (x their tol_scale); the physical
    # limits are wider: a grasp works 17 mm off across the fingers, 15 mm along the pads
    tol_grasp: Tolerance = (0.012, 0.015)  # before grabbing
    tol_region: Tolerance = (0.02, 0.02)  # before releasing into a region
    tol_pile: Tolerance = (0.008, 0.012)  # before releasing onto a cube
    tol_platform: Tolerance = (0.01, 0.012)  # before releasing onto the platform
    tol_hoop: Tolerance = (0.01, 0.015)  # before dropping into the hoop
    see_window_s: Seconds = 0.3  # the eye judges the gripper's mean position over this long
    min_move_m: Metres = 0.002  # a (sub-)movement shorter than this is not an atomic movement
    grab_tries: Tries = 4  # grasps tried before the participant re-plans the whole step
    # each attempt ended by pushing the platform/hoop multiplies the participant's clearance
    # over obstacles by this for the task's later attempts
    collision_caution: Annotated[float, Interval(ge=0.0, le=100.0)] = 2.0
    keep_log: bool = True  # keep the per-frame log (for rerun and the Likert measures)
    # the task world: "physics" (MuJoCo, pipeline.simulate.physics) or "rules" (world.py)
    world: Literal["physics", "rules"] = "rules"
    mujoco: MujocoConfig = field(default_factory=MujocoConfig)


def next_caution(caution: float, result: AttemptResult, cfg: TrialConfig) -> float:
    """The clearance multiplier of the task's next attempt after ``result``."""
    return caution * cfg.collision_caution if result.failure == PLATFORM_DISPLACED else caution


@dataclass
class MappingInUse:
    """The map a trial drives with: per-frame prediction, batch prediction for planning
    (projected onto the workspace), and the clamp of the safety gate."""

    name: str  # "TPS-PM" or "NA-PM"
    predict_one: Any  # u_rs (3,) -> target (3,) before projection
    raw: HandMap  # u_rs (n, 3) -> target (n, 3) before projection (the internal model)
    planning: HandMap  # u_rs (n, 3) -> gripper (n, 3) after projection
    clamp: Any  # teleop safety Workspace (clamp(xyz) -> xyz)
    contains: Any  # robot workspace membership (n, 3) -> (n,) bool
    A: np.ndarray  # participant's affine guess of the map (3, 3)


@dataclass
class AttemptResult:
    """What one attempt did. ``log`` holds per-frame arrays (LOG_COLUMNS): u (k, 3) intended
    hand and u_meas (k, 3) filtered measured hand (raw arm frame, m), target (k, 3) gripper
    command and tcp (k, 3) gripper (robot base frame, m), gap (k,) finger gap (m), closed (k,)
    gripper command, p (k,) P(closed), closure (k,) true hand closure, cubes (k, c, 3) cube
    centres in the order of ``cube_names``; ``moves`` one record per (sub-)movement;
    ``events`` the world's and the participant's events."""

    task: int
    mapping: str
    attempt: int
    outcome: str
    failure: str | None
    duration_s: float
    atomic: int
    corrections: int
    grasp_misses: int
    unintended_gripper_changes: int
    moves: list[dict[str, Any]] = field(default_factory=list)
    events: list[dict[str, Any]] = field(default_factory=list)
    log: dict[str, np.ndarray] = field(default_factory=dict)
    cube_names: tuple[str, ...] = ()
    mode: str | None = None  # platform mode of the task

    def summary(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in ("task", "mapping", "attempt", "outcome", "failure",
                                              "duration_s", "atomic", "corrections",
                                              "grasp_misses", "unintended_gripper_changes")}


class _Stop(Exception):
    """The attempt ended (failure or time limit)."""


def servo_gain(dt: float, tau_s: float) -> float:
    """Per-frame gain of the robot's first-order low-pass on the commanded target:
    forward Euler, min(1, dt / τ); 1 (no lag) for τ = 0. Below the speed limit a step of
    the target is followed as 1 - (1 - gain)^n after n frames (-3 dB at about 1 / (2π τ))."""
    return 1.0 if tau_s <= 0 else min(1.0, dt / tau_s)


def servo_step(robot: np.ndarray, target: np.ndarray, gain: float, vmax: float) -> np.ndarray:
    """The robot's next position (3,) m: ``gain`` of the way to ``target``, the step at most
    ``vmax`` m long (the teleoperation speed limit times the frame time)."""
    d = (target - robot) * gain
    n = math.sqrt(float(d @ d))
    if n > vmax:
        d *= vmax / n
    return robot + d


@dataclass(frozen=True)
class Attempt:
    """What one attempt is: the task in its scene, the participant with the mapping they
    drive and their hand-state source and hand-centre shift (3,) m, and its seeded rng."""

    task: TaskSpec
    scene: Scene
    participant: SimParticipant
    mapping: MappingInUse
    hands: HandStateSource
    shift: np.ndarray
    rng: np.random.Generator


@dataclass(frozen=True)
class RunnerConfig:
    """The settings an attempt runs under: the teleop loop's (its control law), the
    trial's and the physics world's."""

    teleop: TeleopConfig
    trial: TrialConfig = field(default_factory=TrialConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)


@dataclass(frozen=True)
class History:
    """What came before the attempt: practice so far (s, the internal model's learning),
    the planning slowdown of the session's early tasks, the attempt's number in its task
    and the clearance multiplier after collisions (:func:`next_caution`)."""

    practice_s: float = 0.0
    plan_factor: float = 1.0
    attempt: int = 1
    caution: float = 1.0


class AttemptRunner:
    """Runs one attempt; see the module docstring. Deterministic for the attempt's rng."""

    def __init__(self, attempt: Attempt, config: RunnerConfig,
                 history: History = History()) -> None:
        task, scene, participant, mapping = (attempt.task, attempt.scene, attempt.participant,
                                             attempt.mapping)
        hands, shift, rng = attempt.hands, attempt.shift, attempt.rng
        cfg, physics, teleop = config.trial, config.physics, config.teleop
        practice_s, plan_factor, caution = (history.practice_s, history.plan_factor,
                                            history.caution)
        self.task, self.scene, self.p, self.m = task, scene, participant, mapping
        self.clearance_m = participant.traits.clearance_m * caution  # see next_caution
        self.hands, self.shift, self.rng, self.cfg = hands, shift, rng, cfg
        self.practice_s, self.plan_factor, self.attempt = practice_s, plan_factor, \
            history.attempt
        self.world: World = make_world(task, scene, cfg.world, physics, cfg.mujoco,
                                       np.random.default_rng(rng.integers(2**32)), cfg.fps,
                                       keep_frames=False)
        # the teleop loop's own control law (filter -> map -> safety -> gripper)
        self.control = ControlLaw(mapping, mapping.clamp, teleop.control())
        self.dt = 1.0 / cfg.fps
        self.frame = 0
        self.limit = int(cfg.time_limit_s * cfg.fps)
        self.closed_cmd = False
        self.hand_closed = False
        self.closure = 0.0
        self.jitter = np.zeros(3)
        self._a_jit = math.exp(-1.0 / 3.0)  # tracker jitter: OU with a 3-frame time constant
        self.atomic = self.corrections = self.misses = self.unintended = 0
        self.moves: list[dict[str, Any]] = []
        self.events: list[dict[str, Any]] = []
        self._log: dict[str, list[Any]] = {k: [] for k in LOG_COLUMNS}
        home = np.asarray(scene.home, dtype=np.float64)
        exact = Belief(mapping.raw, participant, 1.0, mapping.A)
        u0 = np.array([0.0, -0.15, 0.3]) * participant.comfort_m / 0.45
        u0 = participant.clamp(u0)
        self.u = exact.invert(home, u0, mapping.raw(u0[None])[0])
        self.robot = mapping.planning(self.u[None])[0]
        self.world.tcp = self.robot.copy()
        self._recent: deque[np.ndarray] = deque(maxlen=max(int(cfg.see_window_s * cfg.fps), 1))

    # ------------------------------------------------------------------ frames
    def _frames(self, U: np.ndarray, C: np.ndarray, P: np.ndarray) -> None:
        t = self.p.traits
        a = self._a_jit
        sj = t.jitter_m * math.sqrt(1 - a * a)
        noise = self.rng.standard_normal((len(U), 3)) * sj if sj > 0 else np.zeros((len(U), 3))
        sh = shift_at(self.shift, C)
        gain = servo_gain(self.dt, self.cfg.robot_tau_s)
        vmax = self.cfg.robot_max_speed * self.dt
        for i in range(len(U)):
            self.jitter = a * self.jitter + noise[i]
            u_meas = U[i] + sh[i] + self.jitter
            stamp = int(round(self.frame * 1e9 / self.cfg.fps))
            pi = float(P[i])
            step = self.control.step(u_meas, pi, stamp)
            u_f, target, closed = step.u_filt, step.target, step.closed
            if target is None:  # nothing commanded yet (arm never measured): the robot waits
                target = np.full(3, np.nan)
            else:
                self.robot = servo_step(self.robot, target, gain, vmax)
            if closed != self.closed_cmd:
                self.atomic += 1
                self.closed_cmd = closed
                if closed != self.hand_closed:
                    self.unintended += 1
                    self.events.append({"frame": self.frame, "kind": "unintended_gripper",
                                        "closed": closed})
            self.world.step(self.robot, closed)
            self._recent.append(self.world.tcp)
            if self.cfg.keep_log:
                lg = self._log
                lg["u"].append(U[i])
                lg["u_meas"].append(u_f)
                lg["target"].append(target)
                lg["tcp"].append(self.world.tcp)
                lg["gap"].append(self.world.gap)
                lg["closed"].append(closed)
                lg["p"].append(pi)
                lg["closure"].append(float(C[i]))
                lg["cubes"].append(np.array([c.pos for c in self.world.cubes.values()]))
            self.frame += 1
            if self.world.failure is not None or self.frame >= self.limit:
                self.u = U[i]
                self.closure = float(C[i])
                raise _Stop
        self.u = U[-1]
        self.closure = float(C[-1])

    def _idle(self, seconds: float) -> None:
        n = int(round(seconds * self.cfg.fps))
        if n <= 0:
            return
        self._frames(np.repeat(self.u[None], n, 0), np.full(n, self.closure),
                     self.hands.hold(self.hand_closed, n))

    def _settle(self, speed: float | None = None, max_s: float | None = None,
                look: bool = True) -> None:
        """Wait until the gripper slows below ``speed`` (default settle_speed) or ``max_s``
        (default settle_max_s) passes, then look at it for see_window_s."""
        speed = self.cfg.settle_speed if speed is None else speed
        max_s = self.cfg.settle_max_s if max_s is None else max_s
        prev = self.world.tcp.copy()
        for _ in range(max(int(max_s * self.cfg.fps / 3), 1)):
            self._idle(3 * self.dt)
            v = float(np.linalg.norm(self.world.tcp - prev)) / (3 * self.dt)
            prev = self.world.tcp.copy()
            if v < speed:
                break
        if look:
            self._idle(self.cfg.see_window_s)

    def _hand(self, close: bool) -> None:
        """Close or open the hand (a recorded transition), then wait for the fingers."""
        c, p = self.hands.transition(close)
        self.hand_closed = close
        self.events.append({"frame": self.frame, "kind": "close_hand" if close else "open_hand"})
        self._frames(np.repeat(self.u[None], len(c), 0), c, p)
        # wait for the command and the fingers (2F-85 full stroke ~0.85 s at 0.1 m/s)
        for _ in range(int(1.5 * self.cfg.fps / 3)):
            done = (self.world.gap <= self.scene.cube_size + 1e-6 if close
                    else self.world.gap >= STROKE_M - 1e-6)
            if done and self.closed_cmd == close:
                break
            self._idle(3 * self.dt)
        self._idle(self.p.traits.grip_check_s)

    def _see(self) -> np.ndarray:
        """Where the participant sees the gripper: its recent mean position, plus the error
        of judging it."""
        s = self.p.traits.perceive_m
        seen = np.mean(self._recent, axis=0) if self._recent else self.world.tcp
        return seen + (self.rng.normal(0.0, s, 3) if s > 0 else 0.0)

    # ------------------------------------------------------------------ movements
    def _belief(self) -> Belief:
        alpha = self.p.alpha(self.practice_s + self.frame * self.dt)
        return Belief(self.m.raw, self.p, alpha, self.m.A)

    def _move(self, robot_points: list[np.ndarray], tol: float, kind: str,
              target: np.ndarray) -> None:
        """One (sub-)movement through robot-space via points to ``target``.

        Leg by leg: each leg's hand endpoint is planned through the internal model from what
        the participant sees at its start (online visual guidance at the via points, where
        the movement slows down), and timed by Fitts' law on its robot-space length (the
        final leg into ``tol``, via points into ``via_tol``). One atomic movement in all.
        """
        start = self.frame
        tcp0 = self.world.tcp.copy()
        stretch = 0.0
        for i, r in enumerate(robot_points):
            last = i == len(robot_points) - 1
            if i > 0:  # the movement slows at the via point while the gripper catches up
                self._settle(self.cfg.via_speed, self.cfg.via_dwell_s, look=False)
            seen = self._see()
            u1 = self._belief().invert(np.asarray(r, dtype=np.float64), self.u, seen)
            pts = np.vstack([self.u, u1])
            st = float(self.p.stretch(pts).max())
            stretch = max(stretch, st)
            T = fitts_duration(float(np.linalg.norm(np.asarray(r) - seen)),
                               tol if last else self.cfg.via_tol, self.p, st)
            path = hand_path(pts, [T], self.p, self.rng, self.cfg.fps)
            self._frames(path, np.full(len(path), self.closure),
                         self.hands.hold(self.hand_closed, len(path)))
        self._settle()
        moved = float(np.linalg.norm(self.world.tcp - tcp0))
        if moved >= self.cfg.min_move_m or kind == "primary":
            self.atomic += 1
            if kind == "correction":
                self.corrections += 1
        self.moves.append({"kind": kind, "start": start, "end": self.frame,
                           "target": target.round(4).tolist(), "tol": tol,
                           "stretch": stretch, "moved_m": moved,
                           "error_m": float(np.linalg.norm(self.world.tcp - target))})

    def _go(self, waypoints: list[np.ndarray], target: np.ndarray,
            tol: tuple[float, float]) -> None:
        """Planned movement through robot-space waypoints to ``target``, then corrections."""
        t = self.p.traits
        txy, tz = tol[0] * t.tol_scale, tol[1] * t.tol_scale
        self._idle(t.plan_s * self.plan_factor)
        self._move(list(waypoints), txy, "primary", target)
        for _ in range(t.max_corrections):
            seen = self._see()
            e = target - seen
            if math.hypot(e[0], e[1]) <= txy and abs(e[2]) <= tz:
                return
            self._idle(t.react_s)
            if self.moves[-1]["moved_m"] < self.cfg.min_move_m:
                # blocked (the fingers rest on something): lift, then come down again
                rob = [target + [0.0, 0.0, self.cfg.approach_m], target]
            else:
                rob = [target]
            self._move(rob, txy, "correction", target)

    # ------------------------------------------------------------------ path planning
    def _clear_height(self, a: np.ndarray, b: np.ndarray) -> float:
        """TCP height that clears every obstacle near the straight line a -> b."""
        sc, w = self.scene, self.world
        s = sc.cube_size
        below = s if w.held is not None else FINGERTIP_BELOW_TCP_M  # TCP above its lowest part
        tops = [sc.table_z]
        seg = (b - a)[:2]
        L2 = float(seg @ seg)

        def near(xy: np.ndarray, r: float) -> bool:
            t = 0.0 if L2 < 1e-12 else float(np.clip((xy - a[:2]) @ seg / L2, 0.0, 1.0))
            return float(np.linalg.norm(a[:2] + t * seg - xy)) < r + 0.06

        for k, c in w.cubes.items():
            if k != w.held and near(c.pos[:2], s):
                tops.append(w.cube_top(k))
        if w.mode is not None and near(sc.platform_xy, sc.platform.footprint_radius):
            tops.append(sc.platform_top_z)
        return max(tops) + below + self.clearance_m

    def _path(self, target: np.ndarray) -> list[np.ndarray]:
        """Robot-space waypoints from the gripper to ``target``: up, over, down."""
        a = self.world.tcp.copy()
        z = max(self._clear_height(a, target), target[2] + self.cfg.approach_m)
        pts = []
        if a[2] < z - 0.01:
            pts.append(np.array([a[0], a[1], z]))
        pts.append(np.array([target[0], target[1], max(z, target[2])]))
        pts.append(target)
        return pts

    def _shift_robot(self, target: np.ndarray) -> np.ndarray:
        """Gripper displacement (3,) the hand's closing will cause near ``target``."""
        b = self._belief()
        u_t = b.invert(target, self.u, self.world.tcp)
        pts = np.vstack([u_t, u_t + self.shift[-1]])
        r = self.m.planning(pts)
        return r[1] - r[0]

    # ------------------------------------------------------------------ steps
    def _fetch(self, cube: str) -> bool:
        # The TCP is the pads' centre and the fingertips reach FINGERTIP_BELOW_TCP_M below
        # it, so the pads close around the cube alone while the TCP lies between
        # c - s/2 + F (fingertips on the cube's support) and c + F (pads over the cube's
        # upper half). On the table that is harmless; a cube standing on the platform or on
        # another cube the fingertips would drag, so there the participant aims at the
        # middle of that band and accepts at most its half-width in height: people shift
        # their aim away from what they must not hit by their own scatter (Trommershauser,
        # Maloney & Landy 2003).
        s = self.scene.cube_size
        on_table = self.world.cubes[cube].support == "table"
        raise_z = 0.0 if on_table else FINGERTIP_BELOW_TCP_M - s / 4
        tol = self.cfg.tol_grasp if on_table else (
            self.cfg.tol_grasp[0],
            min(self.cfg.tol_grasp[1], s / 4 / max(self.p.traits.tol_scale, 1e-9)))
        for _ in range(self.cfg.grab_tries):
            c = self.world.cubes[cube].pos.copy()
            aim = c - self.p.traits.shift_awareness * self._shift_robot(c)
            aim[2] = max(aim[2], c[2]) + raise_z
            if np.linalg.norm(self.world.tcp[:2] - c[:2]) > 0.02 or self.world.tcp[2] > c[2] + 0.03:
                self._go(self._path(aim), aim, tol)
            else:
                self._go([aim], aim, tol)
            self._hand(close=True)
            if self.world.held == cube:
                return True
            self.misses += 1
            self.events.append({"frame": self.frame, "kind": "grasp_miss", "cube": cube})
            self._hand(close=False)
        return False

    def _tol(self, place: str) -> tuple[float, float]:
        if place in self.scene.regions:
            return self.cfg.tol_region
        return {"hoop": self.cfg.tol_hoop, "platform": self.cfg.tol_platform}.get(
            place, self.cfg.tol_pile)

    def _put(self, cube: str, place: str) -> bool:
        target = place_point(self.scene, self.world, place, self.clearance_m)
        if self.world.held == cube:
            # they place the cube, wherever it sits between the pads (in physics it is held
            # where the pads closed on it; the rule world carries its centre at the TCP)
            target = target + (self.world.tcp - self.world.cubes[cube].pos)
            self._go(self._path(target), target, self._tol(place))
            if self.world.held == cube:
                self._hand(close=False)
        self._idle(self.p.traits.check_s)
        return on_place(self.world, cube, place)

    def run(self) -> AttemptResult:
        queue = list(self.task.plan)
        try:
            while queue:
                step = queue.pop(0)
                if step.kind == "fetch":
                    if not self._fetch(step.cube):
                        queue.insert(0, step)
                    continue
                if not self._put(step.cube, step.place):
                    queue[0:0] = [type(step)("fetch", step.cube), step]
                    self.events.append({"frame": self.frame, "kind": "recover",
                                        "cube": step.cube, "place": step.place})
        except _Stop:
            pass
        outcome, rule = judge(self.task, self.world)
        return AttemptResult(
            task=self.task.number, mapping=self.m.name, attempt=self.attempt, outcome=outcome,
            failure=rule, duration_s=round(self.frame * self.dt, 3), atomic=self.atomic,
            corrections=self.corrections, grasp_misses=self.misses,
            unintended_gripper_changes=self.unintended, moves=self.moves,
            events=sorted(self.events + [{"frame": e.frame, "kind": e.kind, **e.detail}
                                         for e in self.world.events],
                          key=lambda e: e["frame"]),
            log={k: np.asarray(v) for k, v in self._log.items()},
            cube_names=tuple(self.world.cubes), mode=self.task.mode)
