"""Frame sources of the teleoperation loop: the interface, and the replay of a recorded episode.

:class:`FrameSource` is what a live driver implements: frames in time order, ``fps``,
``intrinsics``, ``participant``, ``last_wait_ns`` and optional stages; it raises
:class:`SourceStopped` when the device goes away and yields :class:`NoFrame` after its hold
timeout. :class:`ReplaySource` replays an episode, :class:`FrameListSource` a list of frames.

Method: docs/teleop.md, *Frame sources (live drivers)*.
"""

from __future__ import annotations

import os
import time
from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from pipeline.episode import EpisodeError, EpisodeReader, Frame, open_episode
from pipeline.kinect import Intrinsics
from study.errors import UserError


class SourceStopped(UserError):
    """A source stopped before the end of its session (device gone, file damaged mid-way)."""


@dataclass(frozen=True, slots=True)
class NoFrame:
    """No frame for the source's hold timeout (yielded again every frame interval until one
    comes): the loop holds the arm's target and the gripper's state and flags ``NO_INPUT``.

    stamp_ns: the last frame's stamp plus the time waited since it arrived (the sensor's
    clock, ns); waited_ns: the time since the last frame arrived.
    """

    stamp_ns: int
    waited_ns: int


class FrameSource(ABC):
    """Time-ordered frames of one person: depth (H, W) uint16 mm + joints (25, 3) m.

    Attributes
    ----------
    fps : float
        Nominal frame rate (frames per second).
    intrinsics : Intrinsics
        Depth camera intrinsics, to project the hand joint for the crop.
    participant : str | None
        Participant id of the person in front of the camera, if known.
    name : str
        Human-readable description (a file path, a topic, a device serial).
    last_wait_ns : int
        Nanoseconds the last ``next()`` spent waiting for a frame rather than decoding it.
    stages : tuple[str, ...]
        Latency columns the source measures itself (live: ``transport``), read from
        :attr:`last_stage_ns` after each frame.
    """

    fps: float
    intrinsics: Intrinsics
    participant: str | None = None
    name: str = ""
    last_wait_ns: int = 0
    stages: tuple[str, ...] = ()
    last_stage_ns: dict[str, int] = {}  # noqa: RUF012 - a source that has stages sets its own

    @abstractmethod
    def frames(self) -> Iterator[Frame | NoFrame]:
        """Yield frames in increasing stamp order (a live source also :class:`NoFrame`
        while none comes); may raise :class:`SourceStopped`."""

    def __iter__(self) -> Iterator[Frame | NoFrame]:
        return self.frames()

    def close(self) -> None:  # noqa: B027 - optional hook, nothing to release by default
        """Release the device or file (called by the loop when it ends, however it ends)."""


class ReplaySource(FrameSource):
    """Frames of a recorded "hands" episode, as fast as possible or paced in real time.

    Parameters
    ----------
    path : path of an episode .mcap (checked up front: kind, topics, camera info).
    realtime : pace frames by their stamps (first frame at once, then ``stamp - stamp0``
        after the start, divided by ``speed``); a loop slower than the stream is not
        skipped ahead, it just runs late.
    speed : replay speed factor for ``realtime`` (1.0 = recorded speed).
    salvage : read what is left of a damaged file instead of refusing it.
    """

    def __init__(self, path: str | os.PathLike[str], realtime: bool = False,
                 speed: float = 1.0, salvage: bool = False) -> None:
        if not speed > 0:
            raise UserError(f"replay speed {speed!r}: expected a positive factor")
        self.reader: EpisodeReader = open_episode(Path(path), salvage=salvage, kind="hands")
        if self.reader.intrinsics is None:  # open_episode(kind="hands") guarantees it
            raise UserError(f"{path}: no camera intrinsics")
        self.fps = self.reader.meta.fps
        self.intrinsics = self.reader.intrinsics
        self.participant = self.reader.meta.participant
        self.name = str(path)
        self.realtime = realtime
        self.speed = float(speed)
        self.last_wait_ns = 0

    def frames(self) -> Iterator[Frame]:
        it = self.reader.frames()
        t_start = 0
        stamp0 = None
        while True:
            try:
                frame = next(it)
            except StopIteration:
                return
            except EpisodeError as exc:  # damaged mid-way: a stop, not a crash
                raise SourceStopped(f"replay stopped after {self.reader.frames_read} frames: "
                                    f"{exc}") from None
            self.last_wait_ns = 0
            if self.realtime:
                if stamp0 is None:
                    stamp0, t_start = frame.stamp_ns, time.perf_counter_ns()
                due = t_start + int((frame.stamp_ns - stamp0) / self.speed)
                self.last_wait_ns = sleep_until(due)
            yield frame


def sleep_until(due_ns: int) -> int:
    """Sleep until ``time.perf_counter_ns() >= due_ns``; return the nanoseconds slept.

    ``time.sleep`` alone oversleeps by up to a scheduler tick, so the last 1 ms is spun.
    """
    t0 = time.perf_counter_ns()
    left = due_ns - t0
    if left <= 0:
        return 0
    if left > 1_500_000:
        time.sleep((left - 1_000_000) / 1e9)
    while time.perf_counter_ns() < due_ns:
        pass
    return time.perf_counter_ns() - t0


class FrameListSource(FrameSource):
    """Frames held in memory (e.g. a decoded episode), for benchmarks and offline runs."""

    def __init__(self, frames: list[Frame], intrinsics: Intrinsics, fps: float,
                 participant: str | None = None, name: str = "memory") -> None:
        self._frames = frames
        self.intrinsics = intrinsics
        self.fps = fps
        self.participant = participant
        self.name = name
        self.last_wait_ns = 0

    def frames(self) -> Iterator[Frame]:
        yield from self._frames
