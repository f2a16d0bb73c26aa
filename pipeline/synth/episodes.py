"""Grab-and-release episodes of synthetic people, as the paper's dataset was recorded (§6.1).

A person repeatedly reaches to one side, closes the hand (grab), carries it to the other side
and opens it (release), then returns; episode 1 starts on the right, episode 2 on the left.
Everything that makes classification hard comes from the recording process: hand-closure
transitions over several frames, wrist rotation, the hand passing near the body or the other
hand, skeleton jitter and drop-outs, and the sensor artefacts of :mod:`pipeline.synth.render`.
Labels are the hand's actual closure (closed when more than half way to a fist).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Annotated, Any

import numpy as np
from annotated_types import Interval

from pipeline.episode import Episode, EpisodeMeta
from pipeline.kinect import FPS, JOINT, KINECT_V2, N_JOINTS, Intrinsics
from pipeline.profiles import Probability, Seed
from pipeline.synth.body import BodyPose, camera_from_room, pose_body
from pipeline.synth.domain import DomainConfig, EpisodeDomain, draw_domain, teleop_point
from pipeline.synth.noise import ou_noise
from pipeline.synth.people import Person
from pipeline.synth.render import (
    SENSORS,
    Box,
    SensorModel,
    render_background,
    sensor_depth_mm,
    splat_capsules,
)

GENERATOR = "pipeline.synth/4"

Rate = Annotated[float, Interval(ge=0.0, le=10.0)]  # events per second


@dataclass(frozen=True)
class SynthConfig:
    """Configuration of the synthetic dataset (the ``synth`` section of a profile)."""

    # ranges: checked when read from a profile (pipeline.profiles); an episode of
    # mean_frames depth frames (424 x 512 x 2 bytes each) is held in memory while written
    n_people: Annotated[int, Interval(ge=1, le=1000)] = 7  # people in the dataset (paper: 7)
    episodes_per_person: Annotated[int, Interval(ge=1, le=100)] = 2  # episodes per person
    #                       (paper: 2, one from each side)
    mean_frames: Annotated[int, Interval(ge=8, le=10_000)] = 690  # frames per episode on
    #                       average (paper: 9668 / 14)
    closed_threshold: Annotated[float, Interval(gt=0.0, lt=1.0)] = 0.5  # closure above which
    #                       a frame is labelled closed
    hand_loss_per_s: Rate = 1 / 12  # rate of right-hand tracking losses (frames -> NaN)
    body_loss_per_s: Rate = 1 / 60  # rate of whole-skeleton losses
    glitch_per_s: Rate = 1 / 15  # rate of short hand-joint jumps (tracker snapping)
    left_hand_near_p: Probability = 0.18  # chance per cycle that the left hand comes up near
    rest_near_body_p: Probability = 0.2  # chance per cycle of a pause with the hand near the
    #                       chest
    domain: dict[str, Any] | None = None  # domain randomisation (pipeline.synth.domain);
    # None = the original generator's upright Kinect v2 hands


@dataclass(frozen=True)
class SynthSection(SynthConfig):
    """The schema of a profile's ``synth`` section: the generator's settings, the people seed
    and the domain randomisation, checked as a :class:`DomainConfig` (the generator is handed
    the section's dict and builds that config itself)."""

    seed: Seed = 0  # people seed: sample_people(n_people, seed)
    domain: DomainConfig | None = None  # type: ignore[assignment]


def _min_jerk(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk profile (Flash & Hogan 1985) of normalised time s in [0, 1]."""
    return 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5


@dataclass
class _Timeline:
    hand: np.ndarray  # (T, 3) hand centre target, torso frame w.r.t. right shoulder
    closure: np.ndarray  # (T,)
    left: list[np.ndarray | None]  # per frame left-hand target or None
    held: np.ndarray  # (T,) bool: the hand is closed around an object


def choreograph(person: Person, start_right: bool, n_frames: int, cfg: SynthConfig,
                rng: np.random.Generator, dom: EpisodeDomain | None = None) -> _Timeline:
    """Hand trajectory and closure of one grab-and-release episode (``n_frames`` frames).

    dom: the episode's randomised factors: grab/release points in the teleoperation region
    with ``dom.teleop_pose_p``, grabs around an object, an open hand's residual closure.
    """
    reach = person.comfortable_reach_m

    def side_point(right: bool) -> np.ndarray:
        if dom is not None and rng.random() < dom.teleop_pose_p:
            return teleop_point(person, rng)
        if right:
            d = np.array([-0.45, -0.12, 0.88])
            k = rng.uniform(0.78, 0.95)
        else:  # across the body, limited by the person's reach to their left
            d = np.array([0.50 * person.left_reach, -0.18, 0.84])
            k = rng.uniform(0.72, 0.9) * (0.8 + 0.2 * person.left_reach)
        p = d / np.linalg.norm(d) * reach * k
        return p + rng.normal(0, 0.03, 3)

    hand = np.empty((n_frames, 3))
    closure = np.zeros(n_frames)
    held = np.zeros(n_frames, dtype=bool)
    left: list[np.ndarray | None] = [None] * n_frames
    t = 0
    here = start_right
    pos = side_point(here)
    open_c = dom.open_closure if dom is not None else 0.0
    c = open_c
    holding = False

    def grab_closure() -> float:
        nonlocal holding
        holding = dom is not None and rng.random() < dom.object_p
        return float(rng.uniform(*dom.grip_closure)) if holding else 1.0

    def hold(frames: int) -> None:
        nonlocal t
        for _ in range(frames):
            if t >= n_frames:
                return
            hand[t], closure[t], held[t] = pos, c, holding
            t += 1

    def transition(target: float) -> None:
        nonlocal t, c
        frames = max(3, int(round(person.closing_frames * rng.uniform(0.7, 1.35))))
        c0 = c
        for i in range(frames):
            if t >= n_frames:
                break
            s = (i + 1) / frames
            hand[t] = pos
            closure[t] = c0 + (target - c0) * (3 * s * s - 2 * s ** 3)
            held[t] = holding
            t += 1
        c = target

    def move(to: np.ndarray) -> None:
        nonlocal t, pos
        frames = max(6, int(round(person.move_time_s * rng.uniform(0.8, 1.25) * FPS)))
        start = pos
        for i in range(frames):
            if t >= n_frames:
                break
            s = _min_jerk(np.array((i + 1) / frames))
            hand[t] = start + (to - start) * s
            closure[t] = c
            held[t] = holding
            t += 1
        pos = to

    fps = int(FPS)
    while t < n_frames:
        cycle_start = t
        hold(int(rng.uniform(0.3, 0.9) * fps))
        transition(grab_closure())  # grab
        hold(int(rng.uniform(0.15, 0.5) * fps))
        move(side_point(not here))
        hold(int(rng.uniform(0.2, 0.6) * fps))
        transition(open_c)  # release
        holding = False
        hold(int(rng.uniform(0.2, 0.6) * fps))
        if rng.random() < cfg.rest_near_body_p:  # a pause with the hand close to the chest
            rest = np.array([rng.uniform(-0.15, 0.1), rng.uniform(-0.35, -0.2),
                             rng.uniform(0.12, 0.2)])
            move(rest)
            if rng.random() < 0.5:
                transition(1.0)
                hold(int(rng.uniform(0.3, 0.8) * fps))
                transition(open_c)
            hold(int(rng.uniform(0.3, 0.8) * fps))
        move(side_point(here))
        if rng.random() < cfg.left_hand_near_p:  # the other hand comes up near this cycle
            a, b = cycle_start, min(t, n_frames)
            span = int(rng.uniform(0.3, 0.7) * (b - a))
            s0 = a + int(rng.uniform(0, 1) * max(b - a - span, 1))
            target = np.array([rng.uniform(-0.45, -0.25), rng.uniform(-0.25, 0.0),
                               rng.uniform(0.25, 0.4)])
            for i in range(s0, min(s0 + span, n_frames)):
                left[i] = target
    return _Timeline(hand, closure, left, held)


def room(person: Person, rng: np.random.Generator) -> tuple[list, list[Box]]:
    """Back wall, floor and furniture of the room, in camera space."""
    R, c = camera_from_room(person)
    wall = person.distance_m + rng.uniform(0.9, 2.0)
    planes = []
    for normal, point in (((0.0, 0.0, 1.0), (0.0, 0.0, wall)), ((0.0, 1.0, 0.0), (0, 0, 0))):
        n = R @ np.array(normal)
        planes.append((n, float(n @ (R @ (np.array(point, dtype=float) - c)))))
    floor_y = -person.camera_height_m
    boxes = []
    for _ in range(int(rng.integers(1, 4))):  # tables, cabinets, chairs beside the person
        side = rng.choice([-1.0, 1.0])
        x = person.lateral_m + side * rng.uniform(0.7, 1.6)
        z = rng.uniform(person.distance_m - 0.3, wall - 0.3)
        w, h, d = rng.uniform(0.4, 1.2), rng.uniform(0.45, 1.9), rng.uniform(0.4, 0.8)
        boxes.append(Box((x - w / 2, floor_y, z), (x + w / 2, floor_y + h, z + d)))
    return planes, boxes


def _tracking_noise(person: Person, n: int, cfg: SynthConfig,
                    rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Kinect-like joint noise (n, 25, 3) and a NaN mask (n, 25) of untracked joints."""
    sig = np.full(N_JOINTS, 0.004)
    for name in ("ElbowRight", "ElbowLeft", "Head"):
        sig[JOINT[name]] = 0.007
    for name in ("WristRight", "HandRight", "WristLeft", "HandLeft"):
        sig[JOINT[name]] = person.jitter_m
    for name in ("HandTipRight", "ThumbRight", "HandTipLeft", "ThumbLeft"):
        sig[JOINT[name]] = 2 * person.jitter_m
    noise = np.stack([np.stack([ou_noise(rng, n, s, 3.0) for _ in range(3)], -1) for s in sig], 1)
    lost = np.zeros((n, N_JOINTS), dtype=bool)
    hand_joints = [JOINT[k] for k in ("HandRight", "HandTipRight", "ThumbRight")]
    t = 0
    while t < n:  # events as Poisson processes in frames
        t += int(rng.exponential(FPS / cfg.hand_loss_per_s))
        if t < n:
            lost[t:t + int(rng.integers(2, 11)), hand_joints] = True
    t = 0
    while t < n:
        t += int(rng.exponential(FPS / cfg.body_loss_per_s))
        if t < n:
            lost[t:t + int(rng.integers(3, 9)), :] = True
    t = 0
    while t < n:  # the tracker snapping the hand joint a few centimetres away
        t += int(rng.exponential(FPS / cfg.glitch_per_s))
        if t < n:
            k = int(rng.integers(2, 7))
            jump = rng.normal(0, 1, 3)
            jump *= rng.uniform(0.03, 0.07) / np.linalg.norm(jump)
            noise[t:t + k, JOINT["HandRight"]] += jump
    return noise, lost


def generate_episode(person: Person, episode_index: int, cfg: SynthConfig,
                     intr: Intrinsics = KINECT_V2, sensor: SensorModel | None = None,
                     n_frames: int | None = None) -> tuple[Episode, np.ndarray]:
    """Render one episode of ``person``; deterministic for (person.seed, episode_index).

    sensor: the depth sensor model (default: the episode's drawn sensor profile, Kinect v2
    without domain randomisation). Returns the episode and the true hand closure per frame
    (T,) in [0, 1] (the mean closure of the four fingers as rendered).
    """
    dcfg = DomainConfig.from_dict(cfg.domain)
    dom = draw_domain(person, episode_index, dcfg) if dcfg.enabled else None
    if dom is not None:
        person = dom.person
        sensor = sensor or SENSORS[dom.sensor]
    sensor = sensor or SensorModel()
    rng = np.random.default_rng(np.random.SeedSequence([person.seed, episode_index]))
    if n_frames is None:
        n_frames = int(np.clip(rng.normal(cfg.mean_frames, 0.06 * cfg.mean_frames), 60, None))
    start_right = episode_index % 2 == 0
    tl = choreograph(person, start_right, n_frames, cfg, rng, dom)
    planes, boxes = room(person, rng)
    bg_depth, bg_cos = render_background(intr, planes, boxes)
    # slow postural motion: sway, lean, torso twist that follows the reach, wrist motion
    sway = np.stack([ou_noise(rng, n_frames, s, 40.0) for s in (0.012, 0.004, 0.015)], -1)
    lean = 0.06 + ou_noise(rng, n_frames, 0.03, 50.0)
    twist = -0.35 * tl.hand[:, 0] + ou_noise(rng, n_frames, 0.04, 40.0)
    roll = np.deg2rad(rng.normal(0, 8)) + ou_noise(rng, n_frames, np.deg2rad(14), 25.0)
    pitch = np.deg2rad(rng.normal(5, 6)) + ou_noise(rng, n_frames, np.deg2rad(9), 25.0)
    noise, lost = _tracking_noise(person, n_frames, cfg, rng)
    shapes = [None] * n_frames
    closure = tl.closure
    if dom is not None:
        roll = roll + dom.roll
        pitch = pitch + dom.pitch
        spin = dom.shape.spin + ou_noise(rng, n_frames, dom.spin_wobble, 30.0)
        shapes = [replace(dom.shape, spin=float(spin[t]),
                          object_radius_m=dom.object_radius_m if tl.held[t] else 0.0)
                  for t in range(n_frames)]
        closure = np.array([float(np.mean(dom.shape.finger_closure(c))) for c in tl.closure])

    depth_mm = np.empty((n_frames, intr.height, intr.width), dtype=np.uint16)
    joints = np.empty((n_frames, N_JOINTS, 3))
    part_map = np.empty((intr.height, intr.width), dtype=np.int8)
    for t in range(n_frames):
        pose = BodyPose(hand_rs=tl.hand[t], closure=float(tl.closure[t]),
                        wrist_roll=float(roll[t]), wrist_pitch=float(pitch[t]),
                        left_hand_rs=tl.left[t], sway=sway[t], lean=float(lean[t]),
                        twist=float(twist[t]), shape=shapes[t])
        geom = pose_body(person, pose)
        depth = bg_depth.copy()
        cos = bg_cos.copy()
        part_map.fill(-1)
        splat_capsules(depth, cos, part_map, geom, intr)
        depth_mm[t] = sensor_depth_mm(depth, cos, rng, sensor)
        joints[t] = np.where(lost[t][:, None], np.nan, geom.joints + noise[t])
    labels = (closure > cfg.closed_threshold).astype(np.int8)
    meta = EpisodeMeta(participant=person.pid, episode=f"e{episode_index + 1}", fps=FPS,
                       kind="hands", generator=GENERATOR, seed=person.seed, n_frames=n_frames,
                       extra={"start_side": "right" if start_right else "left",
                              "height_m": f"{person.height_m:.3f}",
                              "distance_m": f"{person.distance_m:.3f}",
                              **(dom.meta() if dom is not None else {})})
    stamps = (np.arange(n_frames) * (1e9 / FPS)).astype(np.int64) + 1_700_000_000 * 10**9
    ep = Episode(meta=meta, stamps_ns=stamps, joints=joints, depth_mm=depth_mm,
                 labels=labels, intrinsics=intr)
    return ep, closure
