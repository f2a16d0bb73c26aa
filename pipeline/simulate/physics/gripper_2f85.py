"""A Robotiq 2F-85 for the MuJoCo scene, written for this project.

:func:`gripper_xml` gives the MJCF of the gripper in the manner of MuJoCo Menagerie's
``robotiq_2f85`` (no file or number of it used): a force-limited position actuator on one
slide-joint finger, the other coupled by an equality constraint, numbers from Robotiq's
datasheet and the rule world's geometry.

Method: docs/simulation.md, *Physics world* ("The 2F-85").
"""

from __future__ import annotations

import math
from typing import Final

from pipeline.simulate.physics.config import MujocoConfig
from pipeline.simulate.rule_world import (
    BODY_HALF_XY_M,
    FINGER_THICKNESS_M,
    FINGERTIP_BELOW_TCP_M,
    LINK_SPREAD_M,
    LINK_TOP_ABOVE_TCP_M,
    PAD_TOP_ABOVE_TCP_M,
    PAD_WIDTH_M,
    STROKE_M,
)

HALF_STROKE: Final[float] = STROKE_M / 2
GRIPPER_MASS_KG: Final[float] = 0.9  # datasheet
FINGER_MASS_KG: Final[float] = 0.05
#: geom names of the pads (the contacts that hold a cube)
PADS: Final[tuple[str, str]] = ("pad_left", "pad_right")
#: the gripper's geoms touch the scene (contype 2, scene conaffinity 3), not each other
COLLIDE: Final[str] = 'contype="2" conaffinity="0"'
FINGER_JOINTS: Final[tuple[str, str]] = ("finger_left", "finger_right")


def gripper_xml(tcp_offset: float, cfg: MujocoConfig) -> tuple[str, str, str]:
    """(body, actuator, equality) MJCF fragments of the gripper for a flange at the parent.

    A finger joint q in [0, 42.5 mm] is how far its pad has moved in from fully open; the
    gap between the pads is 85 mm - 2 q.
    """
    z_tcp = tcp_offset
    bx, by = BODY_HALF_XY_M
    body_top, body_bot = 0.0, z_tcp - LINK_TOP_ABOVE_TCP_M  # flange down to the finger links
    pad_hz = (FINGERTIP_BELOW_TCP_M + PAD_TOP_ABOVE_TCP_M) / 2
    pad_cz = z_tcp + (FINGERTIP_BELOW_TCP_M - PAD_TOP_ABOVE_TCP_M) / 2
    link_hz = (LINK_TOP_ABOVE_TCP_M - PAD_TOP_ABOVE_TCP_M) / 2
    link_cz = z_tcp - (LINK_TOP_ABOVE_TCP_M + PAD_TOP_ABOVE_TCP_M) / 2
    th = FINGER_THICKNESS_M / 2
    fingers = []
    for side, sgn in (("left", 1.0), ("right", -1.0)):
        # the pad's inner face at sgn * (HALF_STROKE - q); the slide axis points inwards
        px = sgn * (HALF_STROKE + th)
        # the finger link rises from the pad and leans outwards by LINK_SPREAD_M at the top
        # (the 2F-85's linkage: 148 mm wide open at the knuckles, pad-wide at the tips)
        lx = sgn * (HALF_STROKE + th + LINK_SPREAD_M / 2)
        beta = -sgn * math.atan2(LINK_SPREAD_M, 2 * link_hz)
        lh = math.hypot(LINK_SPREAD_M, 2 * link_hz) / 2
        fingers.append(f"""
      <body name="finger_{side}">
        <joint name="finger_{side}" type="slide" axis="{-sgn} 0 0" range="0 {HALF_STROKE}"
               damping="8" armature="0.01"/>
        <geom name="pad_{side}" type="box" size="{th} {PAD_WIDTH_M / 2} {pad_hz}"
              pos="{px} 0 {pad_cz}" mass="{FINGER_MASS_KG / 2}"
              friction="{cfg.friction_pad} 0.02 0.001"
              condim="4" solref="0.01 1" solimp="0.99 0.999 0.0005" {COLLIDE}
              rgba="0.15 0.15 0.15 1"/>
        <geom name="link_{side}" type="box" size="{th} {PAD_WIDTH_M / 2} {lh}"
              pos="{lx} 0 {link_cz}" euler="0 {beta} 0" mass="{FINGER_MASS_KG / 2}" {COLLIDE}
              rgba="0.6 0.6 0.6 1"/>
      </body>""")
    body = f"""
    <body name="gripper" pos="0 0 0">
      <geom name="gripper_body" type="box" size="{bx} {by} {(body_bot - body_top) / 2}"
            pos="0 0 {(body_bot + body_top) / 2}" mass="{GRIPPER_MASS_KG - 2 * FINGER_MASS_KG}"
            {COLLIDE} rgba="0.25 0.25 0.25 1"/>
      <site name="tcp" pos="0 0 {z_tcp}" size="0.004"/>{''.join(fingers)}
    </body>"""
    actuator = (f'<position name="fingers" joint="finger_left" kp="{cfg.finger_kp}" '
                f'ctrlrange="0 {HALF_STROKE}" forcerange="{-cfg.grip_force} {cfg.grip_force}"/>')
    equality = ('<joint name="finger_coupling" joint1="finger_right" joint2="finger_left" '
                'polycoef="0 1 0 0 0" solref="0.005 1"/>')
    return body, actuator, equality
