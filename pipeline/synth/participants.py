"""Simulated participants: a synthetic body plus reach, comfort and motor traits.

:func:`sample_participants` draws :class:`SimParticipant` records (bodies ``sim01``,
``sim02``... from a seed mixed by :func:`people_seed`, so none is in the classifier's
training data), each with its reach and :class:`MotorTraits` (:func:`sample_traits`, seeded
by the person); :func:`ideal` removes every noise and makes the internal model exact.

Method: docs/simulation.md, *Participants*.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Final

import numpy as np

from pipeline.arm import arm_vector
from pipeline.synth.body import BodyPose, skeleton
from pipeline.synth.people import Person, sample_people

# Reaching across the body reaches this fraction of the full reach for left_reach = 1; the
# author's calibration spans 0.15 m across vs 0.22 m to the own side (shared/data).
ACROSS_FRACTION: Final[float] = 0.6
MIN_FORWARD_M: Final[float] = 0.08  # the hand stays this far in front of the chest


@dataclass(frozen=True)
class MotorTraits:
    """A participant's motor, perceptual and strategic habits (SI units)."""

    sdn: float  # signal-dependent noise: endpoint std per sqrt(integral |v|^2 dt), s^0.5
    stretch_noise: float  # extra noise factor at full stretch (beyond comfort), squared law
    fitts_a: float  # s, Fitts intercept of a sub-movement
    fitts_b: float  # s per bit, Fitts slope
    stretch_slowdown: float  # extra duration factor at full stretch
    plan_s: float  # s of planning before each planned movement (not rushed, paper §7.3)
    react_s: float  # s of visual reaction before a corrective sub-movement
    check_s: float  # s spent checking that the objects stay still after a release
    grip_check_s: float  # s spent looking at the gripper after a grab or release command
    perceive_m: float  # std (m) of judging the gripper's position relative to the target
    tol_scale: float  # how close (x the task's tolerance) the participant insists on being
    alpha0: float  # internal-model fidelity for a new mapping (0 affine guess .. 1 exact)
    learn_tau_s: float  # s of use for the internal model to close 63 % of the gap to exact
    shift_awareness: float  # fraction of the hand-centre shift on closing anticipated
    clearance_m: float  # margin kept above obstacles when carrying a cube
    jitter_m: float  # std of the skeleton tracker's hand jitter (from the person)
    max_corrections: int  # corrective sub-movements before the participant accepts an error


@dataclass(frozen=True)
class SimParticipant:
    """A simulated participant: body, reach limits (metres, raw arm frame h, v, n) and traits."""

    person: Person
    traits: MotorTraits
    reach_m: float  # farthest hand-centre distance from the shoulder
    comfort_m: float  # comfortable distance
    across_m: float  # farthest reach across the body (+h)
    across_comfort_m: float

    @property
    def pid(self) -> str:
        return self.person.pid

    def clamp(self, u: np.ndarray) -> np.ndarray:
        """Hand positions (..., 3) moved into the participant's reachable set."""
        u = np.array(u, dtype=np.float64, copy=True)
        u[..., 0] = np.minimum(u[..., 0], self.across_m)
        u[..., 2] = np.maximum(u[..., 2], MIN_FORWARD_M)
        r = np.linalg.norm(u, axis=-1, keepdims=True)
        return np.where(r > self.reach_m, u * (self.reach_m / np.maximum(r, 1e-12)), u)

    def stretch(self, u: np.ndarray) -> np.ndarray:
        """How far beyond comfort (..., ) each hand position is: 0 comfortable .. 1 full reach."""
        u = np.asarray(u, dtype=np.float64)
        r = np.linalg.norm(u, axis=-1)
        s_r = (r - self.comfort_m) / max(self.reach_m - self.comfort_m, 1e-6)
        s_h = (u[..., 0] - self.across_comfort_m) / max(self.across_m - self.across_comfort_m,
                                                        1e-6)
        return np.clip(np.maximum(s_r, s_h), 0.0, 1.0)

    def alpha(self, practice_s: float) -> float:
        """Internal-model fidelity after ``practice_s`` seconds of using a mapping."""
        t = self.traits
        return float(1.0 - (1.0 - t.alpha0) * np.exp(-max(practice_s, 0.0) / t.learn_tau_s))


def full_reach_m(person: Person) -> float:
    """Hand-centre distance from the shoulder with the arm straight, on the body model."""
    far = skeleton(person, BodyPose(hand_rs=np.array([-0.2, -0.2, 2.0])))
    return float(np.linalg.norm(arm_vector(far)))


def sample_traits(person: Person, noise_scale: float = 1.0) -> MotorTraits:
    """Traits of ``person``, seeded by the person (ranges: see docs/simulation.md)."""
    rng = np.random.default_rng(np.random.SeedSequence([person.seed, 0x51A]))
    speed = person.move_time_s / 1.1  # the person's own movement speed (synth: 0.8-1.4 s)
    return MotorTraits(
        sdn=float(rng.uniform(0.03, 0.06)) * noise_scale,
        stretch_noise=float(rng.uniform(1.0, 2.5)),
        fitts_a=float(rng.uniform(0.2, 0.35)) * speed,
        fitts_b=float(rng.uniform(0.12, 0.2)) * speed,
        stretch_slowdown=float(rng.uniform(0.3, 0.8)),
        plan_s=float(rng.uniform(0.3, 1.2)),
        react_s=float(rng.uniform(0.2, 0.35)),
        check_s=float(rng.uniform(0.2, 0.6)),
        grip_check_s=float(rng.uniform(0.2, 0.5)),
        perceive_m=float(rng.uniform(0.001, 0.003)) * noise_scale,
        tol_scale=float(rng.uniform(0.7, 1.3)),
        alpha0=float(rng.uniform(0.3, 0.8)),
        learn_tau_s=float(rng.uniform(90.0, 300.0)),
        shift_awareness=float(rng.uniform(0.0, 0.7)),
        clearance_m=float(rng.uniform(0.03, 0.06)),
        jitter_m=person.jitter_m * noise_scale,
        max_corrections=int(rng.integers(4, 9)),
    )


def make_participant(person: Person, noise_scale: float = 1.0) -> SimParticipant:
    """A simulated participant from a synthetic body."""
    reach = full_reach_m(person)
    comfort = person.reach_comfort * reach
    across = person.left_reach * ACROSS_FRACTION * reach
    return SimParticipant(person, sample_traits(person, noise_scale), reach, comfort, across,
                          person.left_reach * ACROSS_FRACTION * comfort)


def ideal(p: SimParticipant) -> SimParticipant:
    """The same participant without any noise, with an exact internal model of the mapping
    and full anticipation of the hand-centre shift."""
    t = replace(p.traits, sdn=0.0, perceive_m=0.0, alpha0=1.0, shift_awareness=1.0,
                jitter_m=0.0)
    return replace(p, traits=t)


def people_seed(seed: int) -> int:
    """The body generator's seed for cohort ``seed``.

    ``sample_people`` draws the same bodies for the same seed whatever the prefix, so the
    cohort seed is mixed first: cohort seed 0 must not redraw the hand dataset's people
    (``synth.seed`` 0), whose crops trained the classifier.
    """
    return int(np.random.SeedSequence([seed, 0x51A5]).generate_state(1)[0])


def sample_participants(n: int, seed: int, noise_scale: float = 1.0,
                        prefix: str = "sim") -> list[SimParticipant]:
    """``n`` simulated participants ``sim01..``, deterministic for ``seed``."""
    return [make_participant(person, noise_scale)
            for person in sample_people(n, people_seed(seed), prefix=prefix)]
