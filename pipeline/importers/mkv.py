"""Azure Kinect recordings (k4arecorder Matroska) through PyAV.

The depth track (title ``DEPTH``, codec tag ``b16g``) holds one raw frame per block:
big-endian uint16 millimetres, 0 = no reading. Block times are microseconds after the
recording's ``K4A_START_OFFSET_NS``; device time = block time + offset, the clock k4abt's
``timestamp_usec`` uses. Intrinsics: the attached ``calibration.json`` (or a file given),
made mode-specific as the Azure Kinect SDK does (``transformation_get_mode_specific_
camera_calibration``): the raw parameters are normalised to the 1024 x 1024 sensor, the
depth mode crops it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import av
import numpy as np

from pipeline.importers import ImportFailure
from pipeline.kinect import Intrinsics

#: depth mode -> (binned calibration resolution, crop offset, output resolution), from the
#: Azure Kinect SDK's mode table
DEPTH_MODES: Final[dict[str, tuple[tuple[int, int], tuple[int, int], tuple[int, int]]]] = {
    "NFOV_2X2BINNED": ((512, 512), (96, 90), (320, 288)),
    "NFOV_UNBINNED": ((1024, 1024), (192, 180), (640, 576)),
    "WFOV_2X2BINNED": ((512, 512), (0, 0), (512, 512)),
    "WFOV_UNBINNED": ((1024, 1024), (0, 0), (1024, 1024)),
}


@dataclass
class MkvDepth:
    """Depth of a recording: stamps_ns (T,) int64 device time, depth_mm (T, H, W) uint16."""

    stamps_ns: np.ndarray
    depth_mm: list[np.ndarray]
    intrinsics: Intrinsics
    mode: str


def depth_intrinsics(calibration: dict[str, Any], mode: str, where: str) -> Intrinsics:
    """Pinhole intrinsics of the depth camera in ``mode`` from the raw calibration JSON."""
    if mode not in DEPTH_MODES:
        raise ImportFailure(f"{where}: depth mode {mode!r} has no depth image (supported: "
                            f"{', '.join(DEPTH_MODES)})")
    try:
        cams = calibration["CalibrationInformation"]["Cameras"]
        cam = next(c for c in cams if c.get("Purpose") == "CALIBRATION_CameraPurposeDepth")
        cx, cy, fx, fy = (float(v) for v in cam["Intrinsics"]["ModelParameters"][:4])
    except (KeyError, TypeError, ValueError, StopIteration):
        raise ImportFailure(f"{where}: calibration has no depth camera intrinsics") from None
    (bw, bh), (ox, oy), (w, h) = DEPTH_MODES[mode]
    return Intrinsics(fx=fx * bw, fy=fy * bh, cx=cx * bw - ox - 0.5, cy=cy * bh - oy - 0.5,
                      width=w, height=h)


def read_mkv_depth(path: str | Path, calibration: str | Path | None = None) -> MkvDepth:
    """Every depth frame of an Azure Kinect .mkv, in file order."""
    path = Path(path)
    try:
        container = av.open(str(path))
    except (av.FFmpegError, OSError) as exc:
        raise ImportFailure(f"{path}: not a readable Matroska file ({exc})") from None
    with container:
        depth = next((s for s in container.streams.video
                      if s.metadata.get("title") == "DEPTH" or "K4A_DEPTH_TRACK" in s.metadata),
                     None)
        if depth is None:
            titles = ", ".join(s.metadata.get("title", s.type) for s in container.streams)
            raise ImportFailure(f"{path}: no Azure Kinect DEPTH track (tracks: {titles})")
        tag = depth.codec_context.codec_tag
        if tag != "b16g":
            raise ImportFailure(f"{path}: depth track codec {tag!r} is not supported "
                                "(supported: b16g, big-endian uint16 mm)")
        mode = depth.metadata.get("K4A_DEPTH_MODE", "NFOV_UNBINNED")
        calib = _calibration(container, path, calibration)
        intr = depth_intrinsics(calib, mode, str(path))
        w, h = depth.codec_context.width, depth.codec_context.height
        if (w, h) != (intr.width, intr.height):
            raise ImportFailure(f"{path}: depth track is {w}x{h}, mode {mode} is "
                                f"{intr.width}x{intr.height}")
        offset = int(container.metadata.get("K4A_START_OFFSET_NS", "0"))
        stamps, frames = [], []
        try:
            for pkt in container.demux(depth):
                if pkt.size == 0 or pkt.pts is None:  # the demuxer's end-of-stream packet
                    continue
                raw = bytes(pkt)
                if len(raw) != w * h * 2:
                    raise ImportFailure(f"{path}: depth frame at pts {pkt.pts} has {len(raw)} "
                                        f"bytes, expected {w * h * 2}")
                stamps.append(int(round(float(pkt.pts * pkt.time_base) * 1e9)) + offset)
                frames.append(np.frombuffer(raw, dtype=">u2").reshape(h, w).astype("<u2"))
        except av.FFmpegError as exc:
            raise ImportFailure(f"{path}: damaged depth track ({exc})") from None
    if not frames:
        raise ImportFailure(f"{path}: the DEPTH track holds no frames")
    return MkvDepth(np.array(stamps, np.int64), frames, intr, mode)


def _calibration(container: Any, path: Path, given: str | Path | None) -> dict[str, Any]:
    text = None
    if given is not None:
        try:
            text = Path(given).read_text()
        except (OSError, UnicodeDecodeError) as exc:
            raise ImportFailure(f"{given}: cannot read the calibration ({exc})") from None
    else:
        att = next((s for s in container.streams if s.type == "attachment"
                    and s.name == "calibration.json"), None)
        if att is not None:
            text = bytes(att.data).decode("utf-8", "replace")
        elif (path.parent / "calibration.json").is_file():
            text = (path.parent / "calibration.json").read_text()
    if text is None:
        raise ImportFailure(f"{path}: no calibration.json attached or beside it; give one with "
                            "--calibration")
    try:
        return json.loads(text.rstrip("\x00"))
    except json.JSONDecodeError:
        raise ImportFailure(f"{path}: calibration is not valid JSON") from None
