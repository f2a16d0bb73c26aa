"""Play a recording onto a ROS 2 graph over DDS, as ``ros2 bag play`` does, without ROS.

``python -m pipeline play EPISODE.mcap|BAG [--rate 1.0] [--loop] [--domain-id N]`` publishes
every topic of an episode or a ROS 2 bag (.mcap, .db3, a bag folder: what ``pipeline
import`` reads) with its original topic name and type, the stored CDR bytes as they are,
paced by the messages' log times. Writers are reliable (as ``ros2 bag play``'s default);
CameraInfo topics are also latched (transient local), so a subscriber that joins after the
recording's single camera info still gets it. ``--wait-subscribers S`` waits up to S
seconds for subscribers before the first message (the DDS network: docs/teleop.md).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any, Final

from pipeline.importers import ImportFailure
from pipeline.importers.bags import CAMERA_INFO, Bag
from pipeline.live.dds import LOOPBACK, Graph, RawWriter, typestore
from pipeline.teleop.sources import sleep_until
from study.errors import UserError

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
                   help="an episode or a ROS 2 bag (several files of one split bag)")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed factor (1.0)")
    p.add_argument("--loop", action="store_true", help="play again from the start, forever")
    p.add_argument("--wait-subscribers", type=float, default=0.0, metavar="S",
                   help="wait up to S seconds for subscribers before the first message")
    p.add_argument("--topics", nargs="+", default=None, metavar="TOPIC",
                   help="play only these topics")
    add_dds_arguments(p)


class Player:
    """The recording's messages in log-time order, and one writer per topic."""

    def __init__(self, paths: list[Path], graph: Graph, topics: list[str] | None = None):
        self.bag = Bag(paths)
        if any(p.suffix.lower() == ".bag" for p in self.bag.paths):
            self.bag.close()
            raise ImportFailure(f"{self.bag.name}: a ROS 1 bag; play publishes ROS 2 bags and "
                                "episodes (CDR) only")
        store = typestore(graph.store)
        wanted = self.bag.topics if topics is None else {
            t: self.bag.topics[t] for t in topics if t in self.bag.topics}
        if topics is not None and len(wanted) < len(topics):
            absent = [t for t in topics if t not in self.bag.topics]
            raise ImportFailure(f"{self.bag.name}: no topic {', '.join(absent)}; "
                                f"{self.bag.listing()}")
        self.writers: dict[str, RawWriter] = {}
        self.skipped: list[str] = []
        for topic, msgtype in sorted(wanted.items()):
            if msgtype not in store.fielddefs:
                self.skipped.append(f"{topic} ({msgtype})")
                continue
            latched = msgtype == CAMERA_INFO
            self.writers[topic] = graph.writer(topic, msgtype, reliable=True,
                                               depth=1 if latched else 16,
                                               transient_local=latched)
        if not self.writers:
            raise ImportFailure(f"{self.bag.name}: no topic with a standard ROS 2 type to "
                                f"play; {self.bag.listing()}")
        readers = getattr(self.bag, "readers", None)
        self.reader = readers[0] if readers else self.bag.reader  # ROS 2: one reader
        self.conns = [c for c in self.reader.connections if c.topic in self.writers]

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
        for conn, log_time, raw in self.reader.messages(connections=self.conns):
            if first is None:
                first = log_time
            sleep_until(t_start + int((log_time - first) / rate))
            self.writers[conn.topic].write(raw)
            n += 1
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
    graph = open_graph(args)
    player: Any = None
    try:
        player = Player(args.recording, graph, args.topics)
        for s in player.skipped:
            print(f"warning: play: {s} is not a standard ROS 2 type; not published",
                  file=sys.stderr)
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
