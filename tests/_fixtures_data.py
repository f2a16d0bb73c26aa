"""Small synthetic episodes and hand-written bags for the data-path tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mcap_ros2.writer import Writer as Ros2Writer

from pipeline import rosmsg
from pipeline.episode import (
    FORMAT_VERSION,
    METADATA_NAME,
    TOPIC_CAMERA_INFO,
    TOPIC_DEPTH,
    TOPIC_JOINTS,
    TOPIC_LABEL,
    Episode,
)
from pipeline.kinect import KINECT_V2, Intrinsics
from pipeline.synth.episodes import SynthConfig, generate_episode
from pipeline.synth.people import sample_people


def small_episode(n_frames: int = 12, person: int = 0, index: int = 0) -> tuple[Episode,
                                                                             np.ndarray]:
    """A short synthetic episode and its true closure."""
    people = sample_people(2, seed=3)
    return generate_episode(people[person], index, SynthConfig(), n_frames=n_frames)


def header_dict(ns: int, frame_id: str) -> dict:
    """std_msgs/Header as mcap-ros2-support's encoder takes it."""
    return {"stamp": {"sec": int(ns // 1_000_000_000), "nanosec": int(ns % 1_000_000_000)},
            "frame_id": frame_id}


def camera_info_dict(intr: Intrinsics, ns: int) -> dict:
    """CameraInfo as mcap-ros2-support's encoder takes it (a writer independent of ours)."""
    k = intr.k_matrix()
    return {"header": header_dict(ns, "kinect_depth"), "height": intr.height,
            "width": intr.width, "distortion_model": "plumb_bob", "d": [0.0] * 5, "k": k,
            "r": [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
            "p": [k[0], 0.0, k[2], 0.0, 0.0, k[4], k[5], 0.0, 0.0, 0.0, 1.0, 0.0],
            "binning_x": 0, "binning_y": 0,
            "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False}}


def write_raw_bag(path: Path, *, n: int = 4, encoding: str = "16UC1", width: int = 512,
                  height: int = 424, n_joints: int = 25, stamps: list[int] | None = None,
                  topics: tuple[str, ...] = (TOPIC_DEPTH, TOPIC_CAMERA_INFO, TOPIC_JOINTS,
                                             TOPIC_LABEL),
                  metadata: dict[str, str] | None = None, label: int = 1,
                  keypose: int | None = None) -> Path:
    """A ROS 2 bag written message by message, to build malformed episodes."""
    stamps = stamps or [1_000_000_000 + i * 33_333_333 for i in range(n)]
    meta = {"format_version": FORMAT_VERSION, "participant": "x1", "episode": "e1",
            "fps": "30.0", "kind": "hands"} if metadata is None else metadata
    itemsize = 4 if encoding in ("32FC1",) else (3 if encoding == "rgb8" else 2)
    with open(path, "wb") as fh:
        w = Ros2Writer(fh)
        sch = {t: w.register_msgdef(t, d) for t, d in rosmsg.MSGDEFS.items()}
        w.add_metadata(METADATA_NAME, meta)
        if TOPIC_CAMERA_INFO in topics:
            w.write_message(TOPIC_CAMERA_INFO, sch["sensor_msgs/msg/CameraInfo"],
                            camera_info_dict(KINECT_V2, stamps[0]), log_time=stamps[0])
        for ns in stamps:
            hdr = header_dict(ns, "kinect_depth")
            if TOPIC_JOINTS in topics:
                poses = [{"position": {"x": 0.1, "y": 0.0, "z": 2.0},
                          "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}] * n_joints
                w.write_message(TOPIC_JOINTS, sch["geometry_msgs/msg/PoseArray"],
                                {"header": hdr, "poses": poses}, log_time=ns)
            if TOPIC_LABEL in topics:
                w.write_message(TOPIC_LABEL, sch["std_msgs/msg/UInt8"], {"data": label},
                                log_time=ns)
            if keypose is not None:
                w.write_message("/calibration/keypose", sch["std_msgs/msg/UInt8"],
                                {"data": keypose}, log_time=ns)
            if TOPIC_DEPTH in topics:
                data = bytes(width * height * itemsize)
                w.write_message(TOPIC_DEPTH, sch["sensor_msgs/msg/Image"],
                                {"header": hdr, "height": height, "width": width,
                                 "encoding": encoding, "is_bigendian": 0,
                                 "step": width * itemsize, "data": data}, log_time=ns)
        w.finish()
    return path
