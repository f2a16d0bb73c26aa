"""MJCF of the task scene, built from the project's URDF and scene (an XML string).

The arm's kinematic tree (joint origins, axes, limits) is read from ``vp6242.urdf``; the URDF
has no geometry or inertia, so each link gets a capsule from its joint to the next one with
a stated mass (approximations of a 4 kg class arm; the arm's geoms are visual only and
do not collide, the gripper, cubes, platform and table do). Each joint has a position
actuator (gravity compensated bodies, armature and damping of a geared servo).

The platform is a truncated cone (paper §7.2: 10 cm open bottom, 7.5 cm closed top, 12 cm
high): upright on its large end (task 5) a solid convex frustum under a cap disc, upside
down the hoop (task 3), hollow: ``wall_segments`` boxes around its wall and a disc closing
the small end. It and the cubes are free bodies on the table.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.robot.kinematics import JOINT_NAMES, URDF_PATH
from pipeline.simulate.physics.config import MujocoConfig
from pipeline.simulate.physics.gripper_2f85 import gripper_xml
from pipeline.simulate.scene import Scene
from study.errors import UserError

#: approximate link masses (kg) and capsule radii (m), link1..link6
LINK_MASS: tuple[float, ...] = (1.6, 1.3, 0.8, 0.6, 0.3, 0.1)
#: table, cubes and platform touch each other and the gripper (see gripper_2f85.COLLIDE)
SCENE = 'contype="1" conaffinity="3"'
LINK_RADIUS: tuple[float, ...] = (0.06, 0.045, 0.04, 0.035, 0.03, 0.03)


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    kind: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float
    upper: float
    velocity: float


def _floats(text: str | None, n: int, where: str) -> tuple[float, ...]:
    try:
        v = tuple(float(t) for t in (text or "").split())
    except ValueError:
        v = ()
    if len(v) != n or not all(math.isfinite(x) for x in v):
        raise UserError(f"{where}: expected {n} numbers, got {text!r}")
    return v


def read_urdf(path: str | Path = URDF_PATH) -> tuple[list[UrdfJoint], float]:
    """The arm's revolute joints in chain order and the flange-to-TCP length (m).

    A URDF that cannot be parsed, lacks one of joint1..joint6 as a revolute joint of a
    serial chain, or has a non-zero rpy (the scene builder assumes rpy 0, as the IK) is a
    :class:`UserError`.
    """
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise UserError(f"{path}: not a readable URDF ({exc})") from None
    joints: dict[str, UrdfJoint] = {}
    for j in root.iter("joint"):
        name = j.get("name", "")
        where = f"{path}: joint {name!r}"
        origin = j.find("origin")
        xyz = _floats(origin.get("xyz", "0 0 0") if origin is not None else "0 0 0", 3, where)
        rpy = _floats(origin.get("rpy", "0 0 0") if origin is not None else "0 0 0", 3, where)
        if any(rpy):
            raise UserError(f"{where}: non-zero rpy {rpy}; the scene assumes rpy 0")
        ax = j.find("axis")
        axis = _floats(ax.get("xyz") if ax is not None else "1 0 0", 3, where)
        lim = j.find("limit")
        lo = float(lim.get("lower", "nan")) if lim is not None else math.nan
        hi = float(lim.get("upper", "nan")) if lim is not None else math.nan
        vel = float(lim.get("velocity", "nan")) if lim is not None else math.nan
        parent, child = j.find("parent"), j.find("child")
        joints[name] = UrdfJoint(name, j.get("type", ""), parent.get("link", "") if parent
                                 is not None else "", child.get("link", "") if child
                                 is not None else "", xyz, axis, lo, hi, vel)  # type: ignore[arg-type]
    missing = [n for n in JOINT_NAMES if n not in joints or joints[n].kind != "revolute"]
    if missing:
        raise UserError(f"{path}: no revolute joint(s) {', '.join(missing)}; expected the "
                        f"VP6242's {', '.join(JOINT_NAMES)}")
    chain = [joints[n] for n in JOINT_NAMES]
    for a, b in zip(chain, chain[1:], strict=False):
        if a.child != b.parent:
            raise UserError(f"{path}: {b.name} does not follow {a.name} (parent "
                            f"{b.parent!r}, expected {a.child!r})")
    for j in chain:
        if not (math.isfinite(j.lower) and math.isfinite(j.upper) and j.lower < j.upper):
            raise UserError(f"{path}: joint {j.name!r} has no usable limits")
    # fixed joints after joint6 (flange, gripper) add up to the TCP offset along the tool
    tail, link = 0.0, chain[-1].child
    fixed = {j.parent: j for j in joints.values() if j.kind == "fixed"}
    while link in fixed:
        tail += fixed[link].xyz[2]
        link = fixed[link].child
    return chain, tail


def _v(x: tuple[float, ...] | np.ndarray) -> str:
    return " ".join(f"{float(t):.6g}" for t in x)


def _arm_xml(chain: list[UrdfJoint], tail: float, cfg: MujocoConfig) -> tuple[str, str]:
    body, act, _ = gripper_xml(tail, cfg)
    inner = body
    for i in range(len(chain) - 1, -1, -1):
        j = chain[i]
        nxt = chain[i + 1].xyz if i + 1 < len(chain) else (0.0, 0.0, 0.05)
        inner = f"""
  <body name="link{i + 1}" pos="{_v(j.xyz)}" gravcomp="1">
    <joint name="{j.name}" axis="{_v(j.axis)}" range="{j.lower} {j.upper}"
           damping="{cfg.arm_damping}" armature="{cfg.arm_armature}"/>
    <geom name="link{i + 1}_geom" type="capsule" fromto="0 0 0 {_v(nxt)}"
          size="{LINK_RADIUS[i]}" mass="{LINK_MASS[i]}" contype="0" conaffinity="0"
          group="1" rgba="0.85 0.85 0.9 1"/>{inner}
  </body>"""
    acts = "".join(f'<position name="{j.name}" joint="{j.name}" kp="{cfg.arm_kp}" '
                   f'ctrlrange="{j.lower} {j.upper}" '
                   f'forcerange="{-cfg.arm_torque} {cfg.arm_torque}"/>' for j in chain)
    inner = inner.replace('<body name="gripper"', '<body name="gripper" gravcomp="1"', 1)
    return inner, acts + act


def _platform_xml(scene: Scene, mode: str, cfg: MujocoConfig) -> tuple[str, str]:
    """(body, asset) MJCF of the platform (mode "platform") or hoop (mode "hoop") on region D.

    Upright, nothing can reach the platform's inside (its open end stands on the table), so
    it collides as a solid: a convex frustum mesh up to the cap and the cap's disc on it. A
    wall of thin boxes let a cube's corner, pressed over the cap's edge by a pad, sink past
    a box's 2 mm half-thickness within a step; the contact normal then flipped and threw the
    platform centimetres in one frame. The hoop's inside is where cubes go, so it keeps its
    wall of ``wall_segments`` boxes.
    """
    pf = scene.platform
    r_lo, r_hi = pf.bottom_diameter / 2, pf.top_diameter / 2
    h, w, n = pf.height, pf.wall, cfg.wall_segments
    common = f'friction="{cfg.friction_cube} 0.005 0.0001" rgba="0.8 0.2 0.2 0.9" mass="0" {SCENE}'
    geoms, asset = [], ""
    if mode == "platform":
        # the frustum ends under the cap with the cap's radius, so the top the cubes stand
        # on is the cap's flat disc alone
        z_top, m = h - w, 2 * n
        verts = [(r * math.cos(2 * math.pi * k / m), r * math.sin(2 * math.pi * k / m), z)
                 for r, z in ((r_lo, 0.0), (r_hi, z_top)) for k in range(m)]
        asset = (f'<mesh name="{mode}_frustum" '
                 f'vertex="{" ".join(_v(v) for v in verts)}"/>')
        geoms.append(f'<geom name="{mode}_wall" type="mesh" mesh="{mode}_frustum" {common}/>')
    else:
        r_lo, r_hi = r_hi, r_lo
        slant = math.hypot(h, r_hi - r_lo)
        for k in range(n):
            th = 2 * math.pi * k / n
            r_mid = (r_lo + r_hi) / 2 - w / 2
            s = np.array([math.cos(th) * (r_hi - r_lo), math.sin(th) * (r_hi - r_lo), h]
                         ) / slant
            t = np.array([-math.sin(th), math.cos(th), 0.0])
            nrm = np.cross(t, s)
            half_w = math.pi * ((r_lo + r_hi) / 2) / n * 1.08  # segments overlap a little
            pos = (r_mid * math.cos(th), r_mid * math.sin(th), h / 2)
            geoms.append(f'<geom name="{mode}_wall{k}" type="box" size="{w / 2} {half_w:.5f} '
                         f'{slant / 2:.5f}" pos="{_v(pos)}" xyaxes="{_v(nrm)} {_v(t)}" '
                         f'{common}/>')
    z_cap = h - w / 2 if mode == "platform" else w / 2
    r_cap = pf.top_diameter / 2 - (w if mode == "hoop" else 0.0)
    geoms.append(f'<geom name="{mode}_cap" type="cylinder" size="{r_cap} {w / 2}" '
                 f'pos="0 0 {z_cap}" {common}/>')
    x, y = (float(v) for v in scene.platform_xy)
    body = f"""
  <body name="platform" pos="{x} {y} {scene.table_z}">
    <freejoint name="platform"/>
    <inertial pos="0 0 {h / 2 if mode == 'hoop' else h * 0.6}" mass="{cfg.platform_mass}"
              diaginertia="{_v(np.array([0.003, 0.003, 0.002]) * cfg.platform_mass)}"/>
    {''.join(geoms)}
  </body>"""
    return body, asset


def scene_xml(scene: Scene, mode: str | None, cubes: dict[str, np.ndarray],
              cfg: MujocoConfig = MujocoConfig(), urdf: str | Path = URDF_PATH,
              fps: float = 30.0) -> str:
    """The MJCF string of one task's scene: arm, gripper, table, cubes (name -> centre (3,))
    and, with ``mode`` "platform" or "hoop", the platform."""
    chain, tail = read_urdf(urdf)
    arm, acts = _arm_xml(chain, tail, cfg)
    _, _, eq = gripper_xml(tail, cfg)
    s = scene.cube_size
    cube_xml = "".join(f"""
  <body name="{k}" pos="{_v(p)}">
    <freejoint name="{k}"/>
    <geom name="{k}" type="box" size="{s / 2} {s / 2} {s / 2}" mass="{cfg.cube_mass}"
          friction="{cfg.friction_cube} 0.005 0.0001" condim="4" {SCENE} rgba="0.2 0.4 0.9 1"/>
  </body>""" for k, p in cubes.items())
    plat, asset = _platform_xml(scene, mode, cfg) if mode is not None else ("", "")
    dt = 1.0 / (fps * cfg.substeps)
    return f"""<mujoco model="tps_lrcn_task_scene">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{dt:.8f}" iterations="{cfg.iterations}" ls_iterations="{cfg.ls_iterations}"
          cone="elliptic" impratio="1" integrator="implicitfast"/>
  <asset>{asset}</asset>
  <worldbody>
    <geom name="table" type="plane" pos="0 0 {scene.table_z}" size="1 1 0.01"
          friction="{cfg.friction_table} 0.005 0.0001" {SCENE} rgba="0.7 0.6 0.5 1"/>
    {arm}
    {cube_xml}
    {plat}
  </worldbody>
  <actuator>{acts}</actuator>
  <equality>{eq}</equality>
</mujoco>"""
