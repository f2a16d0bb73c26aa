"""A live frame source: depth, camera info and a body stream from a ROS 2 graph over DDS.

:class:`LiveSource` implements :class:`pipeline.teleop.sources.FrameSource` with the code
``python -m pipeline import`` runs on a bag: topics chosen by the import's rules
(:class:`GraphTopics`), decoded by its decoders, each depth frame matched to the body frame
of the nearest stamp. It yields ``NoFrame`` after the hold timeout, stops cleanly after the
timeout and refuses what it cannot read before the first frame.

Method: docs/teleop.md, *Running live* ("One code path for a bag and for the wire").
"""

from __future__ import annotations

import collections
import statistics
import time
from collections.abc import Iterator
from itertools import pairwise
from typing import Any, Final

import numpy as np

from pipeline.episode import Frame
from pipeline.importers import ImportFailure
from pipeline.importers.bags import CAMERA_INFO, COMPRESSED, IMAGE, MARKERS, POSES, Bag, stamp_ns
from pipeline.importers.bodies import marker_arrays, pose_arrays
from pipeline.importers.depth import (
    SUPPORTED,
    compressed_to_mm,
    image_to_mm,
    intrinsics_from_info,
    scaled_intrinsics,
)
from pipeline.importers.matching import nearest
from pipeline.kinect import FPS, N_JOINTS
from pipeline.live.dds import Graph, RawReader, deserialize
from pipeline.teleop.sources import FrameSource, NoFrame, SourceStopped

#: body frames kept for matching (a few seconds at 30 Hz)
BODY_BUFFER: Final[int] = 90
#: depth frames a reader queues (about 1 s at 30 Hz) before dropping the oldest
DEPTH_QUEUE: Final[int] = 32
#: depth intervals the frame period is the median of
PERIOD_WINDOW: Final[int] = 30


class GraphTopics(Bag):
    """The graph's publications seen as a bag's topic list, so that the import's topic rules
    (:meth:`Bag.depth_topic`, :meth:`Bag.by_type`, :meth:`Bag.named`) choose the live topics;
    :meth:`first` waits for a topic's first message."""

    def __init__(self, graph: Graph, topics: dict[str, str], name: str,
                 first_timeout_s: float, reliable: bool = False) -> None:
        # no file to open: no Bag.__init__
        self.graph = graph
        self.reliable = reliable
        self.opened: dict[str, tuple[RawReader, list[tuple[bytes, int, int]]]] = {}
        self.topics = dict(topics)
        self.name = name
        self.paths = []
        self.readers = []
        self._read = {}
        self.first_timeout_s = first_timeout_s

    def close(self) -> None:  # the graph belongs to the source
        self._read.clear()

    def keep_only(self, topic: str) -> None:
        """Delete the readers opened for every other topic (the candidates not chosen)."""
        for other in [t for t in self.opened if t != topic]:
            self.graph.drop(self.opened.pop(other)[0])

    def first(self, topic: str) -> Any:
        """The first message of ``topic``, from a reader that is kept (:attr:`opened`), with
        the samples it took, for the source to go on with: no frame is lost to the look."""
        reader, taken = self.first_reader(topic)
        deadline = time.monotonic() + self.first_timeout_s
        while not taken and time.monotonic() < deadline:
            taken.extend(reader.take())
            if not taken:
                self.graph.wait(0.02)
        return deserialize(taken[0][0], self.topics[topic], self.graph.store) if taken \
            else None

    def first_reader(self, topic: str) -> tuple[RawReader, list[tuple[bytes, int, int]]]:
        """The reader of ``topic`` (the one :meth:`first` opened, or a new one) and the
        samples taken from it so far."""
        if topic not in self.opened:
            self.opened[topic] = (self.graph.reader(topic, self.topics[topic],
                                                    depth=DEPTH_QUEUE, reliable=self.reliable),
                                  [])
        return self.opened[topic]


class LiveSource(FrameSource):
    """Frames from a ROS 2 graph (see the module docstring).

    Parameters
    ----------
    graph : the DDS participant (:class:`pipeline.live.dds.Graph`); closed by :meth:`close`.
    depth_topic, info_topic, body_topic : ROS topic names, or None to choose as import does.
    body_id : which body of a MarkerArray stream (default: the first one tracked).
    fps : nominal frame rate (the frame-rate warning, the matching tolerance before two
        frames have arrived); the stream's median interval once known.
    start_timeout_s : how long to wait for the topics and the first camera info / depth frame.
    hold_timeout_s : no depth frame for this long mid-stream -> a
        :class:`~pipeline.teleop.sources.NoFrame` (the loop holds), then one every frame
        interval while none comes.
    timeout_s : no depth frame for this long mid-stream -> :class:`SourceStopped`.
    max_frames : end the session normally after this many frames (None: until stopped).
    reliable : subscribe reliably (only matches reliable publishers; default best effort,
        the sensor-data QoS of camera drivers, which matches every publisher).
    busy_poll : wait for frames by polling instead of blocking, so the loop's core does not
        go idle between frames (lower and steadier latency where idle cores sleep or are
        clocked down, at the cost of one core kept busy).
    """

    def __init__(self, graph: Graph, depth_topic: str | None = None,
                 info_topic: str | None = None, body_topic: str | None = None,
                 body_id: str | None = None, fps: float = FPS, start_timeout_s: float = 5.0,
                 timeout_s: float = 1.0, hold_timeout_s: float = 0.2,
                 max_frames: int | None = None,
                 body_wait_s: float = 0.05, depth_unit_m: float = 0.001,
                 reliable: bool = False, domain_name: str = "DDS domain",
                 busy_poll: bool = False) -> None:
        self.graph = graph
        self.fps = float(fps)
        self.timeout_s = float(timeout_s)
        self.hold_timeout_s = float(hold_timeout_s)
        self.busy_poll = bool(busy_poll)
        self.stages = ("transport",)
        self.last_stage_ns = {"transport": 0}
        self.max_frames = max_frames
        self.body_wait_ns = int(body_wait_s * 1e9)
        self.depth_unit_m = depth_unit_m
        self.body_id = body_id
        self.participant = None
        self.last_wait_ns = 0
        self.last_arrival_ns = 0  # time.time_ns() when the last frame's depth was taken
        self.dropped_frames = 0  # depth frames whose stamp did not increase
        self.n_frames = 0
        self._closed = False
        topics = self._discover(depth_topic, info_topic, body_topic, start_timeout_s,
                                domain_name)
        listing = GraphTopics(graph, topics, domain_name, start_timeout_s, reliable)
        # the body first: its reader must exist before the depth stream's first frame
        self.body_topic = listing.by_type(body_topic, (MARKERS, POSES), "--body-topic")
        if self.body_topic is None:
            raise ImportFailure(f"{domain_name}: no body stream (visualization_msgs/MarkerArray "
                                f"or geometry_msgs/PoseArray) published; {listing.listing()}")
        self.body_type = topics[self.body_topic]
        self.body_reader = graph.reader(self.body_topic, self.body_type, depth=4 * DEPTH_QUEUE,
                                        reliable=reliable)
        # every candidate depth stream is subscribed at once (its first message tells
        # whether it is depth), so no message published while another is awaited is lost
        for topic, msgtype in sorted(topics.items()):
            if msgtype in (IMAGE, COMPRESSED) and (depth_topic is None or topic == depth_topic):
                listing.first_reader(topic)
        self.depth_topic = listing.depth_topic(depth_topic)
        if self.depth_topic is None:
            raise ImportFailure(f"{domain_name}: no depth stream ({SUPPORTED}) published; "
                                f"{listing.listing()}")
        self.info_topic = listing.by_type(info_topic, (CAMERA_INFO,), "--camera-info-topic",
                                          near=self.depth_topic)
        if self.info_topic is None:
            raise ImportFailure(f"{domain_name}: no camera info (sensor_msgs/CameraInfo) "
                                f"published for the depth stream {self.depth_topic}; "
                                f"{listing.listing()}")
        self.depth_type = topics[self.depth_topic]
        self.name = f"{domain_name}: {self.depth_topic} + {self.body_topic}"
        self._where = f"{domain_name}: {self.depth_topic}"
        listing.keep_only(self.depth_topic)
        self.depth_reader, self._early = listing.first_reader(self.depth_topic)
        # camera info: drivers publish it with every frame (best effort), a latched
        # publisher (play, a static driver) once: one reader for each
        self.info_readers: list[RawReader] = [
            graph.reader(self.info_topic, CAMERA_INFO, wait=False, depth=1, reliable=False),
            graph.reader(self.info_topic, CAMERA_INFO, wait=False, depth=1, reliable=True,
                         transient_local=True)]
        self._bodies: collections.deque[tuple[int, np.ndarray]] = collections.deque(
            maxlen=BODY_BUFFER)
        self._pending: collections.deque[tuple[int, np.ndarray, int, int]] = collections.deque()
        self._stamps: collections.deque[int] = collections.deque(maxlen=PERIOD_WINDOW + 1)
        self._last_stamp: int | None = None
        self._period: float | None = None
        self._chosen_body: str | None = body_id
        self._info = self._wait_info(start_timeout_s)
        self.intrinsics = intrinsics_from_info(self._info, f"{domain_name}: {self.info_topic}")
        self._first_depth(start_timeout_s)

    # ------------------------------------------------------------------ set-up

    def _discover(self, depth: str | None, info: str | None, body: str | None,
                  timeout_s: float, domain_name: str) -> dict[str, str]:
        """Publications on the graph once every named topic is there and an unnamed one has
        a candidate of its type (then a short settle, for the rest to be discovered)."""
        deadline = time.monotonic() + timeout_s
        wanted = {"--depth-topic": (depth, (IMAGE, COMPRESSED)),
                  "--camera-info-topic": (info, (CAMERA_INFO,)),
                  "--body-topic": (body, (MARKERS, POSES))}

        def missing(topics: dict[str, str]) -> list[str]:
            out = []
            for flag, (name, types) in wanted.items():
                if name is not None and name not in topics:
                    out.append(f"{flag} {name}")
                elif name is None and not any(t in types for t in topics.values()):
                    out.append(f"a {' or '.join(types)} topic ({flag})")
            return out

        topics = self.graph.publications()
        while missing(topics) and time.monotonic() < deadline:
            time.sleep(0.02)
            topics = self.graph.publications()
        if not missing(topics):
            time.sleep(0.2)
            return self.graph.publications()
        seen = ", ".join(f"{t} ({m})" for t, m in sorted(topics.items())) or "none"
        raise ImportFailure(f"{domain_name}: no publisher of {'; '.join(missing(topics))} "
                            f"within {timeout_s:g} s (publications seen: {seen})")

    def _wait_info(self, timeout_s: float) -> Any:
        deadline = time.monotonic() + timeout_s
        while True:
            for r in self.info_readers:
                got = r.take(1)
                if got:
                    return deserialize(got[-1][0], CAMERA_INFO, self.graph.store)
            if time.monotonic() > deadline:
                raise ImportFailure(f"{self.name}: no camera info arrived on {self.info_topic} "
                                    f"within {timeout_s:g} s")
            time.sleep(0.005)

    def _first_depth(self, timeout_s: float) -> None:
        """Wait for the first depth frame and decode it (a wrong encoding is refused here,
        before the loop starts)."""
        deadline = time.monotonic() + timeout_s
        while not self._pending:
            left = deadline - time.monotonic()
            if left <= 0:
                raise ImportFailure(f"{self._where}: no depth frame arrived within "
                                    f"{timeout_s:g} s")
            self.graph.wait(min(left, 0.1))
            self._drain()

    # ------------------------------------------------------------------ streaming

    def _decode_depth(self, msg: Any) -> np.ndarray:
        if self.depth_type == COMPRESSED:
            return compressed_to_mm(msg, self._where)
        return image_to_mm(msg, self._where, self.depth_unit_m)

    def _body_frame(self, arrival_ns: int, msg: Any) -> tuple[int, np.ndarray] | None:
        """(stamp, joints (25, 3)) of one body message, through the import's readers: the
        stamp is the header's (a MarkerArray: its markers'), the arrival time without one;
        None for a MarkerArray without markers of a body."""
        where = f"{self.name}: {self.body_topic}"
        stamp = stamp_ns(msg, arrival_ns)  # as the bag reader gives them to the import
        if self.body_type == POSES:
            stream = pose_arrays([(stamp, msg)], where)
            return int(stream.stamps_ns[0]), stream.joints[0]
        ids = {str(int(m.id) // 100) for m in msg.markers if int(m.action) == 0}
        if not ids:
            return None
        if self._chosen_body is None:
            self._chosen_body = min(ids, key=int)
        body = self._chosen_body if self._chosen_body in ids else min(ids, key=int)
        stream = marker_arrays([(stamp, msg)], where, body)
        joints = stream.joints[0] if body == self._chosen_body else np.full((N_JOINTS, 3),
                                                                            np.nan)
        return int(stream.stamps_ns[0]), joints

    def _drain(self) -> None:
        """Take everything received; decode bodies into the buffer and depth into pending."""
        store = self.graph.store
        for cdr, _src, arrival in self.body_reader.take():
            body = self._body_frame(arrival, deserialize(cdr, self.body_type, store))
            if body is not None and (not self._bodies or body[0] > self._bodies[-1][0]):
                self._bodies.append(body)
        early, self._early = self._early, []
        for cdr, src, arrival in early + self.depth_reader.take():
            msg = deserialize(cdr, self.depth_type, store)
            stamp = stamp_ns(msg, arrival)
            last = self._pending[-1][0] if self._pending else self._last_stamp
            if last is not None and stamp <= last:  # late or out of order
                self.dropped_frames += 1
                continue
            depth = self._decode_depth(msg)
            if self.n_frames == 0 and not self._pending:
                h, w = depth.shape
                self.intrinsics = scaled_intrinsics(self.intrinsics, w, h, self._where)
            elif depth.shape != (self.intrinsics.height, self.intrinsics.width):
                raise SourceStopped(f"{self._where}: depth frame of {depth.shape[1]}x"
                                    f"{depth.shape[0]} after frames of "
                                    f"{self.intrinsics.width}x{self.intrinsics.height}")
            self._pending.append((stamp, depth, src, arrival))
            self._stamps.append(stamp)
            self._period = None

    def period_ns(self) -> float:
        """Median interval of the recent depth stamps (the nominal one before two frames),
        as :func:`pipeline.importers.matching.frame_period_ns` takes it over a recording."""
        if len(self._stamps) < 2:
            return 1e9 / self.fps
        if self._period is None:  # once per new depth frame, in Python: 30 ints
            st = list(self._stamps)
            self._period = float(statistics.median(b - a for a, b in pairwise(st)))
        return self._period

    def _ready(self, now_ns: int) -> Frame | None:
        """The oldest pending depth frame as a Frame, once its body match is decided."""
        if not self._pending:
            return None
        stamp, depth, src, arrival = self._pending[0]
        decided = bool(self._bodies) and self._bodies[-1][0] >= stamp
        if not decided and now_ns - arrival < self.body_wait_ns:
            return None
        self._pending.popleft()
        joints = np.full((N_JOINTS, 3), np.nan)
        if self._bodies:
            stamps = np.fromiter((s for s, _ in self._bodies), np.int64, len(self._bodies))
            i = int(nearest(np.array([stamp], np.int64), stamps, 0.5 * self.period_ns())[0])
            if i >= 0:
                joints = self._bodies[i][1]
        self._last_stamp = stamp
        # transport: the DDS source time of the depth message to its arrival
        self.last_stage_ns = {"transport": max(0, arrival - src)}
        self.last_arrival_ns = arrival
        return Frame(stamp, depth, joints)

    def frames(self) -> Iterator[Frame | NoFrame]:
        clock = time.perf_counter_ns
        last_frame = time.monotonic()
        interval = 1.0 / self.fps
        while self.max_frames is None or self.n_frames < self.max_frames:
            # what has arrived first (a body frame may decide the oldest depth frame's match)
            self._drain_or_stop()
            frame = self._ready(time.time_ns())
            waited = 0
            next_hold = self.hold_timeout_s  # seconds after the last frame
            while frame is None:
                elapsed = time.monotonic() - last_frame
                if elapsed >= self.timeout_s:
                    raise SourceStopped(f"{self._where}: no depth frame for "
                                        f"{self.timeout_s:g} s (publisher gone?)")
                if elapsed >= next_hold and self._last_stamp is not None:
                    self.last_wait_ns, waited = waited, 0
                    gap_ns = int(elapsed * 1e9)
                    yield NoFrame(self._last_stamp + gap_ns, gap_ns)
                    next_hold = max(next_hold + interval, time.monotonic() - last_frame)
                    continue
                hold_at = next_hold if self._last_stamp is not None else self.timeout_s
                left = min(self.timeout_s, hold_at) - elapsed
                t0 = clock()
                got = self._wait(min(left, self.body_wait_ns / 1e9 if self._pending else left))
                waited += clock() - t0
                if got:
                    self._drain_or_stop()
                frame = self._ready(time.time_ns())
            self.last_wait_ns = waited
            last_frame = time.monotonic()
            self.n_frames += 1
            yield frame

    def _wait(self, timeout_s: float) -> bool:
        """Until a reader has data or ``timeout_s`` passes (polled with ``busy_poll``)."""
        if not self.busy_poll:
            return self.graph.wait(timeout_s)
        deadline = time.perf_counter() + timeout_s
        while not self.graph.wait(0):
            if time.perf_counter() >= deadline:
                return False
        return True

    def _drain_or_stop(self) -> None:
        try:
            self._drain()
        except ImportFailure as exc:  # a bad message mid-stream: a clean stop
            raise SourceStopped(str(exc)) from None

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self.graph.close()
