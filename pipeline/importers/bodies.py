"""Body sources -> :class:`BodyStream` (stamps, 25 Kinect v2 joints, SDK hand state).

Files: Kinect v2 SDK body frames as JSON (kinectron's recorder), Kinect SDK 1.x skeletons
(20 joints) as JSON, NTU RGB+D ``.skeleton``
text, Azure Kinect / Orbbec ``k4abt`` JSON (the offline processor's output). Bag topics:
the Azure Kinect ROS driver's ``visualization_msgs/MarkerArray`` (marker id = body * 100 +
joint) and a ``geometry_msgs/PoseArray`` of 25 poses already in the episode's order and
camera space. Joint tables and coordinate conversions: :mod:`pipeline.importers.joints`.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from pipeline.episode import UNKNOWN
from pipeline.importers import ImportFailure
from pipeline.importers.joints import (
    K4ABT_NAMES,
    KINECT1_NAMES,
    N_K4ABT,
    N_KINECT1,
    k4abt_to_kinect2,
    kinect1_to_kinect2,
    untracked_to_nan,
)
from pipeline.kinect import FPS, N_JOINTS
from study.errors import UserError
from study.jsonio import read_json

FORMATS: Final[tuple[str, ...]] = ("kinect2-json", "kinect1-json", "ntu-skeleton",
                                   "k4abt-json")
_ADD: Final[int] = 0  # visualization_msgs/Marker ADD (DELETE / DELETEALL carry no joints)
#: visualization_msgs/Marker type codes, for naming what a MarkerArray holds
MARKER_TYPES: Final[dict[int, str]] = {
    0: "ARROW", 1: "CUBE", 2: "SPHERE", 3: "CYLINDER", 4: "LINE_STRIP", 5: "LINE_LIST",
    6: "CUBE_LIST", 7: "SPHERE_LIST", 8: "POINTS", 9: "TEXT_VIEW_FACING", 10: "MESH_RESOURCE",
    11: "TRIANGLE_LIST"}
#: what the Azure Kinect (and Orbbec K4A) ROS driver writes for each joint: a SPHERE, in no
#: namespace (``ns`` left empty), id = body * 100 + k4abt joint
BODY_MARKER_TYPE: Final[int] = 2
BODY_MARKER_NS: Final[str] = ""


@dataclass
class BodyStream:
    """One person's body frames.

    stamps_ns (N,) int64 strictly increasing; joints (N, 25, 3) float64 metres in the
    episode's camera space, NaN = not tracked; hand_state (N,) int8 Kinect SDK HandState of
    the right hand (-1 where the source has none) or None; clock: False when the source has
    no time stamps (stamps count frames at 30 Hz from 0 and are aligned on import).
    """

    source: str
    stamps_ns: np.ndarray
    joints: np.ndarray
    hand_state: np.ndarray | None = None
    clock: bool = True

    def __post_init__(self) -> None:
        if len(self.stamps_ns) == 0:
            raise ImportFailure(f"{self.source}: holds no body frames")
        if self.stamps_ns.min() < 0:
            raise ImportFailure(f"{self.source}: body frame times before 1970 (negative "
                                "stamps)")
        order = np.argsort(self.stamps_ns, kind="stable")
        stamps = self.stamps_ns[order]
        keep = np.r_[True, np.diff(stamps) > 0]  # a repeated stamp keeps its first frame
        self.stamps_ns = stamps[keep].astype(np.int64)
        self.joints = self.joints[order][keep]
        if self.hand_state is not None:
            self.hand_state = self.hand_state[order][keep].astype(np.int8)


def _frame_clock(n: int) -> np.ndarray:
    return (np.arange(n) * (1e9 / FPS)).astype(np.int64)


def _pick_body(ids: Iterable[Any], wanted: str | None, source: str) -> str:
    counts = Counter(str(i) for i in ids)
    if not counts:
        raise ImportFailure(f"{source}: holds no tracked body")
    if wanted is not None:
        if wanted not in counts:
            raise ImportFailure(f"{source}: no body {wanted!r} (bodies: "
                                f"{', '.join(sorted(counts))})")
        return wanted
    return counts.most_common(1)[0][0]  # the person tracked longest


def _load_json(path: Path) -> Any:
    """A body file through the bounded JSON reader (:func:`study.jsonio.read_json`)."""
    try:
        return read_json(path)
    except UserError as exc:
        why = str(exc).removeprefix(f"{path}: ")
        raise ImportFailure(f"{path}: not a readable JSON body file ({why})") from None


def _stamps(values: list[int], source: str) -> np.ndarray:
    """(N,) int64 ns; a time beyond int64 nanoseconds (year 2262) is refused."""
    if values and not all(0 <= v < 2**63 for v in values):
        raise ImportFailure(f"{source}: body frame times outside 0-2^63 ns (1970-2262)")
    return np.array(values, np.int64)


def read_body_file(path: str | Path, fmt: str | None = None,
                   body_id: str | None = None) -> BodyStream:
    """Read a body file; ``fmt`` one of :data:`FORMATS` or None to tell by content."""
    path = Path(path)
    if not path.is_file():
        raise ImportFailure(f"{path}: no such body file")
    if fmt is None:
        fmt = "ntu-skeleton" if path.suffix == ".skeleton" else None
    if fmt == "ntu-skeleton":
        return read_ntu_skeleton(path, body_id)
    data = _load_json(path)
    if fmt is None:
        fmt = _json_format(data)
    if fmt == "k4abt-json":
        return k4abt_json(data, str(path), body_id)
    if fmt == "kinect2-json":
        return kinect2_json(data, str(path), body_id)
    if fmt == "kinect1-json":
        return kinect1_json(data, str(path), body_id)
    raise ImportFailure(f"{path}: unknown body format {fmt!r} (expected one of "
                        f"{', '.join(FORMATS)})")


def _json_format(data: Any) -> str:
    """The body JSON's format by content: k4abt (``frames[].bodies[].joint_positions``),
    Kinect SDK 1.x frames (``[{"timestamp", "skeletons": [...]}]``) or Kinect v2 bodies
    (kinectron); a kinectron-style body list of 20 joints is Kinect v1 too."""
    frames = data.get("frames") if isinstance(data, dict) else data
    first = frames[0] if isinstance(frames, list) and frames else None
    if isinstance(data, dict) and isinstance(first, dict) and "bodies" in first \
            and "timestamp_usec" in first:
        return "k4abt-json"
    if isinstance(first, dict) and "skeletons" in first:
        return "kinect1-json"
    if isinstance(first, dict) and isinstance(first.get("joints"), list) \
            and len(first["joints"]) == N_KINECT1:
        return "kinect1-json"
    return "k4abt-json" if isinstance(data, dict) and "frames" in data else "kinect2-json"


def kinect2_json(data: Any, source: str, body_id: str | None = None) -> BodyStream:
    """Kinect v2 SDK body frames as kinectron records them: a list of bodies, each with
    ``trackingId``, ``tracked``, ``rightHandState``, 25 ``joints`` with ``cameraX/Y/Z``
    (camera space, m) and the time ``record_startime + record_timestamp`` (ms)."""
    if isinstance(data, dict):
        data = data.get("frames", data.get("bodies"))
    if not isinstance(data, list) or not data:
        raise ImportFailure(f"{source}: expected a list of Kinect v2 body frames")
    try:
        bodies = [b for b in data if b.get("tracked", True)]
        chosen = _pick_body((b.get("trackingId", b.get("bodyIndex", 0)) for b in bodies),
                            body_id, source)
        bodies = [b for b in bodies
                  if str(b.get("trackingId", b.get("bodyIndex", 0))) == chosen]
        joints, states, stamps = [], [], []
        for i, b in enumerate(bodies):
            js = b["joints"]
            if len(js) != N_JOINTS:
                hint = (" (a Kinect v1 skeleton: give --body-format kinect1-json)"
                        if len(js) == N_KINECT1 else "")
                raise ImportFailure(f"{source}: body frame {i} has {len(js)} joints, expected "
                                    f"{N_JOINTS} Kinect v2 joints{hint}")
            joints.append([(float(j["cameraX"]), float(j["cameraY"]), float(j["cameraZ"]))
                           for j in js])
            states.append(int(b.get("rightHandState", UNKNOWN)))
            if "record_timestamp" in b:
                stamps.append(int(round((float(b.get("record_startime", 0))
                                         + float(b["record_timestamp"])) * 1e6)))
    except (KeyError, TypeError, ValueError, AttributeError, OverflowError) as exc:
        raise ImportFailure(f"{source}: not a Kinect v2 body frame list (expected kinectron's "
                            "list of bodies with 25 joints of cameraX/Y/Z; for another format "
                            f"give --body-format): {type(exc).__name__}: {exc}") from None
    clock = len(stamps) == len(joints)
    return BodyStream(source, _stamps(stamps, source) if clock else _frame_clock(len(joints)),
                      untracked_to_nan(np.array(joints)), np.array(states, np.int8), clock)


def _kinect1_joint(j: Any) -> tuple[int | None, tuple[float, float, float]]:
    """(joint index or None for list order, position m) of one Kinect SDK 1.x joint:
    ``{"jointType": name or index, "position": {"x", "y", "z"}, "trackingState"}`` or
    kinectron-style ``cameraX/Y/Z``; a joint whose trackingState is 0 / NotTracked is NaN."""
    kind = j.get("jointType", j.get("JointType"))
    if isinstance(kind, str):
        if kind not in KINECT1_NAMES:
            raise ValueError(f"unknown Kinect v1 joint {kind!r}")
        index: int | None = KINECT1_NAMES.index(kind)
    else:
        index = None if kind is None else int(kind)
    pos = j.get("position", j.get("Position"))
    if pos is not None:
        xyz = (float(pos.get("x", pos.get("X"))), float(pos.get("y", pos.get("Y"))),
               float(pos.get("z", pos.get("Z"))))
    else:
        xyz = (float(j["cameraX"]), float(j["cameraY"]), float(j["cameraZ"]))
    state = j.get("trackingState", j.get("TrackingState", 2))
    if state in (0, "0", "NotTracked"):
        xyz = (np.nan, np.nan, np.nan)
    return index, xyz


def kinect1_json(data: Any, source: str, body_id: str | None = None) -> BodyStream:
    """Kinect for Windows SDK 1.x skeletons (20 joints) as JSON dumps write them: a list of
    frames ``{"timestamp": ms, "skeletons": [{"trackingId", "trackingState", "joints":
    [20 x {"jointType", "position": {"x", "y", "z"}, "trackingState"}]}]}`` (skeleton
    trackingState 2 = Tracked; 0 NotTracked and 1 PositionOnly carry no joints), or a
    kinectron-style list of bodies with 20 ``joints``. Mapped onto the 25 Kinect v2 joints
    by :data:`pipeline.importers.joints.KINECT2_FROM_KINECT1`; the joints Kinect v1 lacks
    (Neck, hand tips, thumbs) are NaN. No hand state (the 1.x SDK has none)."""
    if isinstance(data, dict):
        data = data.get("frames", data.get("skeletonFrames"))
    if not isinstance(data, list) or not data:
        raise ImportFailure(f"{source}: expected a list of Kinect v1 skeleton frames")
    try:
        if isinstance(data[0], dict) and "skeletons" in data[0]:
            frames = [(f.get("timestamp", f.get("Timestamp")),
                       [b for b in f["skeletons"]
                        if b.get("trackingState", b.get("TrackingState", 2))
                        in (2, "2", "Tracked")]) for f in data]
        else:  # kinectron-style: one body a row, its own time
            frames = [(None if "record_timestamp" not in b else
                       float(b.get("record_startime", 0)) + float(b["record_timestamp"]),
                       [b] if b.get("tracked", True) else []) for b in data]

        def ident(b: Any) -> str:
            return str(b.get("trackingId", b.get("TrackingId", b.get("bodyIndex", 0))))

        chosen = _pick_body((ident(b) for _, bs in frames for b in bs), body_id, source)
        stamps, joints = [], []
        for i, (ms, bodies) in enumerate(frames):
            body = next((b for b in bodies if ident(b) == chosen), None)
            if ms is not None:
                stamps.append(int(round(float(ms) * 1e6)))
            v1 = np.full((N_KINECT1, 3), np.nan)
            if body is not None:
                js = body["joints"]
                if len(js) != N_KINECT1:
                    raise ImportFailure(f"{source}: skeleton frame {i} has {len(js)} joints, "
                                        f"expected {N_KINECT1} Kinect v1 joints")
                for k, j in enumerate(js):
                    index, xyz = _kinect1_joint(j)
                    v1[k if index is None else index] = xyz
            joints.append(kinect1_to_kinect2(v1))
    except (KeyError, TypeError, ValueError, AttributeError, OverflowError, IndexError) as exc:
        raise ImportFailure(f"{source}: not a Kinect v1 skeleton frame list (expected frames of "
                            "skeletons with 20 joints, docs/episode-format.md): "
                            f"{type(exc).__name__}: {exc}") from None
    clock = len(stamps) == len(joints)
    return BodyStream(source, _stamps(stamps, source) if clock else _frame_clock(len(joints)),
                      untracked_to_nan(np.array(joints)), None, clock)


def read_ntu_skeleton(path: Path, body_id: str | None = None) -> BodyStream:
    """NTU RGB+D ``.skeleton`` text (Kinect v2 joints in SDK camera space, no time stamps).

    Per frame: the body count; per body a line ``bodyID clippedEdges handLeftConfidence
    handLeftState handRightConfidence handRightState isRestricted leanX leanY
    trackingState``, the joint count (25) and one line per joint ``x y z depthX depthY
    colorX colorY orientationW X Y Z trackingState`` (trackingState 0 = not tracked).
    """
    try:
        tokens = path.read_text().split()
    except (OSError, UnicodeDecodeError) as exc:
        raise ImportFailure(f"{path}: not a readable NTU .skeleton file ({type(exc).__name__})"
                            ) from None
    pos = 0

    def take() -> str:
        nonlocal pos
        if pos >= len(tokens):
            raise ImportFailure(f"{path}: .skeleton file ends early (truncated)")
        pos += 1
        return tokens[pos - 1]

    frames: list[dict[str, tuple[np.ndarray, int]]] = []
    try:
        for _ in range(int(take())):
            bodies = {}
            for _ in range(int(take())):
                info = [take() for _ in range(10)]
                n = int(take())
                if n != N_JOINTS:
                    raise ImportFailure(f"{path}: frame {len(frames)} has a body with {n} "
                                        f"joints, expected {N_JOINTS} Kinect v2 joints")
                rows = np.array([[float(take()) for _ in range(12)] for _ in range(n)])
                xyz = np.where((rows[:, 11] > 0)[:, None], rows[:, :3], np.nan)
                bodies[info[0]] = (xyz, int(info[5]))
            frames.append(bodies)
    except ValueError as exc:
        raise ImportFailure(f"{path}: not an NTU .skeleton file (expected NTU RGB+D's text "
                            f"layout, docs/episode-format.md): {exc}") from None
    chosen = _pick_body((k for f in frames for k in f), body_id, str(path))
    joints = np.full((len(frames), N_JOINTS, 3), np.nan)
    states = np.full(len(frames), UNKNOWN, np.int8)
    for t, f in enumerate(frames):
        if chosen in f:
            joints[t], states[t] = f[chosen]
    return BodyStream(str(path), _frame_clock(len(frames)), untracked_to_nan(joints), states,
                      clock=False)


def k4abt_json(data: Any, source: str, body_id: str | None = None) -> BodyStream:
    """The k4abt offline processor's JSON: ``frames[].timestamp_usec`` (device time) and
    ``frames[].bodies[].{body_id, joint_positions}`` (32 joints, mm, depth camera frame)."""
    try:
        names = data.get("joint_names")
        if names is not None and [str(n).upper() for n in names] != list(K4ABT_NAMES):
            raise ImportFailure(f"{source}: joint_names are not the {N_K4ABT} k4abt joints")
        frames = data["frames"]
        chosen = _pick_body((b["body_id"] for f in frames for b in f.get("bodies", [])),
                            body_id, source)
        stamps, joints = [], []
        for f in frames:
            body = next((b for b in f.get("bodies", []) if str(b["body_id"]) == chosen), None)
            stamps.append(int(f["timestamp_usec"]) * 1000)
            if body is None:
                joints.append(np.full((N_JOINTS, 3), np.nan))
                continue
            pos = np.asarray(body["joint_positions"], dtype=np.float64)
            if pos.shape != (N_K4ABT, 3):
                raise ImportFailure(f"{source}: a body has joint_positions of shape "
                                    f"{pos.shape}, expected ({N_K4ABT}, 3)")
            joints.append(k4abt_to_kinect2(pos, unit_m=0.001))
    except (KeyError, TypeError, ValueError, AttributeError, OverflowError) as exc:
        raise ImportFailure(f"{source}: not a k4abt body tracking JSON (expected the offline "
                            "processor's frames[].bodies[].joint_positions): "
                            f"{type(exc).__name__}: {exc}") from None
    return BodyStream(source, _stamps(stamps, source), untracked_to_nan(np.array(joints)))


def marker_arrays(messages: Iterable[tuple[int, Any]], source: str,
                  body_id: str | None = None) -> BodyStream:
    """The Azure Kinect (and Orbbec) ROS driver's body markers: one MarkerArray per body
    frame, marker id = body_id * 100 + k4abt joint, position in metres in the depth camera's
    optical frame, the capture time in each marker's header."""
    frames: list[tuple[int, dict[str, np.ndarray]]] = []
    foreign: Counter[str] = Counter()  # markers that are not the driver's joint spheres
    n_markers = 0
    for stamp, msg in messages:
        bodies: dict[str, np.ndarray] = {}
        frame_stamp = None
        for m in msg.markers:
            if int(m.action) != _ADD:
                continue
            n_markers += 1
            if int(m.type) != BODY_MARKER_TYPE or str(m.ns) != BODY_MARKER_NS:
                kind = MARKER_TYPES.get(int(m.type), f"type {int(m.type)}")
                foreign[f"{kind} in namespace {str(m.ns)!r}"] += 1
                continue
            body, joint = divmod(int(m.id), 100)
            if not 0 <= joint < N_K4ABT:
                raise ImportFailure(f"{source}: marker id {m.id} names joint {joint}, "
                                    f"expected 0-{N_K4ABT - 1} (id = body * 100 + joint)")
            arr = bodies.setdefault(str(body), np.full((N_K4ABT, 3), np.nan))
            arr[joint] = (m.pose.position.x, m.pose.position.y, m.pose.position.z)
            ns = int(m.header.stamp.sec) * 1_000_000_000 + int(m.header.stamp.nanosec)
            frame_stamp = frame_stamp or (ns if ns > 0 else None)
        if bodies:
            frames.append((frame_stamp or stamp, bodies))
    if foreign:
        found = ", ".join(f"{n} {k}" for k, n in foreign.most_common(3))
        raise ImportFailure(f"{source}: is not a body: {sum(foreign.values())} of {n_markers} "
                            f"markers are not joint spheres (found {found}; the Azure Kinect / "
                            "Orbbec driver writes SPHERE markers in no namespace, id = body x "
                            "100 + joint); name the body topic with --body-topic or give a "
                            "--body file")
    if not frames:
        raise ImportFailure(f"{source}: holds no body markers")
    chosen = _pick_body((k for _, f in frames for k in f), body_id, source)
    stamps = np.array([s for s, _ in frames], np.int64)
    joints = np.stack([k4abt_to_kinect2(f[chosen], 1.0) if chosen in f
                       else np.full((N_JOINTS, 3), np.nan) for _, f in frames])
    return BodyStream(source, stamps, untracked_to_nan(joints))


def pose_arrays(messages: Iterable[tuple[int, Any]], source: str) -> BodyStream:
    """``geometry_msgs/PoseArray`` of 25 poses in Kinect v2 order and the episode's camera
    space (as the episode's own /body/joints)."""
    stamps, joints = [], []
    for stamp, msg in messages:
        if len(msg.poses) != N_JOINTS:
            raise ImportFailure(f"{source}: PoseArray has {len(msg.poses)} poses, expected "
                                f"{N_JOINTS} Kinect v2 joints in JointType order")
        stamps.append(stamp)
        joints.append([(p.position.x, p.position.y, p.position.z) for p in msg.poses])
    if not stamps:
        raise ImportFailure(f"{source}: holds no body frames")
    joints_arr = np.array(joints, dtype=np.float64)
    if np.isinf(joints_arr).any():
        raise ImportFailure(f"{source}: PoseArray holds infinite coordinates (untracked joints "
                            "must be NaN)")
    return BodyStream(source, np.array(stamps, np.int64), untracked_to_nan(joints_arr))
