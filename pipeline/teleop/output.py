"""Loop output as a ROS 2 MCAP bag with standard message types (docs/teleop.md).

:class:`TeleopBagWriter` writes per frame ``/teleop/gripper_target``, ``/teleop/mapped_target``
(PoseStamped, metres, ``base_link``), ``/teleop/gripper_command`` (JointState, rad) and
``/teleop/flags`` (UInt8) to a temporary file renamed into place when finished;
:func:`read_teleop_bag` reads a bag back into arrays (:class:`TeleopBag`).

Method: docs/teleop.md, *The output bag*.
"""

from __future__ import annotations

import contextlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import IO, Any, Final

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from pipeline import rosmsg
from pipeline.teleop.loop import Step
from pipeline.teleop.safety import Flag
from study.atomic import atomic_path
from study.errors import UserError

FORMAT: Final[str] = "tps-lrcn-teleop/teleop-output"
FORMAT_VERSION: Final[str] = "1.0"
METADATA_NAME: Final[str] = "teleop"

TOPIC_TARGET: Final[str] = "/teleop/gripper_target"
TOPIC_MAPPED: Final[str] = "/teleop/mapped_target"
TOPIC_GRIPPER: Final[str] = "/teleop/gripper_command"
TOPIC_FLAGS: Final[str] = "/teleop/flags"
TOPIC_TYPES: Final[dict[str, str]] = {
    TOPIC_TARGET: "geometry_msgs/msg/PoseStamped",
    TOPIC_MAPPED: "geometry_msgs/msg/PoseStamped",
    TOPIC_GRIPPER: "sensor_msgs/msg/JointState",
    TOPIC_FLAGS: "std_msgs/msg/UInt8",
}

#: Robot base frame of the URDF (pipeline/robot/vp6242.urdf).
BASE_FRAME: Final[str] = "base_link"
#: Gripper pointing down: tool z axis along -Z of the base, i.e. a half turn about base X
#: (geometry_msgs/Quaternion x, y, z, w).
POINTING_DOWN: Final[tuple[float, float, float, float]] = (1.0, 0.0, 0.0, 0.0)
#: Robotiq 2F-85 finger joint (ros-industrial robotiq_2f_85 URDF: ``finger_joint``, limits 0 .. 0.8
#: rad, 0 = fully open). The Robotiq register scale is 0 (open) .. 255 (closed); see docs/teleop.md.
FINGER_JOINT: Final[str] = "finger_joint"
FINGER_OPEN_RAD: Final[float] = 0.0
FINGER_CLOSED_RAD: Final[float] = 0.8


def pose_msg(ns: int, xyz: np.ndarray) -> Any:
    t = rosmsg.types()
    x, y, z, w = POINTING_DOWN
    return t["geometry_msgs/msg/PoseStamped"](
        header=rosmsg.header_msg(ns, BASE_FRAME),
        pose=t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=float(xyz[0]), y=float(xyz[1]),
                                                  z=float(xyz[2])),
            orientation=t["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w)))


def finger_msg(ns: int, position_rad: float) -> Any:
    return rosmsg.types()["sensor_msgs/msg/JointState"](
        header=rosmsg.header_msg(ns, BASE_FRAME), name=[FINGER_JOINT],
        position=np.array([position_rad]), velocity=np.zeros(0), effort=np.zeros(0))


class TeleopBagWriter:
    """Sink writing each :class:`~pipeline.teleop.loop.Step` to a ROS 2 bag, atomically.

    Use as a context manager; :meth:`finish` (or leaving the ``with`` block without an
    exception) closes the bag and renames it onto ``path``. An exception inside the block
    removes the temporary file and leaves ``path`` untouched.
    """

    stage = "write"

    def __init__(self, path: str | os.PathLike[str], meta: dict[str, str] | None = None,
                 chunk_size: int = 256 * 1024) -> None:
        self.path = Path(path)
        self.meta = dict(meta or {})
        self.chunk_size = chunk_size
        self._stack = contextlib.ExitStack()
        self._fh: IO[bytes] | None = None
        self._writer: rosmsg.CdrWriter | None = None
        self.n_written = 0

    def __enter__(self) -> TeleopBagWriter:
        tmp = self._stack.enter_context(atomic_path(self.path, suffix=".mcap"))
        self._fh = self._stack.enter_context(open(tmp, "wb"))
        # schemas in sorted order, so the same run writes the same bytes, as episodes do;
        # compression as mcap-ros2-support's writer had it (zstd)
        self._writer = rosmsg.CdrWriter(self._fh, TOPIC_TYPES, self.chunk_size)
        return self

    def write(self, step: Step) -> None:
        w, ns, seq = self._writer, step.stamp_ns, step.index
        if w is None:
            raise RuntimeError("TeleopBagWriter.write outside its with-block")
        if step.flags & Flag.NO_INPUT:  # a hold step, not a frame
            return
        if step.target is not None:
            w.write(TOPIC_TARGET, pose_msg(ns, step.target), ns, seq)
        if step.mapped is not None:
            w.write(TOPIC_MAPPED, pose_msg(ns, step.mapped), ns, seq)
        w.write(TOPIC_GRIPPER, finger_msg(ns, FINGER_CLOSED_RAD if step.closed else
                                       FINGER_OPEN_RAD), ns, seq)
        w.write(TOPIC_FLAGS, rosmsg.types()["std_msgs/msg/UInt8"](data=int(step.flags)), ns,
                seq)
        self.n_written += 1

    def finish(self, summary: dict[str, Any] | None = None) -> Path:
        """Add the ``teleop`` metadata (``meta`` + ``summary``), close and rename; the path."""
        if self._writer is None:
            raise RuntimeError("TeleopBagWriter.finish outside its with-block")
        record = {"format": FORMAT, "format_version": FORMAT_VERSION, **self.meta}
        for k, v in (summary or {}).items():
            record[k] = v if isinstance(v, str) else json.dumps(v)
        self._writer.add_metadata(METADATA_NAME, record)
        self._writer.finish()
        self._writer = None
        self._stack.close()
        return self.path

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is None and self._writer is not None:
            self.finish()
        else:
            self._stack.__exit__(exc_type, exc, tb)


# ----------------------------------------------------------------------------- reading

@dataclass
class TeleopBag:
    """A teleop output bag read back: per topic the stamps (ns) and values.

    target: (N, 3) metres; mapped: (M, 3); gripper: (K,) finger_joint rad; flags: (K,) uint8.
    ``types`` maps each topic to its schema name; ``meta`` is the ``teleop`` metadata.
    """

    meta: dict[str, str]
    types: dict[str, str]
    target_ns: np.ndarray
    target: np.ndarray
    target_frame_ids: set[str]
    orientations: set[tuple[float, float, float, float]]
    mapped_ns: np.ndarray
    mapped: np.ndarray
    gripper_ns: np.ndarray
    gripper: np.ndarray
    joint_names: set[tuple[str, ...]]
    flags_ns: np.ndarray
    flags: np.ndarray
    log_ns: dict[str, list[int]] = field(default_factory=dict)


def read_teleop_bag(path: str | os.PathLike[str]) -> TeleopBag:
    """Read a bag written by :class:`TeleopBagWriter` (any ROS 2 bag with these topics)."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such teleop output bag")
    stamps: dict[str, list[int]] = {t: [] for t in TOPIC_TYPES}
    log_ns: dict[str, list[int]] = {t: [] for t in TOPIC_TYPES}
    values: dict[str, list[Any]] = {t: [] for t in TOPIC_TYPES}
    frames: set[str] = set()
    quats: set[tuple[float, float, float, float]] = set()
    names: set[tuple[str, ...]] = set()
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        types = ({ch.topic: summary.schemas[ch.schema_id].name
                  for ch in summary.channels.values()} if summary else {})
        meta = next((dict(m.metadata) for m in reader.iter_metadata()
                     if m.name == METADATA_NAME), {})
        for _, channel, message, msg in reader.iter_decoded_messages(
                topics=list(TOPIC_TYPES), log_time_order=False):
            t = channel.topic
            log_ns[t].append(message.log_time)
            if t in (TOPIC_TARGET, TOPIC_MAPPED):
                stamps[t].append(rosmsg.stamp_ns(msg.header.stamp))
                p, q = msg.pose.position, msg.pose.orientation
                values[t].append((p.x, p.y, p.z))
                if t == TOPIC_TARGET:
                    frames.add(msg.header.frame_id)
                    quats.add((q.x, q.y, q.z, q.w))
            elif t == TOPIC_GRIPPER:
                stamps[t].append(rosmsg.stamp_ns(msg.header.stamp))
                names.add(tuple(msg.name))
                values[t].append(msg.position[0] if len(msg.position) else np.nan)
            else:
                stamps[t].append(message.log_time)
                values[t].append(msg.data)

    def pts(t: str) -> np.ndarray:
        return np.array(values[t], dtype=np.float64).reshape(-1, 3)

    return TeleopBag(
        meta=meta, types=types,
        target_ns=np.array(stamps[TOPIC_TARGET], dtype=np.int64), target=pts(TOPIC_TARGET),
        target_frame_ids=frames, orientations=quats,
        mapped_ns=np.array(stamps[TOPIC_MAPPED], dtype=np.int64), mapped=pts(TOPIC_MAPPED),
        gripper_ns=np.array(stamps[TOPIC_GRIPPER], dtype=np.int64),
        gripper=np.array(values[TOPIC_GRIPPER], dtype=np.float64), joint_names=names,
        flags_ns=np.array(stamps[TOPIC_FLAGS], dtype=np.int64),
        flags=np.array(values[TOPIC_FLAGS], dtype=np.uint8), log_ns=log_ns)
