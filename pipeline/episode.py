"""Episode format: ROS 2 MCAP bags with standard message types (docs/episode-format.md).

An episode is one continuous recording of one person. Frames are driven by the depth topic
(or, in a calibration session without depth, by the skeleton topic); the other topics are
matched to each frame by the nearest header stamp within half a frame period.

Reading validates everything a later stage relies on and raises :class:`EpisodeError`
(a :class:`~study.errors.UserError`) with one line saying what is wrong and where.
"""

from __future__ import annotations

import bisect
import contextlib
import dataclasses
import io
import os
import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Final

import lz4.frame
import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap_ros2._vendor.rosidl_adapter.parser import InvalidSpecification, InvalidValue
from mcap_ros2.decoder import DecoderFactory

from pipeline import rosmsg
from pipeline.kinect import KINECT_V2, N_JOINTS, Intrinsics
from study.atomic import atomic_path
from study.errors import UserError
from study.ids import check_id

if TYPE_CHECKING:
    from mcap.summary import Summary

#: Version of the episode format; readers accept the same major version (1.0: 512 x 424
#: only; 1.1: any depth resolution, the optional SDK hand-state topic).
FORMAT_VERSION: Final[str] = "1.1"
METADATA_NAME: Final[str] = "episode"

TOPIC_DEPTH: Final[str] = "/camera/depth/image_raw"
TOPIC_CAMERA_INFO: Final[str] = "/camera/depth/camera_info"
TOPIC_JOINTS: Final[str] = "/body/joints"
TOPIC_LABEL: Final[str] = "/hand_state/label"
TOPIC_KEYPOSE: Final[str] = "/calibration/keypose"
TOPIC_HAND_STATE: Final[str] = "/body/hand_state"

TOPIC_TYPES: Final[dict[str, str]] = {
    TOPIC_DEPTH: "sensor_msgs/msg/Image",
    TOPIC_CAMERA_INFO: "sensor_msgs/msg/CameraInfo",
    TOPIC_JOINTS: "geometry_msgs/msg/PoseArray",
    TOPIC_LABEL: "std_msgs/msg/UInt8",
    TOPIC_KEYPOSE: "std_msgs/msg/UInt8",
    TOPIC_HAND_STATE: "std_msgs/msg/UInt8",
}

#: Topics each kind of episode must contain.
REQUIRED_TOPICS: Final[dict[str, tuple[str, ...]]] = {
    "hands": (TOPIC_DEPTH, TOPIC_CAMERA_INFO, TOPIC_JOINTS),
    "calibration": (TOPIC_JOINTS, TOPIC_KEYPOSE),
}
DEPTH_ENCODINGS: Final[tuple[str, ...]] = ("16UC1", "32FC1")
#: Largest depth image side accepted, pixels: by the reader (camera info) and by every import
#: decoder before it decodes (raw image headers, PNG headers, .mkv streams).
MAX_SIDE: Final[int] = 8192
#: Frame rates an episode may declare (metadata ``fps``; ``import --fps``), frames per second.
MIN_FPS: Final[float] = 0.1
MAX_FPS: Final[float] = 1000.0
#: Stamps the writer accepts: 0 up to the int32 seconds of builtin_interfaces/Time, ns.
MAX_STAMP_NS: Final[int] = 2**31 * 1_000_000_000
#: Largest decompressed MCAP chunk read, bytes (a chunk holds at least one message; the
#: largest depth message, MAX_SIDE^2 32FC1, is 256 MiB).
MAX_CHUNK_BYTES: Final[int] = 1 << 30
FRAME_ID: Final[str] = "kinect_depth"

UNKNOWN: Final[int] = -1  # label / keypose / hand state of a frame without one
#: Kinect v2 SDK HandState codes, as the body tracker reports the right hand (TOPIC_HAND_STATE).
HAND_STATES: Final[tuple[str, ...]] = ("Unknown", "NotTracked", "Open", "Closed", "Lasso")
LABELS: Final[tuple[int, ...]] = (0, 1)  # /hand_state/label: 0 open, 1 closed
#: /calibration/keypose values: 0-15 hold keypose k, 16 the arm-stretch prompt (NA-PM)
PROMPTS: Final[range] = range(0, 17)


class EpisodeError(UserError):
    """An episode file that cannot be read as this format."""


@dataclass(frozen=True)
class EpisodeMeta:
    """Identity of an episode, stored as the MCAP metadata record ``episode``."""

    participant: str
    episode: str
    fps: float = 30.0
    kind: str = "hands"  # "hands" (depth + skeleton) or "calibration" (skeleton + prompts)
    generator: str = ""  # e.g. "pipeline.synth 0.1" for synthetic data, "" for real
    seed: int | None = None
    n_frames: int | None = None  # written up front so a salvage can say how many were lost
    extra: dict[str, str] = field(default_factory=dict)

    @property
    def key(self) -> str:
        """``<participant>_<episode>``, the file stem used everywhere."""
        return f"{self.participant}_{self.episode}"

    def to_record(self) -> dict[str, str]:
        rec = {"format_version": FORMAT_VERSION, "participant": self.participant,
               "episode": self.episode, "fps": repr(float(self.fps)), "kind": self.kind,
               "generator": self.generator}
        if self.seed is not None:
            rec["seed"] = str(self.seed)
        if self.n_frames is not None:
            rec["n_frames"] = str(self.n_frames)
        rec.update({f"x.{k}": str(v) for k, v in self.extra.items()})
        return rec

    @classmethod
    def from_record(cls, rec: dict[str, str], where: str) -> EpisodeMeta:
        version = rec.get("format_version")
        if version is None:
            raise EpisodeError(f"{where}: metadata 'episode' has no format_version")
        if version.split(".")[0] != FORMAT_VERSION.split(".")[0]:
            raise EpisodeError(f"{where}: episode format version {version} is not readable "
                               f"by this reader (expected {FORMAT_VERSION.split('.')[0]}.x)")
        for key in ("participant", "episode", "fps"):
            if key not in rec:
                raise EpisodeError(f"{where}: metadata 'episode' lacks {key!r}")
        try:
            fps = float(rec["fps"])
            seed = int(rec["seed"]) if rec.get("seed") else None
            n_frames = int(rec["n_frames"]) if rec.get("n_frames") else None
        except ValueError:
            raise EpisodeError(f"{where}: metadata 'episode' has a non-numeric fps, seed or "
                               "n_frames") from None
        if not MIN_FPS <= fps <= MAX_FPS:  # NaN fails too
            raise EpisodeError(f"{where}: metadata fps must be {MIN_FPS:g}-{MAX_FPS:g} frames "
                               f"per second, got {rec['fps']}")
        kind = rec.get("kind", "hands")
        if kind not in REQUIRED_TOPICS:
            raise EpisodeError(f"{where}: unknown episode kind {kind!r} "
                               f"(expected one of {', '.join(REQUIRED_TOPICS)})")
        try:
            participant = check_id("participant", rec["participant"])
            episode = check_id("episode", rec["episode"])
        except UserError as exc:
            raise EpisodeError(f"{where}: {exc}") from None
        extra = {k[2:]: v for k, v in rec.items() if k.startswith("x.")}
        return cls(participant, episode, fps, kind, rec.get("generator", ""), seed, n_frames,
                   extra)


@dataclass
class Frame:
    """One time step of an episode.

    depth_mm: (H, W) uint16 millimetres, 0 = no reading (None in skeleton-only sessions);
    H x W is the camera_info size (424 x 512 for Kinect v2).
    joints: (25, 3) float64 camera-space metres, Kinect JointType order, NaN = not tracked.
    label: 0 open, 1 closed, -1 unknown. keypose: prompted keypose index 0-15, -1 none.
    hand_state: the body tracker's own right-hand state (index into HAND_STATES), -1 none.
    """

    stamp_ns: int
    depth_mm: np.ndarray | None
    joints: np.ndarray
    label: int = UNKNOWN
    keypose: int = UNKNOWN
    hand_state: int = UNKNOWN


@dataclass
class Episode:
    """A whole episode in memory; arrays are stacked over the T frames.

    stamps_ns (T,) int64; depth_mm (T, H, W) uint16 or None (H x W = intrinsics' size);
    joints (T, 25, 3) float64; labels, keyposes, hand_states (T,) int8 (-1 where absent).
    """

    meta: EpisodeMeta
    stamps_ns: np.ndarray
    joints: np.ndarray
    depth_mm: np.ndarray | None = None
    labels: np.ndarray | None = None
    keyposes: np.ndarray | None = None
    intrinsics: Intrinsics = KINECT_V2
    hand_states: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.stamps_ns)

    def frames(self) -> Iterator[Frame]:
        for t in range(len(self)):
            yield Frame(int(self.stamps_ns[t]),
                        None if self.depth_mm is None else self.depth_mm[t],
                        self.joints[t],
                        UNKNOWN if self.labels is None else int(self.labels[t]),
                        UNKNOWN if self.keyposes is None else int(self.keyposes[t]),
                        UNKNOWN if self.hand_states is None else int(self.hand_states[t]))


# ----------------------------------------------------------------------------- writing

def check_episode(episode: Episode, where: str = "episode") -> None:
    """Raise :class:`EpisodeError` unless ``episode`` is what a reader would accept.

    The writer's side of the reader's rules: the metadata as :meth:`EpisodeMeta.from_record`
    checks it, strictly increasing stamps of 0 to 2^31 s, (T, 25, 3) joints without
    infinities, intrinsics of 1-MAX_SIDE pixels a side with a finite K, depth frames of the
    intrinsics' size, labels in {-1, 0, 1}, prompts in -1..16, SDK hand states in -1..4, and
    the streams the episode's kind requires.
    """
    meta = EpisodeMeta.from_record(episode.meta.to_record(), where)
    n = len(episode)
    stamps = np.asarray(episode.stamps_ns)
    if n == 0:
        raise EpisodeError(f"{where}: no frames")
    if stamps.ndim != 1 or not np.issubdtype(stamps.dtype, np.integer):
        raise EpisodeError(f"{where}: stamps_ns must be (T,) integer nanoseconds, got "
                           f"{stamps.dtype} {stamps.shape}")
    if (np.diff(stamps) <= 0).any():
        i = int(np.argmax(np.diff(stamps) <= 0)) + 1
        raise EpisodeError(f"{where}: stamps_ns go backwards or repeat at frame {i}")
    if stamps[0] < 0 or stamps[-1] >= MAX_STAMP_NS:
        raise EpisodeError(f"{where}: stamps_ns {int(stamps[0])}-{int(stamps[-1])} outside "
                           f"0-{MAX_STAMP_NS} ns (builtin_interfaces/Time: int32 seconds)")
    joints = np.asarray(episode.joints)
    if joints.shape != (n, N_JOINTS, 3):
        raise EpisodeError(f"{where}: joints have shape {joints.shape}, expected ({n}, "
                           f"{N_JOINTS}, 3) (Kinect v2 joints, metres)")
    if np.isinf(joints).any():
        raise EpisodeError(f"{where}: joints hold infinite coordinates (untracked joints "
                           "must be NaN)")
    if episode.depth_mm is not None:
        intr = episode.intrinsics
        k = (intr.fx, intr.fy, intr.cx, intr.cy)
        if not (0 < intr.width <= MAX_SIDE and 0 < intr.height <= MAX_SIDE):
            raise EpisodeError(f"{where}: intrinsics are {intr.width}x{intr.height}, expected "
                               f"1-{MAX_SIDE} pixels a side")
        if not (np.all(np.isfinite(k)) and intr.fx > 0 and intr.fy > 0):
            raise EpisodeError(f"{where}: intrinsics are not a valid pinhole camera "
                               f"(fx, fy, cx, cy = {k})")
        depth = episode.depth_mm
        if depth.dtype != np.uint16 or depth.shape != (n, intr.height, intr.width):
            raise EpisodeError(f"{where}: depth_mm is {depth.dtype} {depth.shape}, expected "
                               f"uint16 ({n}, {intr.height}, {intr.width}) millimetres")
    for name, values, allowed in (("labels", episode.labels, LABELS),
                                  ("keyposes", episode.keyposes, tuple(PROMPTS)),
                                  ("hand_states", episode.hand_states,
                                   tuple(range(len(HAND_STATES))))):
        if values is None:
            continue
        arr = np.asarray(values)
        if arr.shape != (n,):
            raise EpisodeError(f"{where}: {name} have shape {arr.shape}, expected ({n},)")
        bad = sorted(set(arr[(arr != UNKNOWN) & ~np.isin(arr, allowed)].tolist()))
        if bad:
            raise EpisodeError(f"{where}: {name} value(s) {bad[:5]}; expected {UNKNOWN} "
                               f"(none) or {allowed[0]}-{allowed[-1]}")
    streams = {TOPIC_DEPTH: episode.depth_mm is not None, TOPIC_CAMERA_INFO:
               episode.depth_mm is not None, TOPIC_JOINTS: True,
               TOPIC_KEYPOSE: episode.keyposes is not None and (episode.keyposes != UNKNOWN).any()}
    missing = [t for t in REQUIRED_TOPICS[meta.kind] if not streams[t]]
    if missing:
        raise EpisodeError(f"{where}: a {meta.kind!r} episode needs {', '.join(missing)}")


def write_episode(path: str | os.PathLike[str], episode: Episode,
                  depth_encoding: str = "16UC1", chunk_size: int = 4 * 1024 * 1024,
                  compression: str = "zstd") -> Path:
    """Write ``episode`` as a ROS 2 MCAP bag at ``path`` (atomically); returns the path.

    ``depth_encoding`` is "16UC1" (millimetres) or "32FC1" (metres, 0 = no reading).
    ``compression`` is the chunk compression (:data:`pipeline.rosmsg.COMPRESSIONS`; readers
    accept all). The episode is validated first (:func:`check_episode`): an invalid one
    raises :class:`EpisodeError` and nothing is written.
    """
    if depth_encoding not in DEPTH_ENCODINGS:
        raise ValueError(f"depth_encoding must be one of {DEPTH_ENCODINGS}")
    path = Path(path)
    check_episode(episode, str(path))  # nothing a reader would refuse is written
    meta = episode.meta
    if meta.n_frames is None:
        meta = EpisodeMeta(**{**meta.__dict__, "n_frames": len(episode)})
    msgs = EpisodeMessages()
    with atomic_path(path, suffix=".mcap") as tmp, open(tmp, "wb") as fh:
        writer = rosmsg.CdrWriter(fh, TOPIC_TYPES, chunk_size, compression)
        writer.add_metadata(METADATA_NAME, meta.to_record())
        if episode.depth_mm is not None:
            ns0 = int(episode.stamps_ns[0])
            writer.write(TOPIC_CAMERA_INFO, msgs.camera_info(episode.intrinsics, ns0), ns0)
        for t, frame in enumerate(episode.frames()):
            ns = frame.stamp_ns
            hdr = msgs.header(ns)
            writer.write(TOPIC_JOINTS, msgs.pose_array(hdr, frame.joints), ns, t)
            if episode.labels is not None and frame.label != UNKNOWN:
                writer.write(TOPIC_LABEL, msgs.uint8(frame.label), ns, t)
            if episode.keyposes is not None and frame.keypose != UNKNOWN:
                writer.write(TOPIC_KEYPOSE, msgs.uint8(frame.keypose), ns, t)
            if episode.hand_states is not None and frame.hand_state != UNKNOWN:
                writer.write(TOPIC_HAND_STATE, msgs.uint8(frame.hand_state), ns, t)
            if frame.depth_mm is not None:
                writer.write(TOPIC_DEPTH, msgs.image(hdr, frame.depth_mm, depth_encoding),
                             ns, t)
        writer.finish()
    return path


class EpisodeMessages:
    """Builds the episode's messages as rosbags message objects (:func:`rosmsg.types`)."""

    def __init__(self) -> None:
        self.t = rosmsg.types()
        self._identity = self.t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)

    def header(self, ns: int) -> Any:
        return rosmsg.header_msg(ns, FRAME_ID)

    def pose_array(self, hdr: Any, joints: np.ndarray) -> Any:
        """joints: (25, 3) float metres (NaN = not tracked) -> PoseArray, identity rotations."""
        point, pose = self.t["geometry_msgs/msg/Point"], self.t["geometry_msgs/msg/Pose"]
        return self.t["geometry_msgs/msg/PoseArray"](header=hdr, poses=[
            pose(position=point(x=x, y=y, z=z), orientation=self._identity)
            for x, y, z in np.asarray(joints, np.float64).tolist()])

    def uint8(self, value: int) -> Any:
        return self.t["std_msgs/msg/UInt8"](data=int(value))

    def image(self, hdr: Any, depth_mm: np.ndarray, encoding: str) -> Any:
        """depth_mm: (H, W) mm -> Image of ``encoding`` (16UC1 mm or 32FC1 m)."""
        h, w = depth_mm.shape
        if encoding == "16UC1":
            data, step = np.ascontiguousarray(depth_mm, dtype="<u2"), 2 * w
        else:
            data, step = depth_mm.astype("<f4") / np.float32(1000.0), 4 * w
        return self.t["sensor_msgs/msg/Image"](
            header=hdr, height=h, width=w, encoding=encoding, is_bigendian=0, step=step,
            data=data.reshape(-1).view(np.uint8))

    def camera_info(self, intr: Intrinsics, ns: int) -> Any:
        k = intr.k_matrix()
        return self.t["sensor_msgs/msg/CameraInfo"](
            header=self.header(ns), height=intr.height, width=intr.width,
            distortion_model="plumb_bob", d=np.zeros(5), k=np.array(k, np.float64),
            r=np.eye(3).reshape(-1),
            p=np.array([k[0], 0.0, k[2], 0.0, 0.0, k[4], k[5], 0.0, 0.0, 0.0, 1.0, 0.0]),
            binning_x=0, binning_y=0,
            roi=self.t["sensor_msgs/msg/RegionOfInterest"](
                x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))


# ----------------------------------------------------------------------------- reading

@dataclass
class EpisodeReader:
    """Validating, streaming reader of one episode file.

    ``open_episode(path)`` checks the file's header, metadata and topics up front;
    :meth:`frames` then decodes the messages in one linear pass with CRC checks.

    salvage: accept a truncated or corrupt file and yield the frames of its complete chunks;
    ``frames_lost`` tells afterwards how many were lost (None if the total is unknown).
    """

    path: Path
    meta: EpisodeMeta
    intrinsics: Intrinsics | None
    topics: dict[str, str]
    damage: str | None = None  # why the file is damaged, None if it is intact
    salvage: bool = False
    frames_read: int = 0

    @property
    def frames_lost(self) -> int | None:
        if self.meta.n_frames is None:
            return None
        return max(self.meta.n_frames - self.frames_read, 0)

    def frames(self) -> Iterator[Frame]:
        """Decode and validate every frame, in time order."""
        kind = self.meta.kind
        driver = TOPIC_DEPTH if TOPIC_DEPTH in self.topics else TOPIC_JOINTS
        if kind == "hands" and driver != TOPIC_DEPTH:
            raise EpisodeError(f"{self.path}: no {TOPIC_DEPTH} topic")
        tol = int(0.5e9 / self.meta.fps)
        # only topics the file has: waiting for an absent one would buffer the whole episode
        side: dict[str, _Track] = {t: _Track() for t in (TOPIC_JOINTS, TOPIC_LABEL,
                                                         TOPIC_KEYPOSE, TOPIC_HAND_STATE)
                                   if t != driver and t in self.topics}
        # a side topic that stops early must not hold frames back either: a frame is complete
        # once the driver is this far past it (side data later than that counts as missing)
        max_wait = int(1e9)
        pending: list[tuple[int, Any]] = []
        last_stamp: dict[str, int] = {}
        for topic, stamp, value in self._decoded():
            prev = last_stamp.get(topic)
            if prev is not None and stamp <= prev:
                raise EpisodeError(f"{self.path}: timestamps on {topic} go backwards or repeat "
                                   f"at t={stamp / 1e9:.6f}s (previous {prev / 1e9:.6f}s)")
            last_stamp[topic] = stamp
            if topic == driver:
                pending.append((stamp, value))
            elif topic in side:
                side[topic].add(stamp, value)
            # a driver frame is complete once every side topic has moved past it
            while pending and (stamp - pending[0][0] > max_wait or all(
                    tr.passed(pending[0][0] + tol) for tr in side.values())):
                yield self._frame(*pending.pop(0), side, tol, driver)
        for item in pending:
            yield self._frame(*item, side, tol, driver)

    def _frame(self, stamp: int, value: np.ndarray, side: dict[str, _Track], tol: int,
               driver: str) -> Frame:
        self.frames_read += 1
        if driver == TOPIC_DEPTH:
            joints = side[TOPIC_JOINTS].nearest(stamp, tol) if TOPIC_JOINTS in side else None
            depth = value
            if joints is None:
                joints = np.full((N_JOINTS, 3), np.nan)
        else:
            depth, joints = None, value
        label = side[TOPIC_LABEL].nearest(stamp, tol) if TOPIC_LABEL in side else None
        keypose = side[TOPIC_KEYPOSE].nearest(stamp, tol) if TOPIC_KEYPOSE in side else None
        state = side[TOPIC_HAND_STATE].nearest(stamp, tol) if TOPIC_HAND_STATE in side else None
        return Frame(stamp, depth, joints, UNKNOWN if label is None else label,
                     UNKNOWN if keypose is None else keypose,
                     UNKNOWN if state is None else state)

    def _decoded(self) -> Iterator[tuple[str, int, Any]]:
        """(topic, header stamp ns, decoded value) in file order, one linear CRC-checked pass."""
        factory = DecoderFactory()
        decoders: dict[int, Any] = {}
        wanted = set(TOPIC_TYPES) - {TOPIC_CAMERA_INFO}
        scan = _LinearPass(self.path)
        try:
            for channel, record in scan.messages():
                if channel.topic not in wanted:
                    continue
                dec = decoders.get(channel.id)
                if dec is None:
                    try:
                        dec = _decoder(factory, channel, scan.schemas.get(channel.schema_id))
                    except _Damaged as exc:
                        raise EpisodeError(f"{self.path}: corrupt MCAP: the schema of "
                                           f"{channel.topic} does not parse ({exc})") from None
                    if dec is None:
                        raise EpisodeError(f"{self.path}: cannot decode {channel.topic} "
                                           f"(encoding {channel.message_encoding!r})")
                    decoders[channel.id] = dec
                at = f"{channel.topic} at t={record.log_time / 1e9:.6f}s"
                try:
                    msg = dec(record.data)
                except _DECODE_ERRORS as exc:  # malformed CDR for its own schema
                    raise EpisodeError(f"{self.path}: message on {at} does not decode as "
                                       f"{TOPIC_TYPES[channel.topic]} ({_describe(exc)})"
                                       ) from None
                try:
                    stamp, value = self._convert(channel.topic, msg, record.log_time)
                except _DECODE_ERRORS as exc:  # a schema without the type's fields
                    raise EpisodeError(f"{self.path}: message on {at} does not hold the fields "
                                       f"of {TOPIC_TYPES[channel.topic]} ({_describe(exc)})"
                                       ) from None
                yield channel.topic, stamp, value
        except _Damaged as damaged:
            if not self.salvage:
                raise EpisodeError(
                    f"{self.path}: corrupt MCAP ({damaged}); {self.frames_read} frames could "
                    "be recovered; rerun with --salvage to ingest them") from None
            self.damage = self.damage or str(damaged)

    def _convert(self, topic: str, msg: Any, log_time: int) -> tuple[int, np.ndarray | int]:
        if topic == TOPIC_DEPTH:
            return rosmsg.stamp_ns(msg.header.stamp), self._depth(msg)
        if topic == TOPIC_JOINTS:
            return rosmsg.stamp_ns(msg.header.stamp), self._joints(msg)
        # std_msgs/UInt8 carries no header: its log time is the frame stamp
        value = int(msg.data)
        allowed = {TOPIC_LABEL: LABELS, TOPIC_KEYPOSE: PROMPTS}.get(topic,
                                                                   range(len(HAND_STATES)))
        if value not in allowed:
            raise EpisodeError(f"{self.path}: {topic} = {value} at t={log_time / 1e9:.6f}s; "
                               f"expected {allowed[0]}-{allowed[-1]}")
        return log_time, value

    def _depth(self, msg: Any) -> np.ndarray:
        where = f"{self.path}: {TOPIC_DEPTH}"
        if msg.encoding not in DEPTH_ENCODINGS:
            raise EpisodeError(f"{where}: encoding {msg.encoding!r} is not supported "
                               f"(expected 16UC1 millimetres or 32FC1 metres)")
        intr = self.intrinsics
        if intr is not None and (msg.width, msg.height) != (intr.width, intr.height):
            raise EpisodeError(f"{where}: image is {msg.width}x{msg.height}, expected "
                               f"{intr.width}x{intr.height} (the size in camera_info)")
        itemsize = 2 if msg.encoding == "16UC1" else 4
        if msg.step != msg.width * itemsize or len(msg.data) != msg.step * msg.height:
            raise EpisodeError(f"{where}: data length {len(msg.data)} does not match "
                               f"{msg.height} rows of step {msg.step}")
        order = ">" if msg.is_bigendian else "<"
        if msg.encoding == "16UC1":
            arr = np.frombuffer(msg.data, dtype=f"{order}u2").reshape(msg.height, msg.width)
            return arr if order == "<" else arr.astype("<u2")
        metres = np.frombuffer(msg.data, dtype=f"{order}f4").reshape(msg.height, msg.width)
        mm = np.nan_to_num(metres, nan=0.0, posinf=0.0, neginf=0.0) * 1000.0
        return np.clip(np.rint(mm), 0, 65535).astype(np.uint16)

    def _joints(self, msg: Any) -> np.ndarray:
        if len(msg.poses) != N_JOINTS:
            raise EpisodeError(f"{self.path}: {TOPIC_JOINTS} has {len(msg.poses)} poses, "
                               f"expected {N_JOINTS} Kinect v2 joints")
        joints = np.array([(p.position.x, p.position.y, p.position.z) for p in msg.poses],
                          dtype=np.float64)
        if np.isinf(joints).any():
            raise EpisodeError(f"{self.path}: {TOPIC_JOINTS} holds infinite coordinates "
                               "(untracked joints must be NaN)")
        return joints


def _describe(exc: BaseException) -> str:
    if isinstance(exc, MemoryError):  # a damaged length field, read as gigabytes
        return "a record length beyond the end of the file"
    if isinstance(exc, struct.error | EOFError | EndOfFile):
        return "a record cut short: the file ends inside it or one of its lengths is damaged"
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


class _Track:
    """Stamped values of one side topic, for nearest-stamp matching."""

    def __init__(self) -> None:
        self.stamps: list[int] = []
        self.values: list[Any] = []

    def add(self, stamp: int, value: np.ndarray | int) -> None:
        self.stamps.append(stamp)
        self.values.append(value)

    def passed(self, stamp: int) -> bool:
        return bool(self.stamps) and self.stamps[-1] > stamp

    def nearest(self, stamp: int, tol: int) -> Any:
        i = bisect.bisect_left(self.stamps, stamp)
        best = None
        for j in (i - 1, i):
            if 0 <= j < len(self.stamps) and abs(self.stamps[j] - stamp) <= tol:
                if best is None or abs(self.stamps[j] - stamp) < abs(self.stamps[best] - stamp):
                    best = j
        return None if best is None else self.values[best]


def open_episode(path: str | os.PathLike[str], salvage: bool = False,
                 kind: str | None = None) -> EpisodeReader:
    """Check an episode file's header, metadata and topics; return its streaming reader.

    kind: require this episode kind ("hands" or "calibration"); None accepts the file's own.
    A damaged file is refused (saying how many frames could be recovered) unless
    ``salvage`` is set. Raises :class:`EpisodeError` for anything unreadable.
    """
    path = Path(path)
    if not path.is_file():
        raise EpisodeError(f"{path}: no such episode file")
    if path.stat().st_size == 0:
        raise EpisodeError(f"{path}: empty file (expected a ROS 2 MCAP episode)")
    try:
        with open(path, "rb") as fh:
            magic = fh.read(8)
    except OSError as exc:
        raise EpisodeError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if magic != b"\x89MCAP0\r\n":
        raise EpisodeError(f"{path}: not an MCAP file (bad magic bytes)")
    try:
        meta_rec, topics, info, damage = _read_summary(path)
    except (_Damaged, OSError, *_PARSE_ERRORS) as exc:  # an unusable summary: read the records
        meta_rec, topics, info, n_ok, damage = _scan(path, exc)
        if not salvage:
            raise EpisodeError(f"{path}: truncated or corrupt MCAP ({damage}); {n_ok} frames "
                               "could be recovered; rerun with --salvage to ingest them") from None
    if meta_rec is None:
        raise EpisodeError(f"{path}: no '{METADATA_NAME}' metadata record; not an episode of "
                           f"this format (version {FORMAT_VERSION})")
    meta = EpisodeMeta.from_record(meta_rec, str(path))
    if kind is not None and meta.kind != kind:
        raise EpisodeError(f"{path}: is a {meta.kind!r} episode, expected a {kind!r} episode")
    for topic in REQUIRED_TOPICS[meta.kind]:
        if topic not in topics:
            raise EpisodeError(f"{path}: lacks the {topic} topic ({TOPIC_TYPES[topic]}) that a "
                               f"{meta.kind!r} episode needs")
    for topic, type_name in topics.items():
        if topic in TOPIC_TYPES and type_name != TOPIC_TYPES[topic]:
            raise EpisodeError(f"{path}: topic {topic} has type {type_name}, expected "
                               f"{TOPIC_TYPES[topic]}")
    intr = None
    if TOPIC_DEPTH in topics:
        if info is None:
            raise EpisodeError(f"{path}: no {TOPIC_CAMERA_INFO} message to project joints with")
        intr = _intrinsics(info, path)
    return EpisodeReader(path, meta, intr, topics, damage, salvage)


def read_episode(path: str | os.PathLike[str], salvage: bool = False,
                 kind: str | None = None) -> Episode:
    """Read a whole episode into memory (see :func:`open_episode` for the checks)."""
    reader = open_episode(path, salvage=salvage, kind=kind)
    frames = list(reader.frames())
    if not frames:
        raise EpisodeError(f"{reader.path}: holds no frames")
    has_depth = frames[0].depth_mm is not None
    return Episode(
        meta=reader.meta,
        stamps_ns=np.array([f.stamp_ns for f in frames], dtype=np.int64),
        joints=np.stack([f.joints for f in frames]),
        depth_mm=np.stack([f.depth_mm for f in frames]) if has_depth else None,
        labels=np.array([f.label for f in frames], dtype=np.int8),
        keyposes=np.array([f.keypose for f in frames], dtype=np.int8),
        intrinsics=reader.intrinsics or KINECT_V2,
        hand_states=(np.array([f.hand_state for f in frames], dtype=np.int8)
                     if TOPIC_HAND_STATE in reader.topics else None),
    )


def _read_summary(path: Path) -> tuple[dict[str, str] | None, dict[str, str], Any, None]:
    """Metadata, topic -> type and camera info of an intact file, via its summary section."""
    size = path.stat().st_size
    with open(path, "rb") as fh:
        reader = SeekingReader(fh, validate_crcs=True, record_size_limit=size)
        header = reader.get_header()
        summary = reader.get_summary()
        if summary is None:
            raise McapError("no summary section")
        if header.profile != "ros2":
            raise EpisodeError(f"{path}: MCAP profile is {header.profile!r}, expected 'ros2'")
        topics = {ch.topic: summary.schemas[ch.schema_id].name
                  for ch in summary.channels.values() if ch.schema_id in summary.schemas}
        meta = next((m.metadata for m in reader.iter_metadata() if m.name == METADATA_NAME),
                    None)
        info = None
        if TOPIC_CAMERA_INFO in topics:
            info = _first_camera_info(fh, summary, size, path)
    return meta, topics, info, None


def _first_camera_info(fh: IO[bytes], summary: Summary, size: int, path: Path) -> Any:
    """The first camera info message, read from its chunk (bounded, :func:`_chunk_records`);
    a file without chunk indexes is read linearly."""
    ids = {ch.id for ch in summary.channels.values() if ch.topic == TOPIC_CAMERA_INFO}
    factory = DecoderFactory()
    if not summary.chunk_indexes:
        scan = _LinearPass(path)
        for ch, record in scan.messages():
            if ch.id in ids:
                return _decode_one(factory, ch, scan.schemas.get(ch.schema_id), record)
        return None
    for index in sorted(summary.chunk_indexes, key=lambda c: c.message_start_time):
        if not ids & set(index.message_index_offsets):
            continue
        start, length = index.chunk_start_offset, index.chunk_length
        if not (0 <= start and 9 < length <= size - start):
            raise _Damaged(f"a chunk index points at bytes {start}-{start + length} of a file "
                           f"of {size}")
        fh.seek(start)
        stream = ReadDataStream(io.BytesIO(fh.read(length)))
        stream.read(9)  # opcode (1) and record length (8)
        chunk = Chunk.read(stream)
        for record in _chunk_records(chunk):
            if isinstance(record, Message) and record.channel_id in ids:
                ch = summary.channels[record.channel_id]
                return _decode_one(factory, ch, summary.schemas.get(ch.schema_id), record)
    return None


def _decode_one(factory: DecoderFactory, channel: Channel, schema: Schema | None,
                record: Message) -> Any:
    """One message decoded with its schema; :class:`_Damaged` when either does not parse."""
    dec = _decoder(factory, channel, schema)
    if dec is None:
        raise _Damaged(f"{channel.topic} has no ros2msg schema to decode it with")
    try:
        return dec(record.data)
    except _DECODE_ERRORS as exc:
        raise _Damaged(f"{channel.topic} does not decode ({_describe(exc)})") from None


def _decoder(factory: DecoderFactory, channel: Channel,
             schema: Schema | None) -> Callable[[bytes], Any] | None:
    """mcap-ros2-support's decoder of ``channel`` (None for an encoding it does not read);
    :class:`_Damaged` when the schema text does not parse. The schema parser prints what it
    rejects on stderr: that stays quiet here, the error says it once."""
    try:
        with contextlib.redirect_stderr(io.StringIO()):
            return factory.decoder_for(channel.message_encoding, schema)
    except _SCHEMA_ERRORS as exc:
        name = schema.name if schema is not None else "?"
        raise _Damaged(f"schema {name!r}: {_describe(exc)}") from None


def _scan(path: Path, why: BaseException) -> tuple[dict[str, str] | None, dict[str, str], Any,
                                                   int, str]:
    """Linear pass over a damaged file: what it holds up to the damage, and the damage."""
    factory = DecoderFactory()
    info, n_depth, n_joints = None, 0, 0
    damage = _describe(why)
    scan = _LinearPass(path)
    try:
        for ch, record in scan.messages():
            if ch.topic == TOPIC_DEPTH:
                n_depth += 1
            elif ch.topic == TOPIC_JOINTS:
                n_joints += 1
            elif ch.topic == TOPIC_CAMERA_INFO and info is None:
                info = _decode_one(factory, ch, scan.schemas.get(ch.schema_id), record)
    except _Damaged as damaged:
        damage = str(damaged)
    topics = {ch.topic: scan.schemas[ch.schema_id].name for ch in scan.channels.values()
              if ch.schema_id in scan.schemas}
    n_ok = n_depth if TOPIC_DEPTH in topics else n_joints
    return scan.metadata, topics, info, n_ok, damage


class _Damaged(Exception):
    """The linear pass met a truncated or corrupt record (message: what went wrong)."""


#: What the MCAP, zstd and lz4 libraries raise on damaged bytes: mcap's McapError (EndOfFile,
#: RecordLengthLimitExceeded, ...), its CRCValidationError (a ValueError), struct.error and
#: EOFError on short reads, zstandard.ZstdError, lz4's RuntimeError, UnicodeDecodeError in
#: strings, KeyError/IndexError on ids and offsets, OverflowError and MemoryError on length
#: fields read as gigabytes.
_PARSE_ERRORS: Final[tuple[type[BaseException], ...]] = (
    McapError, struct.error, EOFError, zstandard.ZstdError, RuntimeError, ValueError,
    KeyError, IndexError, TypeError, AttributeError, OverflowError, MemoryError)
#: What mcap-ros2-support's vendored rosidl parser raises on a damaged schema text: its own
#: InvalidSpecification/InvalidValue, NameError (an invalid field name), TypeError (an invalid
#: array size), ValueError, NotImplementedError (a RuntimeError), UnicodeDecodeError.
_SCHEMA_ERRORS: Final[tuple[type[BaseException], ...]] = (
    McapError, InvalidSpecification, InvalidValue, NameError, TypeError, ValueError,
    RuntimeError, KeyError, IndexError, AttributeError, AssertionError)
#: What decoding a CDR message (mcap-ros2-support) and converting its fields raise on bytes
#: or a schema that do not fit the message type.
_DECODE_ERRORS: Final[tuple[type[BaseException], ...]] = (
    McapError, struct.error, EOFError, ValueError, KeyError, IndexError, TypeError,
    AttributeError, OverflowError, RuntimeError)


def _chunk_records(chunk: Chunk) -> list[McapRecord]:
    """The records of one chunk, decompressed within its declared size (at most
    :data:`MAX_CHUNK_BYTES`) and CRC-checked; :class:`_Damaged` otherwise. (The mcap library
    lets a zstd frame decompress to the size its own header claims, whatever the chunk's.)"""
    n = chunk.uncompressed_size
    if n > MAX_CHUNK_BYTES:
        raise _Damaged(f"a chunk claims {n} bytes uncompressed, more than the "
                       f"{MAX_CHUNK_BYTES} read")
    if chunk.compression == "zstd":
        declared = zstandard.frame_content_size(chunk.data)
        if declared not in (-1, n):
            raise _Damaged(f"a zstd chunk holds {declared} bytes, its record says {n}")
        data = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=n)
    elif chunk.compression == "lz4":
        lz4d = lz4.frame.LZ4FrameDecompressor()
        data = lz4d.decompress(chunk.data, max_length=n)
        if not lz4d.eof:
            raise _Damaged(f"an lz4 chunk holds more than the {n} bytes its record says")
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise _Damaged(f"unsupported chunk compression {chunk.compression!r}")
    if len(data) != n:
        raise _Damaged(f"a chunk holds {len(data)} bytes, its record says {n}")
    if chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
        raise _Damaged("chunk CRC mismatch")
    return breakup_chunk(dataclasses.replace(chunk, compression="", data=data))


class _LinearPass:
    """One pass over an MCAP's records with chunk CRCs checked, keeping schemas and channels.

    The mcap library's non-seeking reader stops at the first damaged record without saying
    how far it got; this keeps what it saw so that a damaged file can be reported or salvaged.
    """

    def __init__(self, path: Path):
        self.path = path
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.metadata: dict[str, str] | None = None

    def messages(self) -> Iterator[tuple[Channel, Message]]:
        """(channel, message) in file order; raises :class:`_Damaged` at the damage."""
        try:
            fh = open(self.path, "rb")
            size = os.fstat(fh.fileno()).st_size
        except OSError as exc:
            raise EpisodeError(f"{self.path}: cannot read ({exc.strerror or exc})") from None
        with fh:
            records = StreamReader(_Bounded(fh, size), validate_crcs=True, emit_chunks=True,
                                   record_size_limit=size).records
            while True:
                try:
                    record = next(records)
                    items = _chunk_records(record) if isinstance(record, Chunk) else [record]
                except StopIteration:
                    return
                except _PARSE_ERRORS as exc:  # any failure to parse is damage to the stream
                    raise _Damaged(_describe(exc)) from None
                for item in items:
                    if isinstance(item, Schema):
                        self.schemas[item.id] = item
                    elif isinstance(item, Channel):
                        self.channels[item.id] = item
                    elif isinstance(item, Metadata) and item.name == METADATA_NAME:
                        self.metadata = item.metadata
                    elif isinstance(item, Message) and item.channel_id in self.channels:
                        yield self.channels[item.channel_id], item


class _Bounded:
    """A file read front to back that never reads past its end, so that a damaged length
    field cannot make the MCAP reader allocate more than the file holds."""

    def __init__(self, fh: IO[bytes], size: int):
        self._fh, self._left = fh, size

    def read(self, n: int = -1) -> bytes:
        data = self._fh.read(self._left if n is None or n < 0 else min(n, self._left))
        self._left -= len(data)
        return data


def _intrinsics(info: Any, path: Path) -> Intrinsics:
    try:
        k = [float(v) for v in info.k]
        width, height = int(info.width), int(info.height)
    except _DECODE_ERRORS:  # a schema without the type's fields
        raise EpisodeError(f"{path}: {TOPIC_CAMERA_INFO} does not hold the size and K of a "
                           f"{TOPIC_TYPES[TOPIC_CAMERA_INFO]}") from None
    if not (0 < width <= MAX_SIDE and 0 < height <= MAX_SIDE):
        raise EpisodeError(f"{path}: camera_info is {width}x{height}, expected a "
                           f"depth image size of 1-{MAX_SIDE} pixels a side")
    if len(k) != 9 or not np.all(np.isfinite(k)) or k[0] <= 0 or k[4] <= 0:
        raise EpisodeError(f"{path}: camera_info K is not a valid pinhole matrix: {k}")
    return Intrinsics(fx=k[0], fy=k[4], cx=k[2], cy=k[5], width=width, height=height)
