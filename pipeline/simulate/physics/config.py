"""Constants of the MuJoCo task scene (the ``simulate.trial.mujoco`` profile section)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from annotated_types import Interval

# ranges of the settings, checked when read from a profile (pipeline.profiles)
Steps = Annotated[int, Interval(ge=1, le=1000)]
Gain = Annotated[float, Interval(gt=0.0, le=1e7)]
Positive = Annotated[float, Interval(gt=0.0, le=1e5)]
NonNegative = Annotated[float, Interval(ge=0.0, le=1e6)]
Friction = Annotated[float, Interval(ge=0.0, le=10.0)]
Segments = Annotated[int, Interval(ge=3, le=256)]
Tilt = Annotated[float, Interval(gt=0.0, le=90.0)]  # degrees


@dataclass(frozen=True)
class MujocoConfig:
    """Integration, actuation and contact constants of the physics world.

    Masses and stiffnesses are approximations (the URDF has no inertia): they set how the
    arm follows its position targets and how cubes and the platform react to contact, not
    the study's timings, which come from the participant model.
    """

    # MuJoCo steps per 30 Hz frame: timestep = 1 / (30 * substeps) = 1.4 ms. At 8 (4.2 ms) a
    # pad landing on a cube's edge flung it tens of centimetres (the pads' stiff contact
    # resolved over too few steps); failures fell with the step up to 24 and no further
    substeps: Steps = 24
    iterations: Steps = 20  # Newton solver iterations per step (converges in 2-5 here)
    ls_iterations: Steps = 6  # line-search iterations of the solver
    arm_kp: Gain = 4000.0  # Nm/rad of the joint position actuators (a stiff servo)
    arm_damping: NonNegative = 30.0  # Nms/rad joint damping (damping ratio ~0.35 with the armature)
    arm_armature: NonNegative = 0.5  # kg m^2 reflected rotor inertia per joint (geared servos)
    arm_torque: Positive = 60.0  # Nm: actuator force range (what the damping leaves: 2 rad/s)
    # rad/s cap on the joint targets (the whole step scaled); None: the URDF's 0.8 rad/s,
    # which would make the arm lag far behind the 0.5 m/s the teleop controller allows
    joint_speed: Positive | None = 3.0
    finger_speed: Positive = 0.10  # m/s of the gap (2F-85: 20-150 mm/s)
    grip_force: Positive = 40.0  # N per finger, force-limited (2F-85: 20-235 N)
    finger_kp: Gain = 2000.0  # N/m of the finger position actuator
    cube_mass: Positive = 0.08  # kg: a 5 cm wooden cube (~0.65 g/cm^3)
    platform_mass: Positive = 0.25  # kg: the hollow platform/hoop
    friction_table: Friction = 0.5  # sliding friction cube/platform on the table
    friction_pad: Friction = 1.2  # sliding friction of the rubber pads
    friction_cube: Friction = 0.6  # sliding friction cube on cube / platform
    wall_segments: Segments = 16  # boxes approximating the hoop's conical wall (platform: solid)
    displace_m: Positive = 0.005  # platform moved this far (xy) from its place: displaced
    topple_deg: Tilt = 10.0  # ... or tilted this much
    rest_speed: Positive = 0.02  # m/s: a cube slower than this is at rest
    start_penetration_m: NonNegative = 0.001  # overlap at the start beyond this is refused
