"""Azure Kinect recordings (k4arecorder Matroska) through PyAV.

:func:`read_mkv_depth` demuxes the ``DEPTH`` track (``b16g``: big-endian uint16 mm, 0 = no
reading) into :class:`MkvDepth` frames stamped in device time (the clock of k4abt's
``timestamp_usec``); :func:`depth_intrinsics` makes the attached or given
``calibration.json`` mode-specific. Sizes are checked before anything is decoded.

Method: docs/episode-format.md, *Per sensor*, *Time* and *Refusals*.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import av
import numpy as np

from pipeline.episode import MAX_SIDE
from pipeline.importers import ImportFailure
from pipeline.kinect import Intrinsics
from study.jsonio import parse_json, read_json_object

if TYPE_CHECKING:
    from av.container import InputContainer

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
    calibration: str = "calibration.json attached to the .mkv"  # where the intrinsics came from


def depth_intrinsics(calibration: dict[str, Any], mode: str, where: str) -> Intrinsics:
    """Pinhole intrinsics of the depth camera in ``mode`` from the raw calibration JSON."""
    if mode not in DEPTH_MODES:
        raise ImportFailure(f"{where}: depth mode {mode!r} has no depth image (supported: "
                            f"{', '.join(DEPTH_MODES)})")
    try:
        cams = calibration["CalibrationInformation"]["Cameras"]
        cam = next(c for c in cams if c.get("Purpose") == "CALIBRATION_CameraPurposeDepth")
        cx, cy, fx, fy = (float(v) for v in cam["Intrinsics"]["ModelParameters"][:4])
    except (KeyError, TypeError, ValueError, AttributeError, StopIteration):
        raise ImportFailure(f"{where}: calibration has no depth camera intrinsics") from None
    if not (all(math.isfinite(v) for v in (cx, cy, fx, fy)) and fx > 0 and fy > 0):
        raise ImportFailure(f"{where}: calibration's depth intrinsics are not a valid pinhole "
                            f"camera (cx, cy, fx, fy = {cx}, {cy}, {fx}, {fy})")
    (bw, bh), (ox, oy), (w, h) = DEPTH_MODES[mode]
    return Intrinsics(fx=fx * bw, fy=fy * bh, cx=cx * bw - ox - 0.5, cy=cy * bh - oy - 0.5,
                      width=w, height=h)


def read_mkv_depth(path: str | Path, calibration: str | Path | None = None) -> MkvDepth:
    """Every depth frame of an Azure Kinect .mkv, in file order."""
    path = Path(path)
    try:
        container = av.open(str(path))
    except (av.FFmpegError, OSError, UnicodeDecodeError) as exc:
        if _header_only(path):
            raise ImportFailure(f"{path}: the .mkv has a header but no frames (no Matroska "
                                "Cluster: the recording stopped before its first capture, or "
                                "the file was cut); record again or give the complete file"
                                ) from None
        raise ImportFailure(f"{path}: not a readable Matroska file; give the .mkv k4arecorder "
                            f"wrote ({type(exc).__name__}: {exc})") from None
    try:
        with container:
            return _read_depth(container, path, calibration)
    except (av.FFmpegError, UnicodeDecodeError) as exc:  # FFmpeg's errors on a damaged file
        raise ImportFailure(f"{path}: damaged Matroska file; give the complete .mkv "
                            f"({type(exc).__name__}: {exc})") from None


def _read_depth(container: InputContainer, path: Path, calibration: str | Path | None) -> MkvDepth:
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
    w, h = depth.codec_context.width, depth.codec_context.height
    if not (0 < w <= MAX_SIDE and 0 < h <= MAX_SIDE):
        raise ImportFailure(f"{path}: depth track is {w}x{h}, expected 1-{MAX_SIDE} pixels a "
                            "side")
    mode = depth.metadata.get("K4A_DEPTH_MODE", "NFOV_UNBINNED")
    calib, calib_source = _calibration(container, path, calibration)
    intr = depth_intrinsics(calib, mode, str(path))
    if (w, h) != (intr.width, intr.height):
        raise ImportFailure(f"{path}: depth track is {w}x{h}, mode {mode} is "
                            f"{intr.width}x{intr.height}")
    offset_text = container.metadata.get("K4A_START_OFFSET_NS", "0")
    try:
        offset = int(offset_text)
    except ValueError:
        offset = None
    if offset is None or not 0 <= offset < 2**62:
        raise ImportFailure(f"{path}: K4A_START_OFFSET_NS {offset_text[:40]!r} is not a time "
                            "in nanoseconds")
    frame_bytes, budget = w * h * 2, path.stat().st_size
    stamps, frames = [], []
    for pkt in container.demux(depth):
        if pkt.size == 0 or pkt.pts is None:  # the demuxer's end-of-stream packet
            continue
        if pkt.size != frame_bytes:
            raise ImportFailure(f"{path}: depth frame at pts {pkt.pts} has {pkt.size} bytes, "
                                f"expected {frame_bytes}")
        budget -= frame_bytes
        if budget < 0:
            raise ImportFailure(f"{path}: the depth track holds more than the file's "
                                f"{path.stat().st_size} bytes ({len(frames) + 1} frames of "
                                f"{w}x{h}); k4arecorder stores depth frames uncompressed")
        ns = int(round(float(pkt.pts * pkt.time_base) * 1e9)) + offset
        if not 0 <= ns < 2**63:
            raise ImportFailure(f"{path}: depth frame at pts {pkt.pts} has a time outside "
                                "0-2^63 ns")
        stamps.append(ns)
        frames.append(np.frombuffer(bytes(pkt), dtype=">u2").reshape(h, w).astype("<u2"))
    if not frames:
        raise ImportFailure(f"{path}: the .mkv has a header but no frames (its DEPTH track "
                            "holds none); record again or give the complete file")
    return MkvDepth(np.array(stamps, np.int64), frames, intr, mode, calib_source)


#: EBML ids: the file's header, and a Cluster (the element that holds the frames)
_EBML_MAGIC: Final[bytes] = b"\x1a\x45\xdf\xa3"
_CLUSTER_ID: Final[bytes] = b"\x1f\x43\xb6\x75"


def _header_only(path: Path) -> bool:
    """A Matroska file with its EBML header but no Cluster: a recording without frames."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(4)
            if head != _EBML_MAGIC:
                return False
            tail = head
            while chunk := fh.read(1 << 20):
                if _CLUSTER_ID in tail[-3:] + chunk:
                    return False
                tail = chunk
    except OSError:
        return False
    return True


def _calibration(container: InputContainer, path: Path, given: str | Path | None
                 ) -> tuple[dict[str, Any], str]:
    """The calibration JSON and where it came from (for the summary and the metadata)."""
    if given is not None:
        return read_json_object(given), f"--calibration {Path(given).name}"
    att = next((s for s in container.streams if s.type == "attachment"
                and s.name == "calibration.json"), None)
    if att is not None:
        where = f"{path}: attached calibration.json"
        data = parse_json(bytes(att.data).decode("utf-8", "replace").rstrip("\x00"), where)
        if not isinstance(data, dict):
            raise ImportFailure(f"{where}: expected a JSON object at the top level")
        return data, "calibration.json attached to the .mkv"
    if (path.parent / "calibration.json").is_file():
        return (read_json_object(path.parent / "calibration.json"),
                "calibration.json beside the .mkv")
    raise ImportFailure(f"{path}: no calibration.json attached or beside it; give one with "
                        "--calibration")
