"""Driver-layout bags written with rosbags' own writers, for the import round trips.

Each writer lays synthetic frames out the way a real driver does (topics, types,
encodings, frame ids, resolution, joint set), so that importing them exercises the same
path as a real recording.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

from pipeline.episode import Episode
from pipeline.importers.joints import K4ABT_INDEX, N_K4ABT
from pipeline.kinect import JOINT, Intrinsics

REAL = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real"
ROS1 = get_typestore(Stores.ROS1_NOETIC)
ROS2 = get_typestore(Stores.ROS2_HUMBLE)

#: sensors as their drivers publish depth (intrinsics of the real devices)
AZURE_NFOV = Intrinsics(fx=504.6, fy=504.7, cx=332.8, cy=348.8, width=640, height=576)
D435 = Intrinsics(fx=390.43, fy=390.43, cx=331.39, cy=242.19, width=640, height=480)
XTION = Intrinsics(fx=537.03, fy=537.56, cx=320.66, cy=227.70, width=640, height=480)


def build(ts: Any, msgtype: str, values: dict[str, Any] | None = None) -> Any:
    """A message of ``msgtype`` with ``values`` (nested dicts allowed), the rest defaulted."""
    values = values or {}
    _, fields = ts.fielddefs[msgtype]
    kwargs = {}
    for name, (kind, desc) in fields:
        if name in values:
            v = values[name]
            kwargs[name] = build(ts, desc, v) if kind.name == "NAME" and isinstance(v, dict) \
                else v
        else:
            kwargs[name] = _default(ts, kind.name, desc)
    return ts.types[msgtype](**kwargs)


def _default(ts: Any, kind: str, desc: Any) -> Any:
    if kind == "NAME":
        return build(ts, desc)
    if kind == "BASE":
        t = desc[0]
        return "" if t == "string" else (False if t == "bool" else
                                         (0.0 if t.startswith("float") else 0))
    (ekind, edesc), count = desc
    if ekind.name == "BASE" and edesc[0] != "string":
        dtype = {"float64": np.float64, "float32": np.float32, "uint8": np.uint8,
                 "int8": np.int8}.get(edesc[0], np.int64 if "int" in edesc[0] else np.float64)
        return np.zeros(count if kind == "ARRAY" else 0, dtype=dtype)
    return [_default(ts, ekind.name, edesc) for _ in range(count if kind == "ARRAY" else 0)]


def header(ts: Any, ns: int, frame_id: str) -> dict[str, Any]:
    h = {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": frame_id}
    return h


def image(ts: Any, ns: int, frame_id: str, arr: np.ndarray, encoding: str) -> Any:
    data = np.frombuffer(np.ascontiguousarray(arr).tobytes(), np.uint8)
    return build(ts, "sensor_msgs/msg/Image", {
        "header": header(ts, ns, frame_id), "height": arr.shape[0], "width": arr.shape[1],
        "encoding": encoding, "is_bigendian": int(arr.dtype.byteorder == ">"),
        "step": arr.shape[1] * arr.dtype.itemsize, "data": data})


def camera_info(ts: Any, ns: int, frame_id: str, intr: Intrinsics) -> Any:
    k = np.array(intr.k_matrix(), np.float64)
    upper = "K" in dict(ts.fielddefs["sensor_msgs/msg/CameraInfo"][1])
    names = ("D", "K", "R", "P") if upper else ("d", "k", "r", "p")
    p = np.array([k[0], 0, k[2], 0, 0, k[4], k[5], 0, 0, 0, 1, 0], np.float64)
    return build(ts, "sensor_msgs/msg/CameraInfo", {
        "header": header(ts, ns, frame_id), "height": intr.height, "width": intr.width,
        "distortion_model": "plumb_bob", names[0]: np.zeros(5), names[1]: k,
        names[2]: np.eye(3).ravel(), names[3]: p})


class BagWriter:
    """rosbags' ROS 1 or ROS 2 (MCAP) writer with a connection per topic."""

    def __init__(self, path: Path, ros: int):
        self.ts = ROS1 if ros == 1 else ROS2
        self.ros = ros
        self.w = Writer1(path) if ros == 1 else Writer2(path, version=9,
                                                         storage_plugin=StoragePlugin.MCAP)
        self.w.open()
        self.conns: dict[str, Any] = {}

    def write(self, topic: str, ns: int, msg: Any) -> None:
        if topic not in self.conns:
            self.conns[topic] = self.w.add_connection(topic, msg.__msgtype__, typestore=self.ts)
        raw = (self.ts.serialize_ros1 if self.ros == 1 else self.ts.serialize_cdr)(
            msg, msg.__msgtype__)
        self.w.write(self.conns[topic], ns, raw)

    def close(self) -> None:
        self.w.close()


def to_k4abt(joints: np.ndarray) -> np.ndarray:
    """(25, 3) episode camera space m -> (32, 3) k4a optical m (unmapped joints at the neck)."""
    optical = joints * np.array([-1.0, -1.0, 1.0])
    out = np.repeat(optical[[JOINT["Neck"]]], N_K4ABT, axis=0)
    out[K4ABT_INDEX] = optical
    return out


def body_stamps(ep: Episode, jitter_ns: int = 4_000_000) -> np.ndarray:
    """Body stamps of a tracker that stamps its frames on its own: a few ms off the depth."""
    return ep.stamps_ns + jitter_ns * np.where(np.arange(len(ep)) % 2 == 0, 1, -1)


def write_azure_ros(path: Path, ep: Episode) -> Path:
    """Azure Kinect ROS driver: /depth/image_raw 16UC1 640x576 + /depth/camera_info +
    /body_tracking_data MarkerArray (id = body * 100 + joint, metres, depth_camera_link)."""
    w = BagWriter(path, 2)
    other = Intrinsics(fx=600.0, fy=600.0, cx=640.0, cy=360.0, width=1280, height=720)
    for t, (ns, bns) in enumerate(zip(ep.stamps_ns, body_stamps(ep), strict=True)):
        ns, bns = int(ns), int(bns)
        if t == 0:
            w.write("/rgb/camera_info", ns, camera_info(ROS2, ns, "rgb_camera_link", other))
        w.write("/depth/camera_info", ns, camera_info(ROS2, ns, "depth_camera_link",
                                                      ep.intrinsics))
        w.write("/depth/image_raw", ns, image(ROS2, ns, "depth_camera_link", ep.depth_mm[t],
                                              "16UC1"))
        markers = []
        # body 1 is the participant; body 2 a passer-by tracked for the first two frames
        bodies = [(1, ep.joints[t])] + ([(2, ep.joints[t] + [0.6, 0, 0.3])] if t < 2 else [])
        for body, joints in bodies:
            for j, p in enumerate(to_k4abt(joints)):
                if np.isnan(p).any():
                    continue
                markers.append(build(ROS2, "visualization_msgs/msg/Marker", {
                    "header": header(ROS2, bns, "depth_camera_link"), "id": body * 100 + j,
                    "type": 2, "pose": {"position": {"x": p[0], "y": p[1], "z": p[2]},
                                        "orientation": {"w": 1.0}}}))
        w.write("/body_tracking_data", bns, build(ROS2, "visualization_msgs/msg/MarkerArray",
                                                  {"markers": markers}))
    w.close()
    return path


def kinect2_json(ep: Episode, states: np.ndarray, jitter_ns: int = 4_000_000) -> list[dict]:
    """Kinect v2 SDK body frames as kinectron records them (ms clock, camera space m)."""
    stamps = body_stamps(ep, jitter_ns)
    start_ms = int(stamps[0] // 1_000_000)
    frames = []
    for t in range(len(ep)):
        joints = [{"cameraX": 0.0, "cameraY": 0.0, "cameraZ": 0.0} if np.isnan(p).any() else
                  {"cameraX": float(p[0]), "cameraY": float(p[1]), "cameraZ": float(p[2]),
                   "depthX": 0.5, "depthY": 0.5} for p in ep.joints[t]]
        frames.append({"bodyIndex": 0, "tracked": True, "trackingId": "7205759403792",
                       "leftHandState": 1, "rightHandState": int(states[t]), "joints": joints,
                       "record_startime": start_ms,
                       "record_timestamp": (int(stamps[t]) - start_ms * 1_000_000) / 1e6})
    return frames


def write_kinect2_bridge(path: Path, ep: Episode) -> Path:
    """kinect2_bridge (ROS 1): /kinect2/sd/image_depth 16UC1 512x424 + /kinect2/sd/camera_info,
    beside the hd/qhd colour topics of the same node."""
    w = BagWriter(path, 1)
    hd = Intrinsics(fx=1060.0, fy=1060.0, cx=960.0, cy=540.0, width=1920, height=1080)
    for t, ns in enumerate(int(s) for s in ep.stamps_ns):
        w.write("/kinect2/hd/camera_info", ns, camera_info(ROS1, ns, "kinect2_rgb_optical_frame",
                                                           hd))
        w.write("/kinect2/sd/camera_info", ns, camera_info(ROS1, ns, "kinect2_ir_optical_frame",
                                                           ep.intrinsics))
        w.write("/kinect2/sd/image_depth", ns, image(ROS1, ns, "kinect2_ir_optical_frame",
                                                     ep.depth_mm[t], "16UC1"))
        rgb = np.zeros((4, 4, 3), np.uint8)
        w.write("/kinect2/hd/image_color", ns, image(ROS1, ns, "kinect2_rgb_optical_frame", rgb,
                                                     "bgr8"))
    w.close()
    return path


def write_realsense(path: Path, ep: Episode, compressed: bool) -> Path:
    """realsense2_camera (ROS 2): /camera/depth/image_rect_raw as 32FC1 metres (NaN = no
    reading, as depth_image_proc's metric output) or its compressedDepth transport."""
    from pipeline.importers.depth import encode_compressed_depth
    w = BagWriter(path, 2)
    for t, ns in enumerate(int(s) for s in ep.stamps_ns):
        frame = "camera_depth_optical_frame"
        w.write("/camera/depth/camera_info", ns, camera_info(ROS2, ns, frame, ep.intrinsics))
        if compressed:
            msg = build(ROS2, "sensor_msgs/msg/CompressedImage", {
                "header": header(ROS2, ns, frame), "format": "16UC1; compressedDepth png",
                "data": np.frombuffer(encode_compressed_depth(ep.depth_mm[t]), np.uint8)})
            w.write("/camera/depth/image_rect_raw/compressedDepth", ns, msg)
        else:
            metres = np.where(ep.depth_mm[t] > 0, ep.depth_mm[t] / 1000.0, np.nan)
            w.write("/camera/depth/image_rect_raw", ns,
                    image(ROS2, ns, frame, metres.astype("<f4"), "32FC1"))
    w.close()
    return path


def k4abt_json(ep: Episode) -> dict:
    """The k4abt offline processor's JSON of ``ep``'s skeleton (mm, optical, device µs)."""
    frames = []
    for t, ns in enumerate(body_stamps(ep)):
        frames.append({"frame_id": t, "num_bodies": 1, "timestamp_usec": int(ns // 1000),
                       "bodies": [{"body_id": 1,
                                   "joint_positions": (to_k4abt(ep.joints[t]) * 1000).tolist()}]})
    return {"k4abt_sdk_version": "1.1.2", "source_file": "x.mkv", "frames": frames}


def write_json(path: Path, obj: Any) -> Path:
    path.write_text(json.dumps(obj, allow_nan=True))
    return path
