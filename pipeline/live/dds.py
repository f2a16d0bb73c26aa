"""A ROS 2 graph over DDS without a ROS install: Cyclone DDS (the ``cyclonedds`` binding).

ROS 2's name mangling (:func:`dds_topic`, :func:`dds_type`) and classic CDR payloads as
rosbags serialises them; :class:`RawWriter` and :class:`RawReader` move CDR bytes past the
binding's Python serialiser; :func:`config_xml` and :func:`pin_sockets` keep the traffic on
one interface; :class:`Graph` is a participant with its readers and writers.

Method: docs/teleop.md, *DDS configuration*.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from functools import cache
from typing import TYPE_CHECKING, Any, Final
from xml.sax.saxutils import quoteattr

from study.errors import UserError

if TYPE_CHECKING:
    from cyclonedds.builtin import BuiltinDataReader
    from cyclonedds.qos import Qos
    from rosbags.typesys.store import Typestore

LOOPBACK: Final[str] = "127.0.0.1"
#: participants a host can hold with ParticipantIndex auto (each probes the others' ports)
MAX_PARTICIPANTS: Final[int] = 20
#: classic CDR, little endian: the encapsulation ROS 2 writes (rosbags' serialize_cdr too)
CDR_LE_HEADER: Final[bytes] = b"\x00\x01\x00\x00"


def dds_topic(ros_topic: str) -> str:
    """ROS 2 topic name -> DDS topic name (``/camera/depth`` -> ``rt/camera/depth``)."""
    name = ros_topic.strip()
    if not name.startswith("/"):
        name = "/" + name
    if len(name) < 2 or name.endswith("/") or "//" in name or " " in name:
        raise UserError(f"topic {ros_topic!r}: expected a ROS 2 topic name such as "
                        "/camera/depth/image_raw")
    return "rt" + name


def dds_type(ros_type: str) -> str:
    """ROS 2 type name -> DDS type name (``sensor_msgs/msg/Image`` ->
    ``sensor_msgs::msg::dds_::Image_``)."""
    pkg, kind, name = ros_type.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


def ros_topic(dds_name: str) -> str | None:
    """DDS topic name -> ROS 2 topic name (None for a topic that is not a ROS topic)."""
    return dds_name[2:] if dds_name.startswith("rt/") and len(dds_name) > 3 else None


def ros_type(dds_name: str) -> str | None:
    """DDS type name -> ROS 2 type name (None for a type that is not a ROS message)."""
    parts = dds_name.split("::")
    if len(parts) != 4 or parts[2] != "dds_" or not parts[3].endswith("_"):
        return None
    return f"{parts[0]}/{parts[1]}/{parts[3][:-1]}"


def config_xml(interface: str = LOOPBACK, peers: Sequence[str] = (LOOPBACK,)) -> str:
    """Cyclone DDS configuration: one interface, no multicast, unicast discovery of
    ``peers`` (addresses), automatic participant indices."""
    if not peers:
        raise UserError("DDS: at least one unicast peer address is needed (no multicast)")
    for p in peers:
        if not p or any(c.isspace() for c in p) or len(p) > 253:
            raise UserError(f"--dds-peer {p!r}: expected a host name or an IP address")
    peer_xml = "".join(f"<Peer address={quoteattr(p)}/>" for p in peers)
    return ("<CycloneDDS><Domain Id=\"any\"><General><Interfaces>"
            f"<NetworkInterface address={quoteattr(interface)}/></Interfaces>"
            "<AllowMulticast>false</AllowMulticast></General>"
            f"<Discovery><Peers>{peer_xml}</Peers><ParticipantIndex>auto</ParticipantIndex>"
            f"<MaxAutoParticipantIndex>{MAX_PARTICIPANTS}</MaxAutoParticipantIndex>"
            "</Discovery><Internal><SocketReceiveBufferSize min=\"default\" max=\"8MB\"/>"
            "</Internal></Domain></CycloneDDS>")


# ----------------------------------------------------------------------------- types

@cache
def typestore(store: str = "ROS2_HUMBLE") -> Typestore:
    """rosbags' typestore of a ROS 2 distribution (message classes, CDR (de)serialisers)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(getattr(Stores, store))


_BASE: Final[dict[str, str]] = {
    "bool": "bool", "byte": "uint8", "char": "uint8", "int8": "int8", "uint8": "uint8",
    "int16": "int16", "uint16": "uint16", "int32": "int32", "uint32": "uint32",
    "int64": "int64", "uint64": "uint64", "float32": "float32", "float64": "float64",
}


@cache
def idl_type(ros_type: str, store: str = "ROS2_HUMBLE") -> type:
    """An ``IdlStruct`` for ``ros_type`` (DDS name :func:`dds_type`), built from rosbags'
    field definitions, nested types included. Used for the topic's type (name, type
    object), never to serialise: samples travel as raw CDR."""
    from cyclonedds.idl import make_idl_struct
    from cyclonedds.idl import types as t
    from rosbags.typesys.store import Nodetype

    _, fields = typestore(store).fielddefs[ros_type]

    def py(node: tuple[Any, Any]) -> Any:
        kind, arg = node
        if kind == Nodetype.BASE:
            name, _bound = arg
            if name == "string":
                return str
            if name == "bool":
                return bool
            return getattr(t, _BASE[name])
        if kind == Nodetype.NAME:
            return idl_type(arg, store)
        if kind == Nodetype.ARRAY:
            sub, n = arg
            return t.array[py(sub), n]
        if kind == Nodetype.SEQUENCE:
            sub, bound = arg
            return t.sequence[py(sub), bound] if bound else t.sequence[py(sub)]
        raise TypeError(f"{ros_type}: field kind {kind} not supported")

    members = {name: py(node) for name, node in fields}
    if not members:  # an empty ROS message has one uint8 placeholder on the wire
        members = {"structure_needs_at_least_one_member": t.uint8}
    cls_name = ros_type.replace("/", "_")
    return make_idl_struct(cls_name, dds_type(ros_type), members)


def serialize(msg: Any, ros_type: str, store: str = "ROS2_HUMBLE") -> bytes:
    """CDR bytes of a rosbags message object (with the encapsulation header)."""
    return bytes(typestore(store).serialize_cdr(msg, ros_type))


def deserialize(cdr: bytes | memoryview, ros_type: str, store: str = "ROS2_HUMBLE") -> Any:
    """A rosbags message object from CDR bytes (as received or read from a bag)."""
    return typestore(store).deserialize_cdr(cdr, ros_type)


# ----------------------------------------------------------------------------- endpoints

def qos(reliable: bool, depth: int, transient_local: bool = False) -> Qos:
    """Reader/writer QoS: reliability, keep-last ``depth``, durability, classic CDR."""
    from cyclonedds.core import Policy
    from cyclonedds.qos import Qos
    from cyclonedds.util import duration

    rel = (Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100))
           if reliable else Policy.Reliability.BestEffort)
    dur = Policy.Durability.TransientLocal if transient_local else Policy.Durability.Volatile
    return Qos(rel, Policy.History.KeepLast(depth), dur,
               Policy.DataRepresentation(use_cdrv0_representation=True))


class RawWriter:
    """A DDS writer of one ROS 2 topic that publishes CDR bytes as they are."""

    def __init__(self, graph: Graph, ros_topic: str, ros_type: str, reliable: bool = True,
                 depth: int = 10, transient_local: bool = False) -> None:
        from cyclonedds.pub import DataWriter
        from cyclonedds.topic import Topic

        self.ros_topic, self.ros_type = ros_topic, ros_type
        self.topic = Topic(graph.participant, dds_topic(ros_topic),
                           idl_type(ros_type, graph.store))
        self.writer = DataWriter(graph.participant, self.topic,
                                 qos=qos(reliable, depth, transient_local))

    def write(self, cdr: bytes | memoryview, timestamp_ns: int | None = None) -> None:
        """Publish one CDR sample (padded to 4 bytes, as the binding pads its own)."""
        from cyclonedds._clayer import ddspy_write, ddspy_write_ts
        from cyclonedds.core import DDSException

        data = bytes(cdr)
        if len(data) % 4:
            data += b"\0" * (4 - len(data) % 4)
        ret = (ddspy_write(self.writer._ref, data) if timestamp_ns is None
               else ddspy_write_ts(self.writer._ref, data, int(timestamp_ns)))
        if ret < 0:
            raise DDSException(ret, f"writing {self.ros_topic}")

    def matched(self) -> int:
        """Number of readers currently matched."""
        return len(self.writer.get_matched_subscriptions())


class RawReader:
    """A DDS reader of one ROS 2 topic that returns each received sample's CDR bytes."""

    def __init__(self, graph: Graph, ros_topic: str, ros_type: str, reliable: bool = False,
                 depth: int = 10, transient_local: bool = False) -> None:
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic

        self.ros_topic, self.ros_type = ros_topic, ros_type
        self.topic = Topic(graph.participant, dds_topic(ros_topic),
                           idl_type(ros_type, graph.store))
        self.reader = DataReader(graph.participant, self.topic,
                                 qos=qos(reliable, depth, transient_local))
        self.mask = SampleState.Any | ViewState.Any | InstanceState.Any
        self.condition = ReadCondition(self.reader, SampleState.NotRead | ViewState.Any
                                       | InstanceState.Any)

    def take(self, n: int = 64) -> list[tuple[bytes, int, int]]:
        """Received samples, oldest first: (CDR bytes, DDS source time ns, arrival ns by
        ``time.time_ns()``, taken now)."""
        from cyclonedds._clayer import ddspy_take
        from cyclonedds.core import DDSException

        ret = ddspy_take(self.reader._ref, self.mask, n)
        now = time.time_ns()
        if isinstance(ret, int):
            raise DDSException(ret, f"reading {self.ros_topic}")
        return [(data, info.source_timestamp, now) for data, info in ret if info.valid_data]

    def matched(self) -> int:
        """Number of writers currently matched."""
        return len(self.reader.get_matched_publications())


def check_interface(address: str) -> None:
    """``address`` is one of this host's (else one line, before Cyclone DDS logs its own)."""
    import socket

    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind((address, 0))
    except (OSError, UnicodeError, ValueError):
        raise UserError(f"--dds-interface {address!r}: not an IPv4 address of this host "
                        "(127.0.0.1 for the loopback)") from None


def interface_device(address: str) -> str:
    """The name of the network device that holds IPv4 ``address`` (``lo`` for 127.0.0.1)."""
    import fcntl
    import socket
    import struct

    want = socket.inet_aton(address)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for _, name in socket.if_nameindex():
            try:
                got = fcntl.ioctl(s.fileno(), 0x8915,  # SIOCGIFADDR
                                  struct.pack("256s", name.encode()[:15]))[20:24]
            except OSError:
                continue
            if got == want:
                return name
    if address.startswith("127."):
        return "lo"
    raise UserError(f"--dds-interface {address}: no network device holds this address")


def pin_sockets(device: str) -> int:
    """Pin every UDP socket of this process bound to the wildcard address to ``device``
    (SO_BINDTODEVICE); the number pinned.

    Cyclone DDS binds its unicast receive sockets to INADDR_ANY whatever interface it is
    configured with (``ddsi_udp_create_conn``: ``bind_to_any`` for unicast receive), so
    with the configuration alone they would take datagrams from every network; pinned,
    they receive only what arrives on the configured interface's device.
    """
    import os
    import socket
    import sys

    if not sys.platform.startswith("linux"):
        raise UserError("DDS: restricting Cyclone DDS to one interface needs Linux "
                        "(SO_BINDTODEVICE)")
    opt = getattr(socket, "SO_BINDTODEVICE", 25)
    pinned = 0
    for entry in os.listdir("/proc/self/fd"):
        try:
            sock = socket.socket(fileno=os.dup(int(entry)))
        except (OSError, ValueError):
            continue
        try:
            if sock.type != socket.SOCK_DGRAM or sock.family not in (socket.AF_INET,
                                                                     socket.AF_INET6):
                continue
            host = sock.getsockname()[0]
            if host not in ("0.0.0.0", "::") or sock.getsockopt(socket.SOL_SOCKET, opt, 16
                                                                 ).strip(b"\0"):
                continue
            sock.setsockopt(socket.SOL_SOCKET, opt, device.encode())
            pinned += 1
        except OSError as exc:
            raise UserError(f"DDS: cannot restrict Cyclone DDS's sockets to {device} "
                            f"({exc.strerror})") from None
        finally:
            sock.close()
    return pinned


class Graph:
    """One DDS participant on a domain, configured by :func:`config_xml`.

    The configuration is given to the domain explicitly (``CYCLONEDDS_URI`` is not read),
    so the process never binds another interface than ``interface``.
    """

    def __init__(self, domain_id: int = 0, interface: str = LOOPBACK,
                 peers: Sequence[str] = (LOOPBACK,), store: str = "ROS2_HUMBLE") -> None:
        if not 0 <= int(domain_id) <= 232:
            raise UserError(f"--domain-id {domain_id}: expected a DDS domain id 0-232")
        try:
            from cyclonedds.core import DDSException, WaitSet
            from cyclonedds.domain import Domain, DomainParticipant
        except ImportError as exc:
            raise UserError(f"DDS: the cyclonedds package is not installed ({exc}); install "
                            "it with .venv/bin/pip install -c constraints.txt "
                            "cyclonedds==11.0.1") from None
        self.store = store
        check_interface(interface)
        device = interface_device(interface)
        try:
            self.domain = Domain(int(domain_id), config_xml(interface, peers))
            self.participant = DomainParticipant(int(domain_id))
        except DDSException as exc:
            raise UserError(f"DDS: cannot join domain {domain_id} on {interface} ({exc})"
                            ) from None
        try:
            pin_sockets(device)  # the receive sockets, created with the domain
        except UserError:
            self.close()
            raise
        self.waitset = WaitSet(self.participant)
        self._waited: list[RawReader] = []
        self._pubs: BuiltinDataReader | None = None
        self._topics: dict[str, str] = {}

    def writer(self, ros_topic: str, ros_type: str, **kw: Any) -> RawWriter:
        return RawWriter(self, ros_topic, ros_type, **kw)

    def reader(self, ros_topic: str, ros_type: str, wait: bool = True,
               **kw: Any) -> RawReader:
        """A reader; ``wait``: :meth:`wait` wakes when it has data."""
        r = RawReader(self, ros_topic, ros_type, **kw)
        if wait:
            self.waitset.attach(r.condition)
            self._waited.append(r)
        return r

    def drop(self, reader: RawReader) -> None:
        """Delete a reader of this graph (no longer waited on)."""
        if reader in self._waited:
            self.waitset.detach(reader.condition)
            self._waited.remove(reader)
        reader.condition.__del__()  # dds_delete, as in close()
        reader.reader.__del__()

    def wait(self, timeout_s: float) -> bool:
        """Block until a waited reader has unread data or ``timeout_s`` passes; True if data."""
        return self.waitset.wait(max(0, int(timeout_s * 1e9))) > 0

    def publications(self) -> dict[str, str]:
        """ROS topic -> ROS type of every publication discovered on the graph so far (a
        topic published with two types keeps the first)."""
        from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication

        if self._pubs is None:
            self._pubs = BuiltinDataReader(self.participant, BuiltinTopicDcpsPublication)
        for ep in self._pubs.take(N=256):
            topic = ros_topic(getattr(ep, "topic_name", None) or "")
            typ = ros_type(getattr(ep, "type_name", None) or "")
            if topic and typ:
                self._topics.setdefault(topic, typ)
        return dict(self._topics)

    def close(self) -> None:
        """Delete the participant (and with it every reader and writer)."""
        for r in self._waited:
            try:
                self.waitset.detach(r.condition)
            except Exception:  # noqa: BLE001 - closing anyway
                pass
        self._waited.clear()
        for name in ("waitset", "participant", "domain"):
            entity = getattr(self, name, None)
            if entity is not None:
                entity.__del__()  # dds_delete; idempotent, and the GC's call is a no-op
