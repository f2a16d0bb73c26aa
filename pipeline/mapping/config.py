"""Configuration of the mapping stage: one dataclass tree, read from a profile's ``mapping``."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

from annotated_types import Interval, Len

from pipeline.kinect import JOINT
from pipeline.profiles import Label, Probability, Seed, build_config
from study.errors import UserError

# ranges of the settings, checked when read from a profile (pipeline.profiles)
Seconds = Annotated[float, Interval(ge=0.0, le=600.0)]
PositiveSeconds = Annotated[float, Interval(gt=0.0, le=600.0)]
Metres = Annotated[float, Interval(ge=0.0, le=10.0)]
Ratio = Annotated[float, Interval(ge=0.0, le=100.0)]
Coordinate = Annotated[float, Interval(ge=-10.0, le=10.0)]
Samples = Annotated[int, Interval(ge=1, le=1_000_000)]  # points drawn (x 3 float64 each)
# grid steps in metres: a finer grid of a ~1 m workspace would hold over 10^8 cells
GridStep = Annotated[float, Interval(ge=0.002, le=0.5)]
OpenFraction = Annotated[float, Interval(gt=0.0, lt=1.0)]
KeyposeCount = Annotated[int, Interval(ge=0, le=16)]
Spread = Annotated[float, Interval(gt=0.0, le=10.0)]  # metres
Cosine = Annotated[float, Interval(ge=-1.0, le=1.0)]


@dataclass(frozen=True)
class HoldConfig:
    """How a keypose hold of a calibration session becomes one keypose (§4.2.3)."""

    settle_s: Seconds = 1.8  # seconds after a prompt that are ignored (reaction and reach)
    min_hold_s: PositiveSeconds = 1.0  # settled seconds a hold needs; shorter is a QA
    #                                   rejection
    max_spread_m: Spread = 0.045  # median distance of settled hand positions from the hold's
    #                             median; larger means the user did not hold still
    min_tracked: Probability = 0.8  # fraction of settled frames with the arm joints tracked


@dataclass(frozen=True)
class QAConfig:
    """Thresholds of the automatic calibration QA (what the paper's supervisor judged)."""

    min_separation_m: Metres = 0.02  # two user keyposes closer than this are "too close"
    min_relative_separation: Ratio = 0.15  # pair distance ratio user/robot, over its median
    neighbours: Annotated[int, Interval(ge=1, le=15)] = 3  # each keypose is compared with its
    #                                   nearest robot keyposes (of the other 15)
    min_neighbour_cos: Cosine = 0.1  # cosine between the affine-mapped user direction and
    #                                  the robot direction to each neighbour
    min_det_ratio: Ratio = 0.1  # det J / det(affine part) anywhere in the user's hull;
    #                             <= 0 is a fold-over
    max_bending_ratio: Ratio = 0.6  # RMS non-affine displacement / RMS affine spread
    min_reach_ratio: Ratio = 0.21  # RMS keypose spread / arm length (a lazy arm is below)
    hull_samples: Samples = 3000  # points sampled in the user's hull for the checks above
    seed: Seed = 0  # of the hull sampling (the verdict is deterministic)


@dataclass(frozen=True)
class NapmConfig:
    """NA-PM constants (§4.2.1): tuned once from a nominal normalised hand box."""

    eta: Literal[1, -1] = 1  # mirror mode of the horizontal and normal axes (1 or -1)
    # nominal range of (u_x', u_y', u_z') = u_rs / arm length that is sent onto the robot
    # workspace's bounding box (low row, high row)
    u_range: tuple[tuple[Coordinate, Coordinate, Coordinate],
                   tuple[Coordinate, Coordinate, Coordinate]] = (
        (-0.30, -0.45, 0.35), (0.35, 0.0, 0.85))


@dataclass(frozen=True)
class CalibSynthConfig:
    """Synthetic calibration sessions (``python -m pipeline calibration-synth``)."""

    fps: Annotated[float, Interval(ge=1.0, le=120.0)] = 30.0  # frame rate of the skeleton
    #                                   stream
    stretch_s: Seconds = 3.0  # arm-stretch phase for NA-PM, before the keyposes
    hold_s: PositiveSeconds = 4.0  # prompt duration of each keypose
    brief_hold_s: PositiveSeconds = 2.2  # prompt duration the user actually holds in a
    #                                   "brief" mistake
    move_s: PositiveSeconds = 0.8  # time the hand takes to reach the next keypose
    template_scale_jitter: Probability = 0.02  # per-keypose reach variation (fraction)
    lazy_factor: tuple[Probability, Probability] = (0.35, 0.55)  # reach kept by a lazy arm
    #                                   (range)
    lazy_count: tuple[KeyposeCount, KeyposeCount] = (4, 7)  # keyposes a lazy arm
    #                                   under-reaches (range)
    jitter_factor: Ratio = 6.0  # tracker jitter multiplier in a "jitter" mistake
    mistake_probability: Probability = 0.6  # chance that an attempt has a mistake
    max_attempts: Annotated[int, Interval(ge=1, le=20)] = 3  # the last planned attempt is
    #                                   always clean
    mistakes: Annotated[tuple[Literal["swap", "lazy", "jitter", "brief"], ...], Len(1, 4)] = (
        "swap", "lazy", "jitter", "brief")  # kinds drawn from


@dataclass(frozen=True)
class CompareConfig:
    """NA-PM vs TPS-PM measurements on the same user."""

    hand_samples: Samples = 20000  # random hand positions in the user's keypose hull (gains,
    #                            projection)
    hand_grid_step_m: GridStep = 0.003  # regular hand grid in the hull for workspace coverage
    coverage_voxel_m: GridStep = 0.01  # robot workspace cells counted as reached or not
    centre_fraction: OpenFraction = 0.5  # "centre": hull shrunk to this fraction about its centroid
    boundary_fraction: OpenFraction = 0.9  # "boundary": hull shell beyond this fraction
    projection_tolerance_m: Metres = 0.01  # a target needs projection when it lies farther
    #                                       than this outside the workspace
    seed: Seed = 0  # of the hand sampling


@dataclass(frozen=True)
class MappingConfig:
    """The mapping stage: arm frame, maps, calibration, QA, synthetic sessions, comparison."""

    kernel: Label = "r"  # TPS radial kernel: "r" (3-D biharmonic) or "r2logr" (Bookstein),
    #                      checked by pipeline.mapping.tps.check_kernel where it is used
    smoothing: Annotated[float, Interval(ge=0.0, le=1e6)] = 0.0  # TPS lambda (0
    #                                   interpolates the keyposes exactly)
    mirror: bool = True  # negate the user's horizontal axis (the user mirrors an avatar)
    hand_joint: Label = "HandRight"  # Kinect joint used as the hand (paper: right hand)
    workspace_shape: Literal["loft", "hull"] = "loft"  # robot workspace from its keyposes:
    #                                   "loft" or "hull"
    workspace_spacing_m: GridStep = 0.005  # grid step of workspace projection and coverage
    hold: HoldConfig = field(default_factory=HoldConfig)
    qa: QAConfig = field(default_factory=QAConfig)
    napm: NapmConfig = field(default_factory=NapmConfig)
    synth: CalibSynthConfig = field(default_factory=CalibSynthConfig)
    compare: CompareConfig = field(default_factory=CompareConfig)

    def __post_init__(self) -> None:
        if self.hand_joint not in JOINT:
            raise UserError(f"mapping.hand_joint = {self.hand_joint!r}; expected a Kinect joint "
                            "name such as HandRight or HandLeft")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def config_from_dict(data: dict[str, Any], where: str = "mapping") -> MappingConfig:
    """A :class:`MappingConfig` from a (partial) dict; absent settings keep their defaults."""
    return build_config(MappingConfig, data, where)
