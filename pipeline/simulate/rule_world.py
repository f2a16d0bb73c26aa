"""The physical state of one task attempt: cubes, platform or hoop, and the gripper.

:class:`World` is stepped once per frame (30 Hz) with the robot's TCP (the point between the
finger pads, robot base frame, metres) and the commanded gripper state, and applies coarse
geometric rules (supports, grasp, drops, failures; :class:`PhysicsConfig`); it reports
:class:`Event` records and the queries of :class:`WorldQueries`.

Method: docs/simulation.md, *Tasks and rules*.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Annotated, Final

import numpy as np
from annotated_types import Interval

from pipeline.simulate.scene import Scene

# Robotiq 2F-85 (datasheet): 85 mm stroke, 20-150 mm/s finger speed, 22 mm wide pads.
STROKE_M: Final[float] = 0.085
PAD_WIDTH_M: Final[float] = 0.022
PAD_HALF_HEIGHT_M: Final[float] = 0.019  # pads ~38 mm long along the tool axis
FINGER_THICKNESS_M: Final[float] = 0.012
FINGERTIP_BELOW_TCP_M: Final[float] = 0.02  # the finger tips reach 2 cm below the TCP
PAD_TOP_ABOVE_TCP_M: Final[float] = 0.02  # pads, then the finger links, then the body
LINK_TOP_ABOVE_TCP_M: Final[float] = 0.06
LINK_SPREAD_M: Final[float] = 0.02  # links reach this far outside the pads (148 mm open)
BODY_HALF_XY_M: Final[tuple[float, float]] = (0.045, 0.03)  # wide along the closing axis
BODY_TOP_ABOVE_TCP_M: Final[float] = 0.15  # the flange (URDF tool offset 0.150 m)
EDGE_SLIP_M: Final[float] = 0.003  # a finger this close to a cube's edge slides off it

CUBE_OUTSIDE: Final[str] = "cube_outside_workspace"
PLATFORM_DISPLACED: Final[str] = "platform_displaced"
NOT_ON_TARGET: Final[str] = "cube_not_on_target"
FAILURES: Final[tuple[str, ...]] = (CUBE_OUTSIDE, PLATFORM_DISPLACED, NOT_ON_TARGET)


# ranges of the settings, checked when read from a profile (pipeline.profiles)
Metres = Annotated[float, Interval(ge=0.0, le=1.0)]
Speed = Annotated[float, Interval(gt=0.0, le=10.0)]  # m/s
Scatter = Annotated[float, Interval(ge=0.0, le=10.0)]
Rate = Annotated[float, Interval(ge=1.0, le=240.0)]  # frames per second


@dataclass(frozen=True)
class PhysicsConfig:
    """Contact and gripper constants of the scene model."""

    finger_speed: Speed = 0.10  # m/s, within the 2F-85's 20-150 mm/s
    grasp_tol_y: Metres = 0.015  # m: pads off the cube's centre along the pad width (y)
    grasp_tol_z: Metres = 0.02  # m: pads above or below the cube's centre
    release_slack: Metres = 0.004  # m of opening beyond the cube width that lets it go
    displace_depth: Metres = 0.004  # m pushed into the platform/hoop that displaces it
    drop_scatter: Scatter = 0.08  # m of landing scatter per m of drop height (std)
    bounce_m: Metres = 0.03  # m: largest extra distance a cube bouncing off lands away
    fps: Rate = 30.0  # frames per second of the simulation


@dataclass
class Cube:
    """A 5 cm cube: centre (3,) metres and what it rests on ("table", "cube:<name>",
    "platform", "hoop", "gripper")."""

    name: str
    pos: np.ndarray
    support: str = "table"


@dataclass
class Event:
    frame: int
    kind: str  # grasp, slip, close_empty, release, land, failure
    detail: dict = field(default_factory=dict)


def _box_radial(cx: float, cy: float, hx: float, hy: float, ax: float,
                ay: float) -> tuple[float, float]:
    """(rho, e): distance of a box centre from the axis (ax, ay), box extent along it."""
    dx, dy = cx - ax, cy - ay
    rho = math.hypot(dx, dy)
    if rho < 1e-12:
        return 0.0, max(hx, hy)
    return rho, hx * abs(dx) / rho + hy * abs(dy) / rho


class WorldQueries:
    """What the task judge asks of a world (rules or physics): needs ``gap`` (m), ``_s`` (the
    cube side, m), ``cubes`` (name -> :class:`Cube`) and ``scene``."""

    gap: float
    _s: float
    cubes: dict[str, Cube]
    scene: Scene

    @property
    def closed(self) -> bool:
        """Whether the gripper looks closed (fingers at or inside a cube's width)."""
        return self.gap <= self._s + 1e-6

    def cube_top(self, name: str) -> float:
        return float(self.cubes[name].pos[2] + self._s / 2)

    def supported_by(self, name: str) -> list[str]:
        return [k for k, c in self.cubes.items() if c.support == f"cube:{name}"]

    def in_region(self, name: str, region: str) -> bool:
        c = self.cubes[name]
        return c.support == "table" and bool(self.scene.regions[region].contains_xy(
            c.pos[:2])[0])


class World(WorldQueries):
    """Cubes, platform/hoop and gripper of one attempt (see the module docstring).

    mode: None (no platform on the table), "platform" (upright) or "hoop" (upside down);
    cubes: name -> (centre (3,), support); rng: landing scatter.
    """

    def __init__(self, scene: Scene, mode: str | None, cubes: dict[str, tuple[np.ndarray, str]],
                 cfg: PhysicsConfig = PhysicsConfig(), rng: np.random.Generator | None = None,
                 tcp: np.ndarray | None = None) -> None:
        self.scene = scene
        self.mode = mode
        self.cfg = cfg
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.cubes = {k: Cube(k, np.asarray(p, dtype=np.float64).copy(), s)
                      for k, (p, s) in cubes.items()}
        self.tcp = np.asarray(scene.home if tcp is None else tcp, dtype=np.float64).copy()
        self.gap = STROKE_M
        self._opened = STROKE_M  # widest gap since the fingers last started closing
        self.held: str | None = None
        self.offset = np.zeros(3)
        self.failure: str | None = None
        self.events: list[Event] = []
        self.frame = 0
        self.max_penetration = 0.0  # deepest push into the platform/hoop so far, m
        s = scene.cube_size
        self._s = s
        self._ax, self._ay = (float(v) for v in scene.platform_xy)
        self._top = scene.platform_top_z

    # ------------------------------------------------------------------ supports
    def _fingers_over(self, x: float, y: float, cx: float, cy: float, half: float) -> bool:
        """Whether a finger's footprint overlaps a square of half side ``half`` at (cx, cy)."""
        if abs(cy - y) >= half + PAD_WIDTH_M / 2:
            return False
        for sgn in (-1.0, 1.0):  # the fingers close along robot x
            a = x + sgn * self.gap / 2
            b = a + sgn * FINGER_THICKNESS_M
            lo, hi = min(a, b), max(a, b)
            if lo < cx + half - EDGE_SLIP_M and hi > cx - half + EDGE_SLIP_M:
                return True
        return False

    def floor(self, x: float, y: float, z_prev: float) -> float:
        """Lowest TCP height at (x, y): what lies under the fingers or the carried cube.

        Only supports the gripper comes down on count (their top at or below where the
        gripper's bottom was, ``z_prev`` the previous TCP height); running into one from
        the side is a collision, not a support.
        """
        s, sc = self._s, self.scene
        floor = sc.table_z + FINGERTIP_BELOW_TCP_M
        if self.held is not None:  # the carried cube's bottom rests on what is below it
            cx, cy = x + self.offset[0], y + self.offset[1]
            lift = s / 2 - self.offset[2]  # TCP above the carried cube's bottom
            was = z_prev - lift + 1e-3
            floor = max(floor, sc.table_z + lift)
            for k, c in self.cubes.items():
                top = self.cube_top(k)
                if k != self.held and top <= was and abs(c.pos[0] - cx) < s \
                        and abs(c.pos[1] - cy) < s:
                    floor = max(floor, top + lift)
            if self.mode == "platform" and self._top <= was and math.hypot(
                    cx - self._ax, cy - self._ay) < sc.platform.top_diameter / 2 + s / 2:
                floor = max(floor, self._top + lift)
            return floor
        was = z_prev - FINGERTIP_BELOW_TCP_M + 1e-3
        for k, c in self.cubes.items():  # a finger coming down on a cube's top
            top = self.cube_top(k)
            if top <= was and self._fingers_over(x, y, float(c.pos[0]), float(c.pos[1]), s / 2):
                floor = max(floor, top + FINGERTIP_BELOW_TCP_M)
        if self.mode == "platform" and self._top <= was:
            rho, e = _box_radial(x, y, self.gap / 2 + FINGER_THICKNESS_M, PAD_WIDTH_M / 2,
                                 self._ax, self._ay)
            if rho - e < sc.platform.top_diameter / 2:
                floor = max(floor, self._top + FINGERTIP_BELOW_TCP_M)
        return floor

    # ------------------------------------------------------------------ stepping
    def step(self, target: np.ndarray, close: bool) -> None:
        """Advance one frame: the robot at ``target`` (3,) (clamped by supports), the gripper
        commanded closed (True) or open (False)."""
        if self.failure is not None:
            return
        x, y, z = float(target[0]), float(target[1]), float(target[2])
        z = max(z, self.floor(x, y, float(self.tcp[2])))
        self.tcp = np.array([x, y, z])
        dt = 1.0 / self.cfg.fps
        before = self.gap
        goal = 0.0 if close else STROKE_M
        step = self.cfg.finger_speed * dt
        gap = min(before + step, goal) if goal > before else max(before - step, goal)
        if self.held is not None and close:
            gap = max(gap, self._s)  # the cube stops the fingers
        self.gap = gap
        self._opened = gap if gap >= before else max(self._opened, before)
        if self.held is None and before > self._s >= gap - 1e-12 and close:
            self._try_grasp(self._opened)
        elif self.held is not None and gap > self._s + self.cfg.release_slack:
            self._release()
        if self.held is not None:
            self.cubes[self.held].pos = self.tcp + self.offset
        self._check_platform()
        self.frame += 1

    def _try_grasp(self, open_gap: float) -> None:
        s, cfg = self._s, self.cfg
        best, best_d = None, math.inf
        for k, c in self.cubes.items():
            if self.supported_by(k):
                continue  # a cube with another on top cannot be lifted out from under it
            d = c.pos - self.tcp
            if abs(d[0]) <= (open_gap - s) / 2 + 1e-9 and abs(d[1]) < s / 2 + PAD_WIDTH_M / 2 \
                    and abs(d[2]) < s / 2 + PAD_HALF_HEIGHT_M:
                dist = float(np.linalg.norm(d))
                if dist < best_d:
                    best, best_d = k, dist
        if best is None:
            self.events.append(Event(self.frame, "close_empty", {"tcp": self.tcp.tolist()}))
            return
        c = self.cubes[best]
        d = c.pos - self.tcp
        if abs(d[1]) <= cfg.grasp_tol_y and abs(d[2]) <= cfg.grasp_tol_z:
            self._leave(best)
            self.held = best
            self.offset = np.array([0.0, d[1], d[2]])  # the fingers centre it along x
            c.support = "gripper"
            c.pos = self.tcp + self.offset
            self.gap = s
            self.events.append(Event(self.frame, "grasp", {"cube": best,
                                                           "offset": d.round(4).tolist()}))
            return
        # partial contact: the closing fingers push the cube under the TCP and it slips out
        self._leave(best)
        c.pos = np.array([self.tcp[0], c.pos[1], c.pos[2]])
        support = c.support
        c.support = "moving"
        self.events.append(Event(self.frame, "slip", {"cube": best,
                                                      "offset": d.round(4).tolist()}))
        self._land(best, c.pos, from_support=support)

    def _leave(self, name: str) -> None:
        """Cubes resting on ``name`` fall when it moves."""
        for k in self.supported_by(name):
            c = self.cubes[k]
            c.support = "moving"
            self._land(k, c.pos.copy())

    def _release(self) -> None:
        name = self.held
        assert name is not None
        self.held = None
        c = self.cubes[name]
        c.support = "moving"
        self.events.append(Event(self.frame, "release", {"cube": name,
                                                         "at": c.pos.round(4).tolist()}))
        self._land(name, c.pos.copy())

    # ------------------------------------------------------------------ drops
    def _land(self, name: str, at: np.ndarray, from_support: str | None = None) -> None:
        s, sc, cfg = self._s, self.scene, self.cfg
        x, y, zc = float(at[0]), float(at[1]), float(at[2])
        bottom = zc - s / 2
        c = self.cubes[name]
        if self.mode == "hoop":
            rho, e = _box_radial(x, y, s / 2, s / 2, self._ax, self._ay)
            rim = sc.platform.bottom_diameter / 2 - sc.platform.wall
            if bottom >= self._top - 0.005 or (rho + e < rim and bottom > sc.table_z):
                if rho + e <= rim:  # clears the rim: falls in and slides to the narrow bottom
                    inner = sc.platform.top_diameter / 2 - sc.platform.wall
                    k = min(1.0, max(inner - e, 0.0) / rho) if rho > 1e-9 else 1.0
                    c.pos = np.array([self._ax + (x - self._ax) * k,
                                      self._ay + (y - self._ay) * k,
                                      sc.table_z + sc.platform.wall + s / 2])
                    return self._settle(name, "hoop")
                if rho - e < sc.platform.bottom_diameter / 2:  # lands on the rim
                    if rho < rim:  # centre of mass inside: tips in
                        c.pos = np.array([self._ax, self._ay,
                                          sc.table_z + sc.platform.wall + s / 2])
                        return self._settle(name, "hoop")
                    return self._bounce(name, rho, x, y, sc.platform.bottom_diameter / 2 + e)
        if self.mode == "platform":
            rho, e = _box_radial(x, y, s / 2, s / 2, self._ax, self._ay)
            r_top = sc.platform.top_diameter / 2
            if bottom >= self._top - 0.005 and rho - e < r_top:
                if rho <= r_top:  # centre of mass over the top: stands on the platform
                    c.pos = np.array([x, y, self._top + s / 2])
                    return self._settle(name, "platform")
                return self._bounce(name, rho, x, y, sc.platform.bottom_diameter / 2 + e)
        best: tuple[float, str] | None = None  # the highest cube top below this cube
        for k, o in self.cubes.items():
            if k == name or o.support in ("gripper", "moving"):
                continue
            dx, dy = x - o.pos[0], y - o.pos[1]
            top = self.cube_top(k)
            if abs(dx) < s and abs(dy) < s and bottom >= top - 0.005:
                if best is None or top > best[0]:
                    best = (top, k)
        if best is not None:
            top, k = best
            o = self.cubes[k]
            dx, dy = x - o.pos[0], y - o.pos[1]
            if abs(dx) <= s / 2 and abs(dy) <= s / 2:
                c.pos = np.array([x, y, top + s / 2])
                return self._settle(name, f"cube:{k}")
            # topples off the side its centre of mass hangs over
            d = np.array([dx, dy]) / max(math.hypot(dx, dy), 1e-9)
            far = s + self.rng.uniform(0.0, cfg.bounce_m)
            p = o.pos[:2] + d * far
            c.pos = np.array([p[0], p[1], sc.cube_z])
            self.events.append(Event(self.frame, "topple", {"cube": name, "off": k}))
            return self._settle(name, "table")
        h = max(bottom - sc.table_z, 0.0)
        jitter = self.rng.normal(0.0, cfg.drop_scatter * h, 2) if h > 0 else np.zeros(2)
        c.pos = np.array([x + jitter[0], y + jitter[1], sc.cube_z])
        self._settle(name, "table")

    def _bounce(self, name: str, rho: float, x: float, y: float, r_out: float) -> None:
        d = (np.array([x - self._ax, y - self._ay]) / rho if rho > 1e-9
             else np.array([1.0, 0.0]))
        p = np.array([self._ax, self._ay]) + d * (r_out + self.rng.uniform(0.0, self.cfg.bounce_m))
        self.cubes[name].pos = np.array([p[0], p[1], self.scene.cube_z])
        self.events.append(Event(self.frame, "bounce", {"cube": name}))
        self._settle(name, "table")

    def _settle(self, name: str, support: str) -> None:
        c = self.cubes[name]
        c.support = support
        self.events.append(Event(self.frame, "land", {"cube": name, "on": support,
                                                      "at": c.pos.round(4).tolist()}))
        if not self.scene.inside_workspace(c.pos[:2])[0]:
            self._fail(CUBE_OUTSIDE, {"cube": name, "at": c.pos.round(4).tolist()})

    # ------------------------------------------------------------------ platform contact
    def _boxes(self) -> list[tuple[float, float, float, float, float, float]]:
        """(cx, cy, hx, hy, z_lo, z_hi) of the pads, finger links, gripper body and held cube."""
        x, y, z = (float(v) for v in self.tcp)
        out = [(x, y, self.gap / 2 + FINGER_THICKNESS_M, PAD_WIDTH_M / 2,
                z - FINGERTIP_BELOW_TCP_M, z + PAD_TOP_ABOVE_TCP_M),
               (x, y, self.gap / 2 + FINGER_THICKNESS_M + LINK_SPREAD_M, PAD_WIDTH_M / 2,
                z + PAD_TOP_ABOVE_TCP_M, z + LINK_TOP_ABOVE_TCP_M),
               (x, y, *BODY_HALF_XY_M, z + LINK_TOP_ABOVE_TCP_M, z + BODY_TOP_ABOVE_TCP_M)]
        if self.held is not None:
            c = self.cubes[self.held].pos
            h = self._s / 2
            out.append((float(c[0]), float(c[1]), h, h, float(c[2]) - h, float(c[2]) + h))
        return out

    def penetration(self) -> float:
        """How deep (m) the gripper and its cube push into the platform/hoop now (0: none)."""
        if self.mode is None:
            return 0.0
        pf, t0 = self.scene.platform, self.scene.table_z
        depth = 0.0
        for cx, cy, hx, hy, zl, zh in self._boxes():
            lo, hi = max(zl, t0), min(zh, self._top)
            if hi <= lo:
                continue
            rho, e = _box_radial(cx, cy, hx, hy, self._ax, self._ay)
            if self.mode == "platform":  # a solid cone, wider at the bottom
                r = float(pf.radius_at(lo - t0, "platform"))
                depth = max(depth, r - (rho - e))
            else:  # a hollow cone open at the top: contact with its wall only
                r_lo = float(pf.radius_at(lo - t0, "hoop"))
                r_hi = float(pf.radius_at(hi - t0, "hoop"))
                inner = min(r_lo, r_hi) - pf.wall
                outer = max(r_lo, r_hi)
                d = min(rho + e - inner, outer - (rho - e))
                depth = max(depth, d)
        return depth

    def _check_platform(self) -> None:
        d = self.penetration()
        self.max_penetration = max(self.max_penetration, d)
        if d > self.cfg.displace_depth:
            self._fail(PLATFORM_DISPLACED, {"depth_m": round(d, 4),
                                            "tcp": self.tcp.round(4).tolist()})

    def _fail(self, rule: str, detail: dict) -> None:
        if self.failure is None:
            self.failure = rule
            self.events.append(Event(self.frame, "failure", {"rule": rule, **detail}))
