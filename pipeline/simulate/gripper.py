"""Grab and release by hand closure, seen through the project's streaming classifier.

The gripper of a simulated trial follows P(closed) of the trained classifier through the
teleop loop's gripper state machine (hysteresis + debounce, ``pipeline.teleop.filters``).
Rendering a depth frame per trial frame would cost most of the simulation, so each
participant's hand is recorded once, as in the paper's dataset but in the teleoperation
pose: a **bank** of their own grab-and-release sequences, rendered with the synthetic body
and sensor (``pipeline.synth``), cut with ``pipeline.hands.crop_hand`` and classified frame
by frame with :class:`pipeline.classify.StreamingClassifier` exactly as the teleop loop does
(reset after a lost crop). A trial then **replays** it: when the participant closes the hand,
one of their recorded closing transitions is played (its true closure drives the hand-centre
shift, its P(closed) drives the gripper), followed by the recorded closed hold, and so on;
when a recorded hold runs out, play continues at a random point of another hold of the same
state. The classifier's delay, its flicker and its misses on this participant's hand are
therefore the real ones, at the cost of joining recorded pieces.

The hand-centre shift: the tracker's HandRight joint is the hand's centroid, which moves
towards the wrist as the fingers curl (§7.3); :func:`closure_shift` measures it on the
participant's body model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Final, Protocol

import numpy as np

from pipeline.errors import UserError
from pipeline.kinect import FPS, JOINT, KINECT_V2, Intrinsics

OPEN, CLOSING, CLOSED, OPENING = 0, 1, 2, 3
_WINDOW_PX: Final[int] = 112  # rendered window around the hand (crop side b <= 40 px at 1.5 m)


class HandStateSource(Protocol):
    """Hand closure and the classifier's reading of it, frame by frame."""

    def transition(self, closing: bool) -> tuple[np.ndarray, np.ndarray]:
        """Frames of a hand closing (or opening): true closure (k,) in [0, 1], P(closed) (k,)."""
        ...

    def hold(self, closed: bool, n: int) -> np.ndarray:
        """P(closed) (n,) for n more frames of a still closed (or open) hand; NaN = hand lost."""
        ...


def smoothstep_closure(frames: int, closing: bool) -> np.ndarray:
    """Closure (frames,) of a hand closing or opening: the synthetic data's smoothstep."""
    s = np.arange(1, frames + 1) / frames
    c = 3 * s * s - 2 * s ** 3
    return c if closing else 1.0 - c


class IdealHandState:
    """A hand-state source without classifier errors: P(closed) = [closure >= 0.5].

    frames: length of a transition (the person's typical closing time).
    """

    def __init__(self, frames: int = 10) -> None:
        self.frames = max(int(frames), 2)

    def transition(self, closing: bool) -> tuple[np.ndarray, np.ndarray]:
        c = smoothstep_closure(self.frames, closing)
        return c, (c >= 0.5).astype(np.float64)

    def hold(self, closed: bool, n: int) -> np.ndarray:
        return np.full(n, 1.0 if closed else 0.0)


@dataclass
class HandBank:
    """A participant's recorded hand states: true closure (T,), P(closed) (T,) (NaN where
    the crop was lost) and phase (T,) (OPEN, CLOSING, CLOSED, OPENING)."""

    closure: np.ndarray
    p: np.ndarray
    phase: np.ndarray
    window: int  # classifier window n, frames

    def runs(self, phase: int) -> list[tuple[int, int]]:
        """[start, end) of each maximal run of ``phase``."""
        is_p = np.concatenate([[False], self.phase == phase, [False]])
        d = np.flatnonzero(np.diff(is_p.astype(np.int8)))
        return [(int(a), int(b)) for a, b in zip(d[::2], d[1::2], strict=True)]

    def stats(self, threshold: float = 0.5) -> dict[str, float]:
        """Frame accuracy and transition delay (frames) of the classifier on this bank."""
        ok = np.isfinite(self.p)
        truth = self.closure > 0.5
        acc = float(((self.p[ok] >= threshold) == truth[ok]).mean()) if ok.any() else math.nan
        delays = []
        for ph, want in ((CLOSING, True), (OPENING, False)):
            for a, b in self.runs(ph):
                cross = a + int(np.argmax((self.closure[a:b] > 0.5) == want))
                after = (self.p[cross:] >= threshold) == want
                if after.any():
                    delays.append(int(np.argmax(after)))
        hold = np.isin(self.phase, (OPEN, CLOSED)) & ok
        flips = np.abs(np.diff((self.p[hold] >= threshold).astype(np.int8))).sum() \
            if hold.sum() > 1 else 0
        return {"frames": int(len(self.p)), "accuracy": acc,
                "lost_fraction": float(1.0 - ok.mean()),
                "median_delay_frames": float(np.median(delays)) if delays else math.nan,
                "hold_flips_per_s": float(flips / max(hold.sum() / FPS, 1e-9))}

    def save(self, path: Path) -> None:
        from pipeline.atomic import atomic_path

        with atomic_path(path, suffix=".npz") as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, closure=self.closure, p=self.p, phase=self.phase,
                         window=self.window)

    @classmethod
    def load(cls, path: Path) -> HandBank:
        with np.load(path) as z:
            return cls(z["closure"], z["p"], z["phase"], int(z["window"]))


class ReplayHandState:
    """Replays a :class:`HandBank` (see the module docstring); deterministic for ``rng``."""

    def __init__(self, bank: HandBank, rng: np.random.Generator) -> None:
        self.bank = bank
        self.rng = rng
        self._runs = {ph: bank.runs(ph) for ph in (OPEN, CLOSING, CLOSED, OPENING)}
        for ph, name in ((OPEN, "open"), (CLOSED, "closed"), (CLOSING, "closing"),
                         (OPENING, "opening")):
            if not self._runs[ph]:
                raise UserError(f"hand bank has no {name} phase; record a longer bank")
        self._cursor = -1

    def _jump(self, phase: int) -> int:
        runs = self._runs[phase]
        a, b = runs[int(self.rng.integers(len(runs)))]
        lo = min(a + self.bank.window, b - 1)  # keep the classifier's window inside the run
        return int(self.rng.integers(lo, b))

    def transition(self, closing: bool) -> tuple[np.ndarray, np.ndarray]:
        runs = self._runs[CLOSING if closing else OPENING]
        a, b = runs[int(self.rng.integers(len(runs)))]
        self._cursor = b
        return self.bank.closure[a:b].copy(), self.bank.p[a:b].copy()

    def hold(self, closed: bool, n: int) -> np.ndarray:
        want = CLOSED if closed else OPEN
        out = np.empty(n)
        i = 0
        while i < n:
            c = self._cursor
            if c < 0 or c >= len(self.bank.p) or self.bank.phase[c] != want:
                c = self._jump(want)
            end = c
            while end < len(self.bank.p) and self.bank.phase[end] == want and end - c < n - i:
                end += 1
            out[i:i + end - c] = self.bank.p[c:end]
            i += end - c
            self._cursor = end
        return out


# ---------------------------------------------------------------------- hand-centre shift

def closure_shift(person: object, levels: int = 11) -> np.ndarray:
    """Shift (levels, 3) of the measured hand centre u_rs at closure 0..1 (raw arm frame, m).

    Measured on the body model: arm_vector(skeleton(closure=c)) - arm_vector(closure=0).
    """
    from pipeline.mapping.arm import arm_vector
    from pipeline.synth.body import BodyPose, skeleton

    u = np.array([-0.05, -0.15, 0.35])
    base = arm_vector(skeleton(person, BodyPose(hand_rs=u, closure=0.0)))
    return np.array([arm_vector(skeleton(person, BodyPose(hand_rs=u, closure=c))) - base
                     for c in np.linspace(0.0, 1.0, levels)])


def shift_at(table: np.ndarray, closure: np.ndarray | float) -> np.ndarray:
    """Interpolate a :func:`closure_shift` table at closure values (...,) -> (..., 3)."""
    c = np.clip(np.asarray(closure, dtype=np.float64), 0.0, 1.0)
    x = np.linspace(0.0, 1.0, len(table))
    return np.stack([np.interp(c, x, table[:, k]) for k in range(3)], axis=-1)


# ---------------------------------------------------------------------- recording a bank

def _ou(rng: np.random.Generator, n: int, sigma: float, tau: float) -> np.ndarray:
    a = math.exp(-1.0 / tau)
    e = rng.normal(0.0, sigma * math.sqrt(1 - a * a), n)
    x = np.empty(n)
    x[0] = rng.normal(0.0, sigma)
    for i in range(1, n):
        x[i] = a * x[i - 1] + e[i]
    return x


def _choreograph(participant: object, n: int, rng: np.random.Generator
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hand targets (n, 3), closure (n,) and phase (n,) of teleoperation-like grab cycles."""
    p = participant
    person = p.person  # type: ignore[attr-defined]

    def point() -> np.ndarray:
        c = p.comfort_m  # type: ignore[attr-defined]
        u = np.array([rng.uniform(-0.45, 0.3) * c, rng.uniform(-0.5, -0.05) * c,
                      rng.uniform(0.45, 0.85) * c])
        return p.clamp(u)  # type: ignore[attr-defined]

    hand, closure, phase = np.empty((n, 3)), np.zeros(n), np.zeros(n, dtype=np.int8)
    t, pos, c = 0, point(), 0.0
    fps = FPS

    def emit(u: np.ndarray, cl: float, ph: int) -> None:
        nonlocal t
        if t < n:
            hand[t], closure[t], phase[t] = u, cl, ph
            t += 1

    def move(hold_c: float, ph: int) -> None:
        nonlocal pos
        to = point()
        frames = max(8, int(person.move_time_s * rng.uniform(0.8, 1.3) * fps))
        s = np.arange(1, frames + 1) / frames
        w = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
        for k in range(frames):
            emit(pos + (to - pos) * w[k], hold_c, ph)
        pos = to

    while t < n:
        for _ in range(int(rng.uniform(0.3, 1.0) * fps)):
            emit(pos, 0.0, OPEN)
        frames = max(3, int(round(person.closing_frames * rng.uniform(0.7, 1.35))))
        for v in smoothstep_closure(frames, True):
            emit(pos, float(v), CLOSING)
        for _ in range(int(rng.uniform(0.3, 0.8) * fps)):
            emit(pos, 1.0, CLOSED)
        move(1.0, CLOSED)
        for _ in range(int(rng.uniform(0.2, 0.6) * fps)):
            emit(pos, 1.0, CLOSED)
        frames = max(3, int(round(person.closing_frames * rng.uniform(0.7, 1.35))))
        for v in smoothstep_closure(frames, False):
            emit(pos, float(v), OPENING)
        move(0.0, OPEN)
        c = 0.0
    del c
    return hand, closure, phase


def _window_intrinsics(intr: Intrinsics, u: float, v: float) -> Intrinsics:
    u0 = int(round(u)) - _WINDOW_PX // 2
    v0 = int(round(v)) - _WINDOW_PX // 2
    return Intrinsics(intr.fx, intr.fy, intr.cx - u0, intr.cy - v0, _WINDOW_PX, _WINDOW_PX)


def room_planes(person: object, rng: np.random.Generator) -> list[tuple[np.ndarray, float]]:
    """The back wall (0.9-2 m behind the person, one draw of ``rng``) and the floor, as
    camera-frame planes (normal (3,), offset m) for ``render_background``."""
    from pipeline.synth.body import camera_from_room

    R, c0 = camera_from_room(person)
    wall = person.distance_m + rng.uniform(0.9, 2.0)  # type: ignore[attr-defined]
    planes = []
    for normal, point in (((0.0, 0.0, 1.0), (0.0, 0.0, wall)), ((0.0, 1.0, 0.0), (0, 0, 0))):
        nv = R @ np.array(normal)
        planes.append((nv, float(nv @ (R @ (np.array(point, dtype=float) - c0)))))
    return planes


def render_window(person: object, pose: object, jitter: np.ndarray,
                  planes: list[tuple[np.ndarray, float]], rng: np.random.Generator,
                  sensor: object) -> tuple[np.ndarray, np.ndarray, Intrinsics]:
    """One frame: the body in ``pose``, rendered in a window around the hand with the
    sensor's noise -> depth (mm) of the window, joints (joint moved by ``jitter`` (3,) m, as
    the tracker's) and the window's intrinsics, ready for ``pipeline.hands.crop_hand``."""
    from pipeline.synth.body import pose_body
    from pipeline.synth.render import render_background, sensor_depth_mm, splat_capsules

    hand_j = JOINT["HandRight"]
    geom = pose_body(person, pose)
    joints = geom.joints.copy()
    joints[hand_j] += jitter
    uv = KINECT_V2.project(joints[hand_j])
    intr = _window_intrinsics(KINECT_V2, float(uv[0]), float(uv[1]))
    depth, cos = render_background(intr, planes, [])
    part = np.full(depth.shape, -1, dtype=np.int8)
    splat_capsules(depth, cos, part, geom, intr)
    return sensor_depth_mm(depth, cos, rng, sensor), joints, intr


def render_crop(person: object, pose: object, jitter: np.ndarray,
                planes: list[tuple[np.ndarray, float]], rng: np.random.Generator,
                sensor: object, cfg: object) -> object:
    """One frame rendered (:func:`render_window`) and cut: the hand crop
    (:class:`pipeline.hands.Crop`)."""
    from pipeline.hands import crop_hand

    return crop_hand(*render_window(person, pose, jitter, planes, rng, sensor), cfg)


@dataclass
class BankCrops:
    """A rendered, cropped bank before classification: closure (T,), phase (T,), crops
    (T, 50, 50) uint8 {0, 1} and valid (T,) bool (False where the crop was lost)."""

    closure: np.ndarray
    phase: np.ndarray
    crops: np.ndarray
    valid: np.ndarray


def render_bank(participant: object, frames: int, seed: int, crop_cfg: object | None = None,
                sensor: object | None = None) -> BankCrops:
    """Render and crop ``frames`` frames of the participant's grab cycles.

    The depth image is rendered only in a window around the hand (identical pixels to the
    full image there). sensor: a ``pipeline.synth.render.SensorModel`` (default Kinect v2).
    """
    from pipeline.hands import CropConfig
    from pipeline.synth.body import BodyPose
    from pipeline.synth.render import SensorModel

    person = participant.person  # type: ignore[attr-defined]
    rng = np.random.default_rng(np.random.SeedSequence([person.seed, seed, 0xBA4C]))
    hand, closure, phase = _choreograph(participant, frames, rng)
    n = frames
    roll = np.deg2rad(rng.normal(0, 8)) + _ou(rng, n, np.deg2rad(14), 25.0)
    pitch = np.deg2rad(rng.normal(5, 6)) + _ou(rng, n, np.deg2rad(9), 25.0)
    sway = np.stack([_ou(rng, n, s, 40.0) for s in (0.012, 0.004, 0.015)], -1)
    lean = 0.06 + _ou(rng, n, 0.03, 50.0)
    jit = np.stack([_ou(rng, n, person.jitter_m, 3.0) for _ in range(3)], -1)
    planes = room_planes(person, rng)
    sensor = sensor if sensor is not None else SensorModel()
    cfg = crop_cfg if crop_cfg is not None else CropConfig()
    crops = np.zeros((n, cfg.size, cfg.size), dtype=np.uint8)  # type: ignore[attr-defined]
    valid = np.zeros(n, dtype=bool)
    for t in range(n):
        pose = BodyPose(hand_rs=hand[t], closure=float(closure[t]), wrist_roll=float(roll[t]),
                        wrist_pitch=float(pitch[t]), sway=sway[t], lean=float(lean[t]),
                        twist=float(-0.35 * hand[t, 0]))
        crop = render_crop(person, pose, jit[t], planes, rng, sensor, cfg)
        crops[t], valid[t] = crop.image, crop.valid
    return BankCrops(closure, phase, crops, valid)


def classify_bank(bank: BankCrops, model: object) -> np.ndarray:
    """P(closed) (T,) of ``model`` on a rendered bank, NaN where the crop was lost.

    Streams as the teleop loop does: the window restarts after every lost crop (each run of
    valid crops is one ``predict_episode``, which equals ``StreamingClassifier.push`` after
    a reset).
    """
    from pipeline.classify import predict_episode

    p = np.full(len(bank.valid), np.nan)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], bank.valid.astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        p[a:b] = predict_episode(model, bank.crops[a:b])  # type: ignore[arg-type]
    return p


def record_bank(participant: object, model: object, frames: int, seed: int,
                crop_cfg: object | None = None, sensor: object | None = None) -> HandBank:
    """Render, crop and classify ``frames`` frames of the participant's grab cycles.

    model: a trained CNN/LRCN (``pipeline.classify.load_model``).
    """
    bank = render_bank(participant, frames, seed, crop_cfg, sensor)
    return HandBank(bank.closure, classify_bank(bank, model), bank.phase,
                    int(model.config.n))  # type: ignore[attr-defined]

