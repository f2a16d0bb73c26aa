"""Play a recording onto a ROS 2 graph over DDS, as ``ros2 bag play`` does, without ROS.

``python -m pipeline play EPISODE.mcap|BAG... [--rate 1.0] [--loop] [--domain-id N]``
publishes every topic of an episode or of the bags ``pipeline import`` reads with its
original name and type, paced by the log times, and ``--body FILE`` a body file as a
PoseArray aligned with the depth stream (:class:`Player`). Writers are reliable; CameraInfo
topics are also latched (transient local), so a late subscriber still gets the camera info.

Method: docs/teleop.md, *Running live*.
"""

from __future__ import annotations

import argparse
import heapq
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

from pipeline.episode import TOPIC_JOINTS, EpisodeMessages
from pipeline.importers import ImportFailure
from pipeline.importers.assemble import ImportOptions, align_body, check_options
from pipeline.importers.bags import CAMERA_INFO, POSES, Bag, stamp_ns
from pipeline.importers.bodies import FORMATS, BodyStream, read_body_file
from pipeline.live.dds import LOOPBACK, Graph, RawWriter, dds_topic, serialize, typestore
from pipeline.teleop.sources import sleep_until
from study.errors import UserError

if TYPE_CHECKING:
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import Connection

#: longest wait any option may ask for (seconds); fastest playback
MAX_WAIT_S: Final[float] = 3600.0
MAX_RATE: Final[float] = 1000.0


def add_dds_arguments(p: argparse.ArgumentParser) -> None:
    """--domain-id, --dds-interface, --dds-peer (shared by play and teleop --live)."""
    p.add_argument("--domain-id", type=int, default=0, metavar="N",
                   help="DDS domain (ROS_DOMAIN_ID), 0-232 (default 0)")
    p.add_argument("--dds-interface", default=LOOPBACK, metavar="ADDR",
                   help="address of the one network interface DDS binds (default 127.0.0.1)")
    p.add_argument("--dds-peer", action="append", default=None, metavar="ADDR",
                   help="unicast discovery peer (repeatable; default 127.0.0.1); multicast is "
                        "off")


def open_graph(args: argparse.Namespace) -> Graph:
    return Graph(args.domain_id, args.dds_interface, args.dds_peer or [LOOPBACK])


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("recording", type=Path, nargs="+", metavar="EPISODE.mcap|BAG",
                   help="an episode, a ROS 2 bag or ROS 1 .bag files (several sources are "
                        "merged by topic, as import merges them)")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed factor (1.0)")
    p.add_argument("--loop", action="store_true", help="play again from the start, forever")
    p.add_argument("--wait-subscribers", type=float, default=0.0, metavar="S",
                   help="wait up to S seconds for subscribers before the first message")
    p.add_argument("--topics", nargs="+", default=None, metavar="TOPIC",
                   help="play only these topics")
    b = p.add_argument_group("a body file beside the recording (as import --body reads it)")
    b.add_argument("--body", type=Path, default=None, dest="body_file", metavar="BODY_FILE",
                   help="also publish this body file (Kinect v2 JSON, NTU .skeleton, k4abt "
                        "JSON) as a geometry_msgs/PoseArray")
    b.add_argument("--body-format", choices=FORMATS, default=None,
                   help="format of --body (default: by content)")
    b.add_argument("--body-id", default=None, help="which tracked body of --body")
    b.add_argument("--body-time-offset", default=None, metavar="SECONDS|start",
                   help="seconds added to the body stamps, or 'start' to align the first body "
                        "frame with the first depth frame (as import)")
    b.add_argument("--body-as", default=TOPIC_JOINTS, metavar="TOPIC",
                   help=f"topic of the body's PoseArray (default {TOPIC_JOINTS})")
    b.add_argument("--depth-topic", default=None, metavar="TOPIC",
                   help="the depth stream the body is aligned with (default: the one there "
                        "is, as import chooses)")
    add_dds_arguments(p)


#: one message to publish: (log time ns, order, topic, payload builder)
Item = tuple[int, int, str, Callable[[], bytes | memoryview]]


class Player:
    """The recording's messages in log-time order (sources merged), and one writer per topic.

    body: a body stream to publish beside the recording as a PoseArray on ``body_topic``,
    aligned with the first frame of the depth stream ``depth_topic`` (import's rules).
    """

    def __init__(self, paths: list[Path], graph: Graph, topics: list[str] | None = None,
                 body: BodyStream | None = None, body_topic: str = TOPIC_JOINTS,
                 body_offset: str | None = None, depth_topic: str | None = None) -> None:
        self.bag = Bag(paths)
        self.store_name = graph.store
        self.store = typestore(graph.store)
        wanted = self.bag.topics if topics is None else {
            t: self.bag.topics[t] for t in topics if t in self.bag.topics}
        if topics is not None and len(wanted) < len(topics):
            absent = [t for t in topics if t not in self.bag.topics]
            raise ImportFailure(f"{self.bag.name}: no topic {', '.join(absent)}; "
                                f"{self.bag.listing()}")
        self.writers: dict[str, RawWriter] = {}
        self.skipped: list[str] = []
        for topic, msgtype in sorted(wanted.items()):
            if self._ros2_type(msgtype) not in self.store.fielddefs:
                self.skipped.append(f"{topic} ({msgtype}) is not a standard ROS 2 type")
                continue
            try:
                dds_topic(topic)
            except UserError:  # ROS 1 allows names ROS 2 does not (spaces, for one)
                self.skipped.append(f"{topic!r} is not a ROS 2 topic name")
                continue
            latched = msgtype == CAMERA_INFO
            self.writers[topic] = graph.writer(topic, self._ros2_type(msgtype), reliable=True,
                                               depth=1 if latched else 16,
                                               transient_local=latched)
        self.body: list[tuple[int, BodyStream]] = []
        if body is not None:
            dds_topic(body_topic)  # a ROS 2 topic name, else one line
            if body_topic in self.writers:
                raise ImportFailure(f"--body-as {body_topic}: the recording has that topic")
            self.body = [self._aligned(body, body_offset, depth_topic)]
            self.writers[body_topic] = graph.writer(body_topic, POSES, reliable=True, depth=16)
        self.body_topic = body_topic
        if not self.writers:
            raise ImportFailure(f"{self.bag.name}: no topic with a standard ROS 2 type to "
                                f"play; {self.bag.listing()}")
        self._convert: dict[tuple[int, str], Callable[[bytes], bytes | memoryview]] = {}

    @staticmethod
    def _ros2_type(msgtype: str) -> str:
        from rosbags.convert.converter import STATIC_MSGTYPE_RENAMES

        return STATIC_MSGTYPE_RENAMES.get(msgtype, msgtype)

    def _aligned(self, body: BodyStream, offset: str | None,
                 depth_topic: str | None) -> tuple[int, BodyStream]:
        """(log time - stamp of the first depth frame, the body aligned as import aligns it
        with that frame): body messages are paced on the recording's log-time axis."""
        topic = self.bag.depth_topic(depth_topic)
        if topic is None:
            raise ImportFailure(f"{self.bag.name}: no depth stream to align --body with; "
                                f"{self.bag.listing()}")
        for reader in self.bag.readers:
            conns = [c for c in reader.connections if c.topic == topic]
            for conn, log_time, raw in reader.messages(connections=conns):
                first = stamp_ns(reader.deserialize(raw, conn.msgtype), log_time)
                return int(log_time) - first, align_body(body, first, offset)
        raise ImportFailure(f"{self.bag.name}: {topic} has no message to align --body with")

    def converter(self, k: int, reader: AnyReader, msgtype: str) -> Callable[[bytes], Any]:
        """Raw bytes of reader ``k``'s ``msgtype`` -> ROS 2 CDR: as stored (ROS 2), else
        rosbags' own ROS 1 -> ROS 2 migration (the one ``rosbags-convert`` applies)."""
        key = (k, msgtype)
        if key not in self._convert:
            if reader.is2:
                self._convert[key] = memoryview
            else:
                from rosbags.convert.converter import generate_message_converter

                self._convert[key] = generate_message_converter(
                    reader.typestore, self.store, msgtype, self._ros2_type(msgtype), {},
                    src_is2=False, dst_is2=True)
        return self._convert[key]

    def items(self) -> Iterator[Item]:
        """Every message of every source and the body, merged by log time."""
        streams: list[Iterator[Item]] = []
        for k, reader in enumerate(self.bag.readers):
            conns = [c for c in reader.connections if c.topic in self.writers]
            streams.append(self._reader_items(k, reader, conns))
        for shift, body in self.body:
            streams.append(self._body_items(shift, body))
        return heapq.merge(*streams, key=lambda item: (item[0], item[1]))

    def _reader_items(self, k: int, reader: AnyReader, conns: list[Connection]) -> Iterator[Item]:
        for n, (conn, log_time, raw) in enumerate(reader.messages(connections=conns)):
            convert = self.converter(k, reader, conn.msgtype)
            yield int(log_time), 2 * n, conn.topic, (lambda c=convert, r=raw: c(r))

    def _body_items(self, shift: int, body: BodyStream) -> Iterator[Item]:
        msgs = EpisodeMessages()
        for n, (stamp, joints) in enumerate(zip(body.stamps_ns.tolist(), body.joints,
                                                strict=True)):
            # before a depth frame of the same time, as a body tracker publishes
            yield stamp + shift, 2 * n - 1, self.body_topic, (
                lambda s=stamp, j=joints: serialize(msgs.pose_array(msgs.header(s), j), POSES,
                                                    self.store_name))

    def wait_subscribers(self, timeout_s: float) -> int:
        """Wait until some writer has a subscriber and no more join for 0.5 s (at most
        ``timeout_s``); the number of writers with one."""
        deadline = time.monotonic() + timeout_s
        n, since = 0, time.monotonic()
        while time.monotonic() < deadline:
            now = sum(w.matched() > 0 for w in self.writers.values())
            if now != n:
                n, since = now, time.monotonic()
            elif n > 0 and time.monotonic() - since > 0.5:
                break
            time.sleep(0.02)
        return n

    def play_once(self, rate: float) -> int:
        """Publish every message, paced by log time / ``rate``; the number published."""
        t_start, first = time.perf_counter_ns(), None
        n = 0
        try:
            for log_time, _, topic, payload in self.items():
                if first is None:
                    first = log_time
                data = payload()
                sleep_until(t_start + int((log_time - first) / rate))
                self.writers[topic].write(data)
                n += 1
        except ImportFailure:
            raise
        except Exception as exc:  # rosbags raises many types for a message it cannot read
            raise ImportFailure(f"{self.bag.name}: cannot play message {n + 1} "
                                f"({type(exc).__name__}: {exc})") from None
        return n

    def close(self) -> None:
        for w in self.writers.values():
            try:
                w.writer.wait_for_acks(int(1e9))  # reliable: let readers catch up
            except Exception:  # noqa: BLE001 - best effort on the way out
                pass
        self.bag.close()


def run(args: argparse.Namespace) -> int:
    if not 0 < args.rate <= MAX_RATE:  # NaN fails too
        raise UserError(f"--rate {args.rate!r}: expected a speed factor, more than 0 and at "
                        f"most {MAX_RATE:g}")
    if not 0 <= args.wait_subscribers <= MAX_WAIT_S:
        raise UserError(f"--wait-subscribers {args.wait_subscribers!r}: expected seconds, 0 "
                        f"to {MAX_WAIT_S:g}")
    body = None
    if args.body_file is not None:
        check_options(ImportOptions("play", "play", body_time_offset=args.body_time_offset))
        body = read_body_file(args.body_file, args.body_format, args.body_id)
    elif args.body_time_offset is not None or args.body_id is not None:
        raise UserError("--body-time-offset and --body-id belong to --body FILE")
    graph = open_graph(args)
    player: Player | None = None
    try:
        player = Player(args.recording, graph, args.topics, body=body, body_topic=args.body_as,
                        body_offset=args.body_time_offset, depth_topic=args.depth_topic)
        for s in player.skipped:
            print(f"warning: play: {s}; not published", file=sys.stderr)
        if args.wait_subscribers > 0:
            player.wait_subscribers(args.wait_subscribers)
        print(f"play: publishing {len(player.writers)} topics of {player.bag.name}",
              file=sys.stderr, flush=True)
        total = 0
        while True:
            total += player.play_once(args.rate)
            if not args.loop:
                break
        print(f"play: {player.bag.name}: {total} messages on {len(player.writers)} topics",
              file=sys.stderr)
    finally:
        if player is not None:
            player.close()
        graph.close()
    return 0
