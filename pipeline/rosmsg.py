"""ROS 2 message definitions (standard types only), small converters and a CDR bag writer.

The texts are the ``ros2msg`` schema encoding that MCAP readers need to decode CDR: the
type's own fields, then each dependency after a line of ``=`` and ``MSG: <type>``, as
``ros2 bag record`` writes them, so ``ros2 bag`` and Foxglove decode the bags unchanged.
"""

from __future__ import annotations

from functools import cache
from typing import IO, TYPE_CHECKING, Any, Final

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

_SEP: Final[str] = "=" * 80

_TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec"
_HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id"
_POINT = "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z"
_QUAT = "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1"
_POSE = ("MSG: geometry_msgs/Pose\ngeometry_msgs/Point position\n"
         "geometry_msgs/Quaternion orientation")
_ROI = ("MSG: sensor_msgs/RegionOfInterest\nuint32 x_offset\nuint32 y_offset\nuint32 height\n"
        "uint32 width\nbool do_rectify")


def _msgdef(body: str, *deps: str) -> str:
    return "\n".join([body, *[f"{_SEP}\n{d}" for d in deps]]) + "\n"


#: datatype -> message definition text
MSGDEFS: Final[dict[str, str]] = {
    "sensor_msgs/msg/Image": _msgdef(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
        "uint8 is_bigendian\nuint32 step\nuint8[] data", _HEADER, _TIME),
    "sensor_msgs/msg/CameraInfo": _msgdef(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\n"
        "float64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\n"
        "uint32 binning_y\nsensor_msgs/RegionOfInterest roi", _HEADER, _TIME, _ROI),
    "geometry_msgs/msg/PoseArray": _msgdef(
        "std_msgs/Header header\ngeometry_msgs/Pose[] poses", _HEADER, _TIME, _POSE, _POINT,
        _QUAT),
    "geometry_msgs/msg/PoseStamped": _msgdef(
        "std_msgs/Header header\ngeometry_msgs/Pose pose", _HEADER, _TIME, _POSE, _POINT, _QUAT),
    "sensor_msgs/msg/JointState": _msgdef(
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
        "float64[] effort", _HEADER, _TIME),
    "std_msgs/msg/UInt8": _msgdef("uint8 data"),
}


def stamp_ns(msg_stamp: Any) -> int:
    """builtin_interfaces/Time (decoded object) -> nanoseconds."""
    return int(msg_stamp.sec) * 1_000_000_000 + int(msg_stamp.nanosec)

# ----------------------------------------------------------------------------- writing

#: chunk compressions a :class:`CdrWriter` offers (MCAP's own)
COMPRESSIONS: Final[tuple[str, ...]] = ("zstd", "lz4", "none")


@cache
def _typestore() -> Typestore:
    """rosbags' ROS 2 typestore: the standard types of MSGDEFS with generated CDR encoders."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def types() -> Any:
    """Message classes by datatype, e.g. ``types()["sensor_msgs/msg/Image"](...)``."""
    return _typestore().types


def header_msg(ns: int, frame_id: str) -> Any:
    """std_msgs/Header message object (:func:`types`) stamped ``ns`` nanoseconds."""
    t = types()
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=sec,
                                                                          nanosec=nanosec),
                                    frame_id=frame_id)


def serialize(msg: Any, datatype: str) -> bytes | memoryview:
    """CDR bytes of a rosbags message object of ``datatype`` (one of MSGDEFS)."""
    return _typestore().serialize_cdr(msg, datatype)


class CdrWriter:
    """A ROS 2 MCAP bag writer: schemas from MSGDEFS, one channel per topic, CDR messages.

    Messages are rosbags message objects (:func:`types`), encoded by rosbags' generated
    serialisers rather than mcap-ros2-support's dynamic encoder, which walks every field in
    Python (1 ms for a 25-pose PoseArray against 0.1 ms; the bytes are the same, a test
    checks). compression: "zstd" (MCAP's default, level 3: about 2x smaller depth, 4 ms a
    512 x 424 frame), "lz4" or "none" (what ``ros2 bag record`` writes by default).
    """

    def __init__(self, output: IO[bytes], topics: dict[str, str], chunk_size: int,
                 compression: str = "zstd"):
        from mcap.writer import CompressionType, Writer

        if compression not in COMPRESSIONS:
            raise ValueError(f"compression must be one of {COMPRESSIONS}")
        self._writer = Writer(output, chunk_size=chunk_size,
                              compression=CompressionType[compression.upper()])
        self._writer.start(profile="ros2", library="pipeline.rosmsg")
        self._schemas = {t: self._writer.register_schema(t, "ros2msg", MSGDEFS[t].encode())
                         for t in sorted(set(topics.values()))}  # sorted: same bytes per run
        self._topics = dict(topics)
        self._channels: dict[str, int] = {}  # registered on a topic's first message

    def _channel(self, topic: str) -> int:
        if topic not in self._channels:
            self._channels[topic] = self._writer.register_channel(
                topic, "cdr", self._schemas[self._topics[topic]])
        return self._channels[topic]

    def add_metadata(self, name: str, record: dict[str, str]) -> None:
        self._writer.add_metadata(name, record)

    def write(self, topic: str, msg: Any, ns: int, sequence: int = 0) -> None:
        """Write ``msg`` on ``topic`` with log and publish time ``ns``."""
        self._writer.add_message(self._channel(topic), log_time=ns, publish_time=ns,
                                 data=serialize(msg, self._topics[topic]),
                                 sequence=sequence)

    def finish(self) -> None:
        self._writer.finish()
