"""ROS 1 and ROS 2 bags through ``rosbags`` (``AnyReader``: .bag, .db3, .mcap, folders).

Finds the depth, camera info, body and label topics by message type when the user names
none, and turns the library's errors into one-line :class:`ImportFailure` messages.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, Final

from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from pipeline.importers import ImportFailure
from pipeline.importers.depth import IMAGE_ENCODINGS, compressed_format

IMAGE: Final[str] = "sensor_msgs/msg/Image"
COMPRESSED: Final[str] = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO: Final[str] = "sensor_msgs/msg/CameraInfo"
MARKERS: Final[str] = "visualization_msgs/msg/MarkerArray"
POSES: Final[str] = "geometry_msgs/msg/PoseArray"
LABEL_TYPES: Final[tuple[str, ...]] = tuple(
    f"std_msgs/msg/{t}" for t in ("UInt8", "Int8", "UInt16", "Int16", "UInt32", "Int32",
                                  "Bool", "String"))


def _one_line(exc: BaseException) -> str:
    text = " ".join(ln.strip() for ln in str(exc).splitlines() if ln.strip())
    text = text if len(text) <= 160 else text[:157] + "..."
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def stamp_ns(msg: Any, log_time: int) -> int:
    """The message's header stamp in ns (its bag time when it has no header or a zero stamp)."""
    header = getattr(msg, "header", None)
    if header is None:
        return int(log_time)
    ns = int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
    return ns if ns > 0 else int(log_time)


def _reader_failure(paths: Sequence[Path], exc: BaseException) -> ImportFailure:
    """A one-line refusal for an unreadable bag: what was found and what to do, the
    library's words after a colon only where they help."""
    name = ", ".join(str(p) for p in paths)
    text = str(exc)
    if "index" in text.lower() and any(p.suffix.lower() == ".bag" for p in paths):
        return ImportFailure(f"{name}: bag index damaged or missing; repair it with "
                             f"`rosbag reindex FILE.bag` ({_one_line(exc)})")
    if "metadata" in text.lower() and any(p.is_dir() for p in paths):
        return ImportFailure(f"{name}: a folder is read as a ROS 2 bag, and it has no "
                             "metadata.yaml; give the bag's .mcap/.db3 file itself")
    return ImportFailure(f"{name}: not a readable ROS bag; give a ROS 1 .bag or a ROS 2 bag "
                         f"(.mcap, .db3 or its folder) ({_one_line(exc)})")


def _groups(paths: Sequence[Path]) -> list[list[Path]]:
    """The SOURCE files by reader: every ROS 1 ``.bag`` in one (a split recording), every
    ROS 2 bag (folder, .mcap, .db3) in another; a folder of ROS 1 bags is refused."""
    ros1 = [p for p in paths if p.suffix.lower() == ".bag" and not p.is_dir()]
    ros2 = [p for p in paths if p not in ros1]
    for p in ros2:
        if p.is_dir() and not (p / "metadata.yaml").is_file():
            bags = sorted(q.name for q in p.glob("*.bag"))
            if bags:
                raise ImportFailure(f"{p}: a folder is read as a ROS 2 bag, and this one holds "
                                    f"ROS 1 bags ({', '.join(bags[:3])}"
                                    f"{', ...' if len(bags) > 3 else ''}); give ROS 1 .bag "
                                    f"files one by one ({p}/*.bag)")
    return [g for g in (ros1, ros2) if g]


class Bag:
    """An open recording: one bag (possibly split over several files), or several bags
    merged by topic (ROS 1 ``.bag`` files and ROS 2 bags side by side, e.g. a second bag
    that carries the CameraInfo); a topic in several of them yields the messages of all."""

    def __init__(self, paths: Sequence[Path]):
        self.paths = [Path(p) for p in paths]
        self.name = ", ".join(str(p) for p in self.paths)
        for p in self.paths:
            if not p.exists():
                raise ImportFailure(f"{p}: no such file or folder")
        self.readers: list[AnyReader] = []
        self._read: dict[str, list[tuple[int, Any]]] = {}  # topic -> messages, see prefetch
        self._on_close: list[Callable[[], None]] = []
        try:
            for group in _groups(self.paths):
                try:
                    # the default typestore decodes ROS 2 .db3 bags that carry no message
                    # definitions
                    reader = AnyReader(group, default_typestore=get_typestore(Stores.LATEST))
                    reader.open()
                except ImportFailure:
                    raise
                except Exception as exc:  # rosbags raises many types for unreadable files
                    raise _reader_failure(group, exc) from None
                self.readers.append(reader)
        except ImportFailure:
            self.close()
            raise
        self.topics: dict[str, str] = {}
        for reader in self.readers:
            for c in reader.connections:
                known = self.topics.setdefault(c.topic, c.msgtype)
                if known != c.msgtype:
                    self.close()
                    raise ImportFailure(f"{self.name}: topic {c.topic} is a {known} in one "
                                        f"source and a {c.msgtype} in another; give the "
                                        "sources of one recording")

    def on_close(self, fn: Callable[[], None]) -> None:
        """Run ``fn`` when the bag is closed (the decoding threads of its depth frames)."""
        self._on_close.append(fn)

    def close(self) -> None:
        while self._on_close:
            self._on_close.pop()()
        self._read.clear()
        for reader in self.readers:
            reader.close()
        self.readers = []

    def prefetch(self, topics: Sequence[str]) -> None:
        """Decode ``topics`` in one pass over the bag, for :meth:`messages` to serve: a bag
        interleaves its topics in the same chunks, so each topic read on its own is a
        whole pass (the depth, then the body, then the labels)."""
        topics = [t for t in dict.fromkeys(topics) if t not in self._read]
        if not topics:
            return
        read: dict[str, list[tuple[int, Any]]] = {t: [] for t in topics}
        for topic, stamp, msg in self._decoded(topics):
            read[topic].append((stamp, msg))
        self._read.update(read)

    def _decoded(self, topics: Sequence[str]) -> Iterator[tuple[str, int, Any]]:
        """(topic, header stamp ns, decoded message) of ``topics`` in bag order (source by
        source); a message that does not decode is one :class:`ImportFailure` naming its
        topic."""
        topic = topics[0]
        try:
            for reader in self.readers:
                conns = [c for c in reader.connections if c.topic in topics]
                if not conns:
                    continue
                for conn, log_time, raw in reader.messages(connections=conns):
                    topic = conn.topic
                    msg = reader.deserialize(raw, conn.msgtype)
                    yield topic, stamp_ns(msg, log_time), msg
        except Exception as exc:
            raise ImportFailure(f"{self.name}: cannot decode {topic} ({_one_line(exc)})"
                                ) from None

    def __enter__(self) -> Bag:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def listing(self) -> str:
        """'topic (type), ...' of every topic, for error messages."""
        if not self.topics:
            return "the bag has no topics"
        items = [f"{t} ({m})" for t, m in sorted(self.topics.items())]
        more = f", and {len(items) - 30} more" if len(items) > 30 else ""
        return "topics: " + ", ".join(items[:30]) + more

    def messages(self, topic: str) -> Iterator[tuple[int, Any]]:
        """(header stamp ns, decoded message) of ``topic`` in bag order."""
        if topic in self._read:
            yield from self._read[topic]
            return
        for _, stamp, msg in self._decoded((topic,)):
            yield stamp, msg

    def first(self, topic: str) -> Any:
        for _, msg in self.messages(topic):
            return msg
        return None

    def named(self, topic: str, types: tuple[str, ...], option: str) -> str:
        """``topic`` checked to exist with one of ``types``."""
        if topic not in self.topics:
            raise ImportFailure(f"{self.name}: no topic {topic!r} ({option}); {self.listing()}")
        if self.topics[topic] not in types:
            raise ImportFailure(f"{self.name}: {option} {topic} is a {self.topics[topic]}, "
                                f"expected {' or '.join(types)}")
        return topic

    def depth_topic(self, requested: str | None) -> str | None:
        """The depth stream: the named one, else the one Image/CompressedImage topic that
        carries depth (by its first message's encoding); None when there is none."""
        if requested:
            return self.named(requested, (IMAGE, COMPRESSED), "--depth-topic")
        found = []
        for topic, msgtype in sorted(self.topics.items()):
            if msgtype not in (IMAGE, COMPRESSED):
                continue
            msg = self.first(topic)
            if msg is None:
                continue
            if msgtype == IMAGE and msg.encoding in IMAGE_ENCODINGS:
                found.append(topic)
            elif msgtype == COMPRESSED and compressed_format(msg.format) is not None:
                found.append(topic)
        if len(found) > 1:
            raise ImportFailure(f"{self.name}: several depth streams ({', '.join(found)}); "
                                "choose one with --depth-topic")
        return found[0] if found else None

    def by_type(self, requested: str | None, types: tuple[str, ...], option: str,
                near: str | None = None) -> str | None:
        """The named topic, else the one topic of ``types`` (the one sharing the longest
        namespace with ``near`` when there are several); None when there is none."""
        if requested:
            return self.named(requested, types, option)
        found = sorted(t for t, m in self.topics.items() if m in types)
        if len(found) > 1 and near is not None:
            shared = {t: _shared_prefix(t, near) for t in found}
            best = max(shared.values())
            found = [t for t in found if shared[t] == best]
        if len(found) > 1:
            raise ImportFailure(f"{self.name}: several {' / '.join(types)} topics "
                                f"({', '.join(found)}); choose one with {option}")
        return found[0] if found else None


def _shared_prefix(a: str, b: str) -> int:
    """Number of leading path segments two topic names share."""
    n = 0
    for x, y in zip(a.strip("/").split("/"), b.strip("/").split("/"), strict=False):
        if x != y:
            break
        n += 1
    return n
