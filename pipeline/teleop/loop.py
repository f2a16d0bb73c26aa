"""The teleoperation loop: frames in, gripper targets and gripper commands out, timed per stage.

:class:`TeleopLoop` measures u_rs and P(closed) from each frame (decode, crop, classify, arm)
and hands them to the :class:`~pipeline.teleop.control.ControlLaw`; :func:`run_loop` drives
it from a source to the sinks, timing every stage (:class:`LatencyLog`) and taking hold
steps on ``NoFrame``. It is written against small protocols (:class:`HandStateModel`,
:class:`~pipeline.teleop.control.ArmMapping`, :class:`Sink`), so tests use stand-ins.

Method: docs/teleop.md, *Stages* and *Latency*.
"""

from __future__ import annotations

import math
import time
from array import array
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Final, Protocol

import numpy as np

from pipeline.arm import arm_vector
from pipeline.episode import Frame
from pipeline.hands import Crop, crop_hand
from pipeline.kinect import Intrinsics
from pipeline.teleop.config import TeleopConfig
from pipeline.teleop.control import CONTROL_STAGES, ArmMapping, ControlLaw
from pipeline.teleop.safety import Flag, InterventionCounts, Workspace
from pipeline.teleop.sources import FrameSource, NoFrame, SourceStopped

__all__ = ["COMPUTE_STAGES", "SPANS", "ArmMapping", "HandStateModel", "LatencyLog", "LoopResult",
           "Sink", "Step", "TeleopLoop", "run_loop"]

#: Stages of the hot path, in order; e2e spans the first to the last of COMPUTE_STAGES.
COMPUTE_STAGES: Final[tuple[str, ...]] = ("crop", "classify", "arm", *CONTROL_STAGES)
#: Crop.reason of a hold step's (empty) crop
NO_FRAME: Final[str] = "no frame"
#: Spans over several stages: e2e (crop .. gripper), control (arm .. gripper), e2e_cpu.
SPANS: Final[tuple[str, ...]] = ("e2e", "control", "e2e_cpu")


class HandStateModel(Protocol):
    """Streaming hand-state classifier (e.g. ``pipeline.classify.StreamingClassifier``)."""

    n: int  # window length, frames

    def push(self, crop: np.ndarray) -> float:
        """Add a binary crop (50, 50); P(closed) of the window ending at it."""
        ...

    def reset(self) -> None:
        """Forget the window (tracking lost)."""
        ...


@dataclass(slots=True)
class Step:
    """What the loop decided for one frame (handed to every sink).

    u_raw, u_filt: (3,) arm vector u_rs before / after the filter, metres (NaN if lost);
    mapped: (3,) mapped target before the safety rules, or None; target: (3,) commanded
    gripper position (robot base frame, metres), or None before the first one; closed:
    commanded gripper state; p_closed: classifier output (NaN when the hand was lost).
    """

    index: int
    stamp_ns: int
    label: int
    crop: Crop
    p_closed: float
    closed: bool
    u_raw: np.ndarray
    u_filt: np.ndarray
    mapped: np.ndarray | None
    target: np.ndarray | None
    flags: int
    latency_ns: dict[str, int] = field(default_factory=dict)


class Sink(Protocol):
    """Consumer of loop output; ``stage`` names its latency column (e.g. "write", "viz")."""

    stage: str

    def write(self, step: Step) -> None: ...


class LatencyLog:
    """Per-frame nanoseconds of each stage, in growable int64 arrays."""

    def __init__(self, stages: tuple[str, ...]) -> None:
        self.stages = stages
        self.ns: dict[str, array[int]] = {s: array("q") for s in stages}

    def add(self, row: dict[str, int]) -> None:
        for s in self.stages:
            self.ns[s].append(row.get(s, 0))

    def __len__(self) -> int:
        return len(self.ns[self.stages[0]]) if self.stages else 0

    def arrays_ms(self) -> dict[str, np.ndarray]:
        return {s: np.frombuffer(a, dtype=np.int64).astype(np.float64) / 1e6
                if len(a) else np.zeros(0) for s, a in self.ns.items()}

    def summary(self, fps: float) -> dict[str, Any]:
        """Median, p99, mean and max (ms) per stage, shares of e2e, ratio to the frame interval."""
        ms = self.arrays_ms()
        interval = 1000.0 / fps
        stats = {s: _stats(v) for s, v in ms.items()}
        e2e_mean = stats["e2e"]["mean_ms"] if "e2e" in stats else float("nan")
        shares = {s: (stats[s]["mean_ms"] / e2e_mean if e2e_mean > 0 else float("nan"))
                  for s in COMPUTE_STAGES if s in stats}
        e2e = stats.get("e2e", _stats(np.zeros(0)))
        return {"n_frames": len(self), "frame_interval_ms": interval,
                "median_ms": e2e["median_ms"], "p99_ms": e2e["p99_ms"],
                "median_over_frame_interval": e2e["median_ms"] / interval,
                "p99_over_frame_interval": e2e["p99_ms"] / interval,
                "e2e_spans": list(COMPUTE_STAGES), "stages": stats, "e2e_shares": shares}


def _stats(v: np.ndarray) -> dict[str, float]:
    if v.size == 0:
        nan = float("nan")
        return {"median_ms": nan, "p99_ms": nan, "mean_ms": nan, "max_ms": nan}
    return {"median_ms": float(np.median(v)), "p99_ms": float(np.percentile(v, 99)),
            "mean_ms": float(v.mean()), "max_ms": float(v.max())}


@dataclass
class LoopResult:
    """How a run went: frames, interventions, latency, and why it stopped."""

    n_frames: int
    counts: InterventionCounts
    latency: LatencyLog
    stale_frames: int  # frames dropped because their stamp did not increase
    stop_reason: str | None  # None = the source ended normally
    interrupted: bool = False  # stopped by the operator (Ctrl-C)
    first_stamp_ns: int | None = None
    last_stamp_ns: int | None = None
    gripper_changes: int = 0
    hold_steps: int = 0  # NoFrame steps (no frame for the source's hold timeout)
    hold_events: int = 0  # runs of consecutive hold steps (gaps in the stream)
    longest_gap_ns: int = 0  # longest wait for a frame that caused a hold
    labels: array[int] = field(default_factory=lambda: array("b"))  # per frame, -1 unknown
    closed: array[int] = field(default_factory=lambda: array("b"))  # commanded state per frame
    p_closed: array[float] = field(default_factory=lambda: array("d"))  # NaN = hand lost

    def label_agreement(self) -> dict[str, Any]:
        """Fraction of labelled frames whose commanded gripper state equals the label."""
        lab = np.frombuffer(self.labels, dtype=np.int8) if len(self.labels) else np.zeros(0)
        cmd = np.frombuffer(self.closed, dtype=np.int8) if len(self.closed) else np.zeros(0)
        known = lab >= 0
        n = int(known.sum())
        return {"labelled_frames": n,
                "agreement": float((cmd[known] == lab[known]).mean()) if n else None}

    @property
    def complete(self) -> bool:
        return self.stop_reason is None

    def summary(self) -> dict[str, Any]:
        return {"n_frames": self.n_frames, "complete": self.complete,
                "stop_reason": self.stop_reason, "interrupted": self.interrupted,
                "stale_frames": self.stale_frames, "gripper_changes": self.gripper_changes,
                "first_stamp_ns": self.first_stamp_ns, "last_stamp_ns": self.last_stamp_ns,
                "labels": self.label_agreement(), "interventions": self.counts.to_dict(),
                "no_input": {"hold_steps": self.hold_steps, "events": self.hold_events,
                             "longest_gap_s": self.longest_gap_ns / 1e9}}


class TeleopLoop:
    """Stateful per-frame pipeline (see the module docstring); :meth:`step` is the hot path."""

    def __init__(self, classifier: HandStateModel, mapping: ArmMapping,
                 workspace: Workspace | None, intrinsics: Intrinsics,
                 cfg: TeleopConfig = TeleopConfig(), hand: str = "HandRight") -> None:
        self.classifier = classifier
        self.mapping = mapping
        self.intrinsics = intrinsics
        self.cfg = cfg
        self.hand = hand  # joint that gives the hand position (the map's; paper: right hand)
        self.control = ControlLaw(mapping, workspace, cfg.control())
        self._crop_was_lost = False

    def step(self, index: int, frame: Frame, lat: dict[str, int]) -> Step:
        """Process one frame; fills ``lat`` with each compute stage's nanoseconds, e2e (wall
        clock) and e2e_cpu (this thread's CPU time over the same span: on a busy machine
        the gap between the two is time the loop was preempted)."""
        clock = time.perf_counter_ns
        c0 = time.thread_time_ns()
        t0 = clock()
        crop = crop_hand(frame.depth_mm, frame.joints, self.intrinsics, self.cfg.crop)
        t1 = clock()
        if crop.valid:
            if self._crop_was_lost:
                self.classifier.reset()  # the window must not span the gap
                self._crop_was_lost = False
            p = self.classifier.push(crop.image)
        else:
            p = math.nan
            self._crop_was_lost = True
        t2 = clock()
        u_raw = arm_vector(frame.joints, self.hand)
        t3 = clock()
        c = self.control.step(u_raw, p, frame.stamp_ns, lat, t3)
        t7 = c.t_end_ns
        c7 = time.thread_time_ns()
        lat.update(crop=t1 - t0, classify=t2 - t1, arm=t3 - t2, e2e=t7 - t0, control=t7 - t2,
                   e2e_cpu=c7 - c0)
        return Step(index, frame.stamp_ns, frame.label, crop, p, c.closed, u_raw, c.u_filt,
                    c.mapped, c.target, c.flags, lat)

    def hold(self, index: int, gap: NoFrame) -> Step:
        """No frame for the source's hold timeout: the law's step with the arm and the hand
        lost (the last target and gripper state are kept, nothing new is commanded), flagged
        ``NO_INPUT``; the classifier's window restarts with the next frame."""
        self._crop_was_lost = True
        c = self.control.step(None, None, gap.stamp_ns)
        size, nan = self.cfg.crop.size, math.nan
        crop = Crop(np.zeros((size, size), np.uint8), False, NO_FRAME, nan, nan, nan, nan)
        return Step(index, gap.stamp_ns, -1, crop, math.nan, c.closed, np.full(3, np.nan),
                    c.u_filt, None, c.target, c.flags | Flag.NO_INPUT, {})


def run_loop(source: FrameSource, loop: TeleopLoop, sinks: Sequence[Sink] = (),
             max_frames: int | None = None) -> LoopResult:
    """Drive ``loop`` with every frame of ``source``, handing each :class:`Step` to ``sinks``.

    Ends when the source ends (complete), raises :class:`SourceStopped` (stop_reason set) or
    the operator interrupts (Ctrl-C; ``interrupted``). The source is closed in every case; the
    sinks are left to the caller to close, so partial output is always finished properly.
    Frames whose stamp does not increase are dropped and counted (``stale_frames``); a
    :class:`NoFrame` gives a hold step (counted in ``hold_steps``, not a frame).
    """
    stages = (*source.stages, "decode", *COMPUTE_STAGES, *SPANS, *[s.stage for s in sinks])
    latency = LatencyLog(stages)
    counts = InterventionCounts()
    result = LoopResult(0, counts, latency, 0, None)
    clock = time.perf_counter_ns
    it = iter(source)
    last_stamp: int | None = None
    prev_closed: bool | None = None
    held = False  # the last step was a hold step
    try:
        while max_frames is None or result.n_frames < max_frames:
            t0 = clock()
            try:
                frame = next(it)
            except StopIteration:
                break
            except SourceStopped as exc:
                result.stop_reason = str(exc)
                break
            decode = clock() - t0 - source.last_wait_ns
            if isinstance(frame, NoFrame):
                step = loop.hold(result.n_frames, frame)
                for sink in sinks:
                    sink.write(step)
                result.hold_events += not held
                result.hold_steps += 1
                result.longest_gap_ns = max(result.longest_gap_ns, frame.waited_ns)
                held = True
                continue
            held = False
            if last_stamp is not None and frame.stamp_ns <= last_stamp:
                result.stale_frames += 1
                continue
            last_stamp = frame.stamp_ns
            lat = {**source.last_stage_ns, "decode": decode}
            step = loop.step(result.n_frames, frame, lat)
            for sink in sinks:
                ts = clock()
                sink.write(step)
                lat[sink.stage] = clock() - ts
            latency.add(lat)
            counts.add(step.flags)
            result.labels.append(step.label)
            result.closed.append(int(step.closed))
            result.p_closed.append(step.p_closed)
            if prev_closed is not None and step.closed != prev_closed:
                result.gripper_changes += 1
            prev_closed = step.closed
            if result.first_stamp_ns is None:
                result.first_stamp_ns = frame.stamp_ns
            result.last_stamp_ns = frame.stamp_ns
            result.n_frames += 1
    except KeyboardInterrupt:
        result.interrupted = True
        result.stop_reason = "interrupted by the operator"
    finally:
        source.close()
    return result
