"""Domain randomisation of the synthetic hands: the factors drawn per person and episode.

Each factor imitates a way real users and sensors differ from the paper's seven people
(coverage table in docs/synthetic-data.md). They are drawn from the profile section
``synth.domain`` with a generator seeded by (person seed, episode, 0xD0), so a person's
episodes differ from each other and the dataset stays deterministic for its seed. Nothing is
drawn from a label: labels stay "true closure > 0.5", where the true closure of a hand with
partial curls is the mean closure of its four fingers as rendered.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Final

import numpy as np
from annotated_types import Interval, Len

from pipeline.profiles import Probability
from pipeline.synth.body import HandShape
from pipeline.synth.people import Person
from pipeline.synth.render import SENSORS
from study.errors import UserError

Distance = Annotated[float, Interval(ge=0.2, le=10.0)]  # metres from the camera
Degrees = Annotated[float, Interval(ge=0.0, le=180.0)]
SignedDegrees = Annotated[float, Interval(ge=-90.0, le=90.0)]
Factor = Annotated[float, Interval(gt=0.0, le=5.0)]  # a size factor
Abduction = Annotated[float, Interval(ge=-1.5, le=3.0)]  # factor on the fingers' fan
Radius = Annotated[float, Interval(gt=0.0, le=0.2)]  # metres
HandLength = Annotated[float, Interval(ge=0.05, le=0.4)]  # metres, wrist to fingertip
Weight = Annotated[float, Interval(ge=0.0, le=1e6)]  # relative weight of a sensor profile

AUTHOR_KEYPOSES: Final[Path] = Path(str(resources.files("pipeline.mapping") / "data"
                                        / "author_person.csv"))


@dataclass(frozen=True)
class DomainConfig:
    """Ranges of the randomised factors (profile ``synth.domain``; ``enabled`` false = off)."""

    enabled: bool = True
    # ranges: checked when read from a profile (pipeline.profiles)
    distance_m: tuple[Distance, Distance] = (0.8, 3.5)  # camera -> body, per episode, uniform
    teleop_pose_p: Probability = 0.5  # share of grab/release points in the teleoperation
    #                        region
    appearance_p: Probability = 0.5  # share of episodes whose hand appearance (rotation,
    # palm, flexion, fingers, thumb, object, residual closure, sleeve) is randomised; the
    # others keep the upright default hand (distance, sizes, arm positions, sensor: always
    # drawn)
    spin_deg: Degrees = 90.0  # in-plane hand rotation, episode base uniform +- this
    spin_wobble_deg: Degrees = 12.0  # OU wobble of the rotation within an episode (std)
    palm: tuple[Probability, Probability, Probability] = (0.7, 0.2, 0.1)  # P(towards,
    #                        sideways, away)
    flexion_deg: tuple[SignedDegrees, SignedDegrees] = (-30.0, 40.0)  # wrist flexion,
    #                        episode base, uniform
    spread: tuple[Abduction, Abduction] = (-1.0, 1.6)  # finger abduction factor (pressed
    #                        together .. fanned out)
    curl_max: Probability = 0.3  # partial curl of each finger when open, uniform 0 .. this
    curl_p: Probability = 0.3  # chance that an episode's open hand has partial curls
    thumb_deg: tuple[Degrees, Degrees] = (20.0, 70.0)  # open thumb angle (tucked .. out)
    hand_scale: tuple[Factor, Factor] = (0.85, 1.18)  # hand length & width factor
    finger_scale: tuple[Factor, Factor] = (0.88, 1.12)  # finger length factor
    forearm_scale: tuple[Factor, Factor] = (0.85, 1.5)  # forearm radius (bare arm ..
    #                        sleeves)
    object_p: Probability = 0.25  # chance that a grab closes around an object
    object_radius_m: tuple[Radius, Radius] = (0.015, 0.035)  # held cylinder radius
    grip_closure: tuple[Probability, Probability] = (0.7, 0.95)  # closure of a hand around
    #                        an object
    open_closure: tuple[Probability, Probability] = (0.0, 0.15)  # residual closure of an
    #                        open hand
    sensors: dict[Annotated[str, Len(1, 64)], Weight] | None = None  # sensor profile ->
    #                        weight (None: kinect_v2)
    hand_length_m: tuple[HandLength, HandLength] | None = None  # the episode's hand length
    #                        (wrist to fingertip), uniform, width in the person's proportion,
    #                        replacing hand_scale (None: the person's length x hand_scale)
    camera_height_m: tuple[Distance, Distance] | None = None  # camera above the floor, per
    #                        episode, uniform (None: the person's own placement)
    camera_pitch_deg: tuple[SignedDegrees, SignedDegrees] | None = None  # camera tilt
    #                        (positive looks down), per episode (None: the person's own)

    def __post_init__(self) -> None:
        bad = [s for s in (self.sensors or {}) if s not in SENSORS]
        if bad:
            raise UserError(f"synth.domain.sensors: unknown sensor profile(s) {bad}; expected "
                            f"some of {sorted(SENSORS)}")

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> DomainConfig:
        if d is None:
            return cls(enabled=False)
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise UserError(f"synth.domain: unknown keys {sorted(unknown)}; expected some of "
                            f"{sorted(known)}")
        conv = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
        return cls(**conv)  # sensor names: checked by __post_init__

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class EpisodeDomain:
    """The factors of one episode (recorded in the episode's metadata)."""

    person: Person  # the person with this episode's distance and hand size
    shape: HandShape  # base hand shape (spin is the episode's base rotation)
    roll: float  # base wrist roll, rad (0 palm towards the camera, pi/2 sideways, pi away)
    pitch: float  # base wrist flexion, rad
    spin_wobble: float  # std of the in-plane rotation's OU wobble, rad
    teleop_pose_p: float
    object_p: float
    object_radius_m: float
    grip_closure: tuple[float, float]
    open_closure: float
    sensor: str

    def meta(self) -> dict[str, str]:
        s = self.shape
        return {"sensor": self.sensor, "spin_deg": f"{np.rad2deg(s.spin):.1f}",
                "roll_deg": f"{np.rad2deg(self.roll):.1f}",
                "flexion_deg": f"{np.rad2deg(self.pitch):.1f}", "spread": f"{s.spread:.2f}",
                "curl": ",".join(f"{c:.2f}" for c in s.curl), "thumb_deg": f"{s.thumb_deg:.0f}",
                "hand_length_m": f"{self.person.hand_length_m:.4f}",
                "forearm_scale": f"{s.forearm_scale:.2f}",
                "object_radius_m": f"{self.object_radius_m:.3f}",
                "camera_height_m": f"{self.person.camera_height_m:.3f}",
                "camera_pitch_deg": f"{np.rad2deg(self.person.camera_pitch_rad):.1f}",
                "open_closure": f"{self.open_closure:.2f}"}


def draw_domain(person: Person, episode_index: int, cfg: DomainConfig) -> EpisodeDomain:
    """The randomised factors of one episode of ``person``; deterministic."""
    rng = np.random.default_rng(np.random.SeedSequence([person.seed, episode_index, 0xD0]))
    if not cfg.enabled:  # the original generator's hand: upright, palm towards the camera
        return EpisodeDomain(person, HandShape(), np.deg2rad(rng.normal(0, 8)),
                             np.deg2rad(rng.normal(5, 6)), 0.0, 0.0, 0.0, 0.0, (1.0, 1.0),
                             0.0, "kinect_v2")
    u = lambda r: float(rng.uniform(*r))  # noqa: E731
    appearance = rng.random() < cfg.appearance_p
    hs, fs = u(cfg.hand_scale), u(cfg.finger_scale)
    p = replace(person, distance_m=u(cfg.distance_m), hand_length_m=person.hand_length_m * hs,
                hand_width_m=person.hand_width_m * hs * float(rng.uniform(0.94, 1.06)))
    curl = tuple(float(x) for x in rng.uniform(0, cfg.curl_max, 4)) \
        if rng.random() < cfg.curl_p else (0.0, 0.0, 0.0, 0.0)
    shape = HandShape(spin=np.deg2rad(rng.uniform(-cfg.spin_deg, cfg.spin_deg)), curl=curl,
                      spread=u(cfg.spread), finger_scale=fs, thumb_deg=u(cfg.thumb_deg),
                      forearm_scale=u(cfg.forearm_scale))
    facing = rng.choice(3, p=np.asarray(cfg.palm) / np.sum(cfg.palm))
    roll = [0.0, np.pi / 2 * rng.choice([-1.0, 1.0]), np.pi][facing] + np.deg2rad(rng.normal(0, 10))
    flexion, radius, open_c = np.deg2rad(u(cfg.flexion_deg)), u(cfg.object_radius_m), \
        u(cfg.open_closure)
    sensors = cfg.sensors or {"kinect_v2": 1.0}
    names = sorted(sensors)
    w = np.array([sensors[n] for n in names], dtype=float)
    sensor = names[int(rng.choice(len(names), p=w / w.sum()))]
    # drawn last and only when asked, so that the draws above stay those of profiles without
    if cfg.hand_length_m is not None:
        length = u(cfg.hand_length_m)
        p = replace(p, hand_length_m=length,
                    hand_width_m=p.hand_width_m * length / p.hand_length_m)
    if cfg.camera_height_m is not None:
        p = replace(p, camera_height_m=u(cfg.camera_height_m))
    if cfg.camera_pitch_deg is not None:
        p = replace(p, camera_pitch_rad=float(np.deg2rad(u(cfg.camera_pitch_deg))))
    if not appearance:  # the upright default hand (the factors above are drawn regardless,
        # so an episode's other draws do not depend on this choice)
        return EpisodeDomain(p, HandShape(finger_scale=fs), 0.0, 0.0, 0.0, cfg.teleop_pose_p,
                             0.0, 0.0, (1.0, 1.0), 0.0, sensor)
    return EpisodeDomain(p, shape, float(roll), flexion, np.deg2rad(cfg.spin_wobble_deg),
                         cfg.teleop_pose_p, cfg.object_p, radius, cfg.grip_closure, open_c,
                         sensor)


def teleop_points(person: Person) -> np.ndarray:
    """(16 + 8, 3) hand targets of teleoperation (raw torso frame, w.r.t. the right shoulder).

    The 16 calibration keyposes of the author scaled to the person's comfortable reach (as
    ``pipeline.mapping.calibsynth`` performs them, un-mirrored) and the corners of the
    region the simulated tasks' paths cover (``pipeline.synth.handbank``'s bank region).
    """
    xyz = np.loadtxt(AUTHOR_KEYPOSES, delimiter=",", skiprows=1)
    scale = person.comfortable_reach_m / float(np.linalg.norm(xyz, axis=1).max())
    keys = xyz * scale * np.array([-1.0, 1.0, 1.0])  # the user mirrors the avatar
    c = person.comfortable_reach_m
    box = np.array([[x, y, z] for x in (-0.45, 0.3) for y in (-0.5, -0.05) for z in (0.45, 0.85)])
    return np.vstack([keys, box * c])


def teleop_point(person: Person, rng: np.random.Generator) -> np.ndarray:
    """A hand target between two random teleoperation points (plus 3 cm noise)."""
    pts = teleop_points(person)
    i, j = rng.choice(len(pts), 2, replace=False)
    w = rng.uniform(0.0, 1.0)
    return pts[i] + w * (pts[j] - pts[i]) + rng.normal(0, 0.03, 3)
