"""The task attempt's world in MuJoCo, behind the rule world's interface.

:class:`PhysicsWorld` is stepped once per frame (30 Hz) like
:class:`pipeline.simulate.rule_world.World`: ``step(target, close)`` with the commanded TCP
(robot base frame, m) and the gripper command, through the gripper-down IK to the joints'
position actuators; what the tasks ask (held cube, supports, failures, events) is read from
the physics state.

Method: docs/simulation.md, *Physics world*.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from pipeline.robot.kinematics import URDF_PATH, VP6242, default_robot
from pipeline.simulate.physics.config import MujocoConfig
from pipeline.simulate.physics.gripper_2f85 import HALF_STROKE, PADS
from pipeline.simulate.physics.mjcf import read_urdf, scene_xml
from pipeline.simulate.rule_world import (
    CUBE_OUTSIDE,
    PLATFORM_DISPLACED,
    STROKE_M,
    Cube,
    Event,
    WorldQueries,
)
from pipeline.simulate.scene import Scene
from study.errors import UserError

_GRIPPER_GEOMS = ("gripper_body", "pad_left", "pad_right", "link_left", "link_right")


@dataclass
class Frame:
    """Physics state of one frame for the rerun log: joints (6,) rad, finger q (2,) m,
    cube poses name -> (pos (3,), quat wxyz (4,)), platform pose or None."""

    q: np.ndarray
    fingers: np.ndarray
    cubes: dict[str, tuple[np.ndarray, np.ndarray]]
    platform: tuple[np.ndarray, np.ndarray] | None = None
    link_poses: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)


@lru_cache(maxsize=16)
def _model(xml: str) -> mujoco.MjModel:
    """Compiled models by MJCF text (compiling costs ~10 ms; attempts reuse them)."""
    return mujoco.MjModel.from_xml_string(xml)


class PhysicsWorld(WorldQueries):
    """MuJoCo world of one attempt (see the module docstring).

    mode: None, "platform" or "hoop"; cubes: name -> (centre (3,), support) as for the rule
    world; rng unused (the physics is deterministic), kept for the interface.
    """

    def __init__(self, scene: Scene, mode: str | None, cubes: dict[str, tuple[np.ndarray, str]],
                 cfg: MujocoConfig = MujocoConfig(), rng: np.random.Generator | None = None,
                 tcp: np.ndarray | None = None, fps: float = 30.0,
                 urdf: str | Path = URDF_PATH, keep_frames: bool = False) -> None:
        self.scene, self.mode, self.cfg, self.fps = scene, mode, cfg, fps
        self.rng = rng
        chain, _ = read_urdf(urdf)
        self.robot: VP6242 = default_robot() if Path(urdf) == URDF_PATH else VP6242(urdf)
        self._limits = [(float(lo), float(hi)) for lo, hi in self.robot.limits]
        self._vmax = np.array([cfg.joint_speed or j.velocity for j in chain]) / fps
        self._s = scene.cube_size
        self.cubes = {k: Cube(k, np.asarray(p, float).copy(), s) for k, (p, s) in cubes.items()}
        self.xml = scene_xml(scene, mode, {k: c.pos for k, c in self.cubes.items()}, cfg, urdf,
                             fps)
        self.m = _model(self.xml)
        self.d = mujoco.MjData(self.m)
        m = self.m
        self._arm_q = np.array([m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT,
                                                                  j.name)] for j in chain])
        self._arm_v = np.array([m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT,
                                                                 j.name)] for j in chain])
        jid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"finger_{s}")
               for s in ("left", "right")]
        self._fq = np.array([m.jnt_qposadr[i] for i in jid])
        self._tcp_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tcp")
        self._gid = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, i): i for i in range(m.ngeom)}
        self._geom_name = {i: n for n, i in self._gid.items()}
        self._pads = tuple(self._gid[p] for p in PADS)
        self._gripper = {self._gid[g] for g in _GRIPPER_GEOMS}
        self._cube_geom = {self._gid[k]: k for k in self.cubes}
        self._cube_body = {k: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, k) for k in self.cubes}
        self._cube_qadr = {k: m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, k)]
                           for k in self.cubes}
        self._cube_dof = {k: m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, k)]
                          for k in self.cubes}
        self._table = self._gid["table"]
        self._platform_geoms = {i for n, i in self._gid.items()
                                if mode is not None and n.startswith(f"{mode}_")}
        self._cap = self._gid.get(f"{mode}_cap", -1)
        self._pbody = (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "platform")
                       if mode is not None else -1)
        self._pqadr = (m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "platform")]
                       if mode is not None else -1)
        self._p0 = scene.platform_xy.copy()
        self._ctrl_q = np.zeros(6)
        self._finger_ctrl = 0.0
        self.held: str | None = None
        self.failure: str | None = None
        self.events: list[Event] = []
        self.frame = 0
        self.max_penetration = 0.0  # interface of the rule world (not used by physics)
        self._contacts: set[tuple[str, str]] = set()
        self._labels = [self._label(g) for g in range(m.ngeom)]
        self._ws_checked: dict[str, np.ndarray] = {}
        self._ik_last: tuple[np.ndarray, np.ndarray | None] | None = None
        self.keep_frames = keep_frames
        self.frames: list[Frame] = []
        self._check_start()
        self.tcp = np.asarray(scene.home if tcp is None else tcp, dtype=float)

    # ------------------------------------------------------------------ arm placement
    def _ik(self, p: np.ndarray) -> np.ndarray | None:
        """Gripper-down IK of one TCP position, yaw 0: :meth:`VP6242.down_ik` for a single
        point in scalar math (the vectorised version costs ~0.7 ms a call, most of a
        frame's budget); tested equal to it."""
        g, lim = self.robot.geometry, self._limits
        L1, L2, gam = g.upper, g.fore, g.fore_angle
        x, y, z = float(p[0]), float(p[1]), float(p[2])
        wz = z + g.wrist - g.shoulder_z
        rho0 = math.hypot(x, y)
        az = math.atan2(y, x)
        cos_e = (rho0 * rho0 + wz * wz - L1 * L1 - L2 * L2) / (2 * L1 * L2)
        if abs(cos_e) > 1.0:
            return None
        e0 = math.acos(cos_e)

        def wrap(a: float) -> float:
            return (a + math.pi) % (2 * math.pi) - math.pi

        for q1, rho in ((az, rho0), (wrap(az + math.pi), -rho0)):
            for e in (e0, -e0):
                q2 = wrap(math.atan2(rho, wz) - math.atan2(L2 * math.sin(e),
                                                           L1 + L2 * math.cos(e)))
                q3 = e + gam
                q = (q1, q2, q3, 0.0, wrap(math.pi - q2 - q3), wrap(q1))
                if all(lo <= v <= hi for v, (lo, hi) in zip(q, lim, strict=True)):
                    return np.array(q)
        return None

    @property
    def tcp(self) -> np.ndarray:
        """Gripper TCP (3,), robot base frame, m (from the simulated joints)."""
        return self.d.site_xpos[self._tcp_site].copy()

    @tcp.setter
    def tcp(self, p: np.ndarray) -> None:
        """Place the arm (joints and targets) at TCP ``p`` with the gripper down, at rest."""
        q = self._ik(p)
        if q is None:
            raise UserError(f"physics: the gripper cannot reach {np.round(p, 3).tolist()} "
                            "pointing down")
        self.d.qpos[self._arm_q] = q
        self.d.qvel[self._arm_v] = 0.0
        self._ctrl_q = q.copy()
        self.d.ctrl[:6] = q
        mujoco.mj_forward(self.m, self.d)

    def _check_start(self) -> None:
        """Refuse a start state whose objects interpenetrate, or a platform out of reach."""
        mujoco.mj_forward(self.m, self.d)
        for c in self.d.contact[: self.d.ncon]:
            if c.dist < -self.cfg.start_penetration_m:
                a, b = self._geom_name[c.geom1], self._geom_name[c.geom2]
                raise UserError(f"physics: {a} and {b} interpenetrate at the start "
                                f"({-c.dist * 1000:.1f} mm); expected a scene whose objects "
                                "only touch")
        if self.mode is not None:
            s, top = self._s, self.scene.platform_top_z
            xy = self.scene.platform_xy
            pts = [np.array([*xy, top + s / 2 + 0.02])]
            if self.mode == "platform":
                pts.append(np.array([*xy, top + s / 2]))
            for p in pts:
                if self._ik(p) is None:
                    raise UserError(f"physics: the gripper cannot reach the {self.mode} at "
                                    f"{np.round(p, 3).tolist()} pointing down")

    # ------------------------------------------------------------------ queries
    @property
    def gap(self) -> float:
        """Opening between the pads (m): 85 mm less both fingers' travel."""
        return float(STROKE_M - self.d.qpos[self._fq].sum())

    def joints(self) -> np.ndarray:
        """Simulated arm joints (6,) rad."""
        return self.d.qpos[self._arm_q].copy()

    def platform_pose(self) -> tuple[np.ndarray, np.ndarray] | None:
        if self.mode is None:
            return None
        a = self._pqadr
        return self.d.qpos[a:a + 3].copy(), self.d.qpos[a + 3:a + 7].copy()

    # ------------------------------------------------------------------ stepping
    def step(self, target: np.ndarray, close: bool) -> None:
        """Advance one frame towards TCP ``target`` (3,) with the gripper commanded
        closed (True) or open (False)."""
        if self.failure is not None:
            return
        target = np.asarray(target, dtype=float)
        last = self._ik_last
        if last is not None and float(np.max(np.abs(target - last[0]))) < 1e-5:
            q = last[1]  # the servo target barely moved (idle frames): same joints
        else:
            q = self._ik(target)
            self._ik_last = (target.copy(), q)
        if q is not None:  # an unreachable target keeps the last joint targets
            dq = q - self._ctrl_q
            # the joints' speed limits scale the whole step (not each joint on its own,
            # which would bend the gripper's path away from the commanded line)
            over = float(np.max(np.abs(dq) / self._vmax))
            self._ctrl_q = self._ctrl_q + (dq / over if over > 1.0 else dq)
        goal = HALF_STROKE if close else 0.0
        dv = self.cfg.finger_speed / 2 / self.fps
        self._finger_ctrl += float(np.clip(goal - self._finger_ctrl, -dv, dv))
        self.d.ctrl[:6] = self._ctrl_q
        self.d.ctrl[6] = self._finger_ctrl
        was_held = self.held
        mujoco.mj_step(self.m, self.d, nstep=self.cfg.substeps)
        self._update(close, was_held)
        if self.keep_frames:
            self.frames.append(self._snapshot())
        self.frame += 1

    def _snapshot(self) -> Frame:
        d = self.d
        cubes = {k: (d.xpos[b].copy(), d.xquat[b].copy()) for k, b in self._cube_body.items()}
        links = [(d.xpos[b].copy(), d.xquat[b].copy()) for b in range(1, 8)]
        return Frame(self.joints(), d.qpos[self._fq].copy(), cubes, self.platform_pose(), links)

    def _update(self, close: bool, was_held: str | None) -> None:
        d = self.d
        touching: dict[str, set[str]] = {k: set() for k in self.cubes}
        now: set[tuple[str, str]] = set()
        n = d.ncon
        if n:
            pairs = set(map(tuple, d.contact.geom[:n].tolist()))  # (ncon, 2) geom ids
            labels = self._labels
            for g1, g2 in pairs:
                n1, n2 = labels[g1], labels[g2]
                if g1 in self._cube_geom:
                    touching[self._cube_geom[g1]].add(n2)
                if g2 in self._cube_geom:
                    touching[self._cube_geom[g2]].add(n1)
                # table contacts are events only for the gripper (cubes land: "land")
                if (n1 != "table" and n2 != "table") or g1 in self._gripper \
                        or g2 in self._gripper:
                    now.add((n1, n2) if n1 <= n2 else (n2, n1))
        for pair in sorted(now - self._contacts):
            self.events.append(Event(self.frame, "contact", {"a": pair[0], "b": pair[1]}))
        self._contacts = now
        held = None
        for k, c in self.cubes.items():
            c.pos = d.xpos[self._cube_body[k]].copy()
            t = touching[k]
            if "gripper:pad_left" in t and "gripper:pad_right" in t:
                held = k
        for k, c in self.cubes.items():
            old = c.support
            c.support = self._support(k, touching[k], held)
            if old in ("gripper", "moving") and c.support not in ("gripper", "moving"):
                self.events.append(Event(self.frame, "land", {"cube": k, "on": c.support,
                                                              "at": c.pos.round(4).tolist()}))
        if held is not None and was_held is None:
            self.events.append(Event(self.frame, "grasp", {"cube": held}))
        elif held is None and was_held is not None:
            self.events.append(Event(self.frame, "release", {"cube": was_held}))
        gap = self.gap
        if close and held is None and gap < 0.005 <= self._last_gap:
            self.events.append(Event(self.frame, "close_empty",
                                     {"tcp": self.tcp.round(4).tolist()}))
        self._last_gap = gap
        self.held = held
        self._check_failures()

    _last_gap = STROKE_M

    def _label(self, g: int) -> str:
        if g in self._gripper:
            return f"gripper:{self._geom_name[g]}"
        if g in self._cube_geom:
            return self._cube_geom[g]
        if g in self._platform_geoms:
            return "cap" if g == self._cap else (self.mode or "platform")
        if g == self._table:
            return "table"
        return self._geom_name.get(g, str(g))

    def _cube_speed(self, k: str) -> float:
        a = self._cube_dof[k]
        v = self.d.qvel[a:a + 3]
        return math.sqrt(float(v @ v))

    def _support(self, k: str, touching: set[str], held: str | None) -> str:
        if k == held:
            return "gripper"
        if self._cube_speed(k) > self.cfg.rest_speed:
            return "moving"
        c, s, sc = self.cubes[k], self._s, self.scene
        if self.mode == "hoop":
            pf = sc.platform
            rho = float(np.hypot(*(c.pos[:2] - self._platform_xy())))
            z_rel = c.pos[2] - sc.table_z
            inner = float(pf.radius_at(z_rel, "hoop")) - pf.wall
            if rho < inner and c.pos[2] - s / 2 < sc.platform_top_z:
                return "hoop"
        for o in touching:
            if o in self.cubes:
                oc = self.cubes[o].pos
                if c.pos[2] > oc[2] + 0.8 * s and np.all(np.abs(c.pos[:2] - oc[:2]) < s / 2):
                    return f"cube:{o}"
        if self.mode == "platform" and "cap" in touching and c.pos[2] > sc.platform_top_z:
            return "platform"
        if "table" in touching:
            return "table"
        return "moving"  # resting on nothing it can be judged on (e.g. against a wall)

    def _platform_xy(self) -> np.ndarray:
        pose = self.platform_pose()
        return pose[0][:2] if pose is not None else self._p0

    def _check_failures(self) -> None:
        cfg, sc = self.cfg, self.scene
        pose = self.platform_pose()
        if pose is not None:
            pos, quat = pose
            moved = float(np.hypot(*(pos[:2] - self._p0)))
            # tilt: angle of the body's z axis from the vertical
            w, x, y, _z = quat
            cos_t = 1 - 2 * (x * x + y * y)
            tilt = math.degrees(math.acos(max(-1.0, min(1.0, cos_t))))
            if moved > cfg.displace_m or tilt > cfg.topple_deg:
                self._fail(PLATFORM_DISPLACED, {"moved_m": round(moved, 4),
                                                "tilt_deg": round(tilt, 1)})
                return
        for k, c in self.cubes.items():
            fallen = c.pos[2] < sc.table_z
            if c.support in ("moving", "gripper") and not fallen:
                continue
            prev = self._ws_checked.get(k)
            if not fallen and prev is not None and float(np.max(np.abs(prev - c.pos))) < 1e-4:
                continue  # at rest where it was already found inside
            self._ws_checked[k] = c.pos.copy()
            if fallen or not sc.inside_workspace(c.pos[:2])[0]:
                self._fail(CUBE_OUTSIDE, {"cube": k, "at": c.pos.round(4).tolist()})
                return

    def _fail(self, rule: str, detail: dict[str, Any]) -> None:
        if self.failure is None:
            self.failure = rule
            self.events.append(Event(self.frame, "failure", {"rule": rule, **detail}))
