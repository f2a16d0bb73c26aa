"""Depth images as ROS drivers publish them -> (H, W) uint16 millimetres, 0 = no reading.

:func:`image_to_mm` decodes ``sensor_msgs/Image`` (``16UC1``, ``32FC1``, ``mono16``),
:func:`compressed_to_mm` ``sensor_msgs/CompressedImage`` (``compressedDepth`` PNG or RVL,
:func:`decode_rvl`; plain PNG ``compressed``); :func:`intrinsics_from_info` and
:func:`scaled_intrinsics` read a CameraInfo. Every decoder checks an image's size against
:data:`pipeline.episode.MAX_SIDE` before it decodes.

Method: docs/episode-format.md, *Depth as drivers write it* and *Refusals*.
"""

from __future__ import annotations

import struct
import zlib
from typing import Any, Final

import cv2
import numpy as np

from pipeline.episode import MAX_SIDE
from pipeline.importers import ImportFailure
from pipeline.kinect import Intrinsics

IMAGE_ENCODINGS: Final[tuple[str, ...]] = ("16UC1", "32FC1", "mono16")
COMPRESSED_FORMATS: Final[tuple[str, ...]] = ("16UC1; compressedDepth [png]",
                                              "32FC1; compressedDepth [png]",
                                              "16UC1; compressedDepth rvl",
                                              "32FC1; compressedDepth rvl",
                                              "16UC1; png compressed", "mono16; png compressed")
SUPPORTED: Final[str] = ("sensor_msgs/Image 16UC1 (mm), 32FC1 (m), mono16 (depth units); "
                         "sensor_msgs/CompressedImage '16UC1; compressedDepth png' or "
                         "'32FC1; compressedDepth png', '16UC1; compressedDepth rvl' or "
                         "'32FC1; compressedDepth rvl', '16UC1; png compressed' or "
                         "'mono16; png compressed'")
_RVL_SIZE = struct.Struct("<II")  # width, height before the RVL stream (compressedDepth rvl)
_NIBBLE_SHIFTS = np.arange(28, -1, -4, dtype=np.uint32)  # first nibble in a word's top bits
_CONFIG_HEADER = struct.Struct("<iff")  # compressed_depth_image_transport::ConfigHeader
_PNG_SIGNATURE: Final[bytes] = b"\x89PNG\r\n\x1a\n"
_PNG_IHDR = struct.Struct(">I4sIIBBBBB")  # length, b"IHDR", width, height, depth, colour, ...


def as_bytes(data: Any, where: str) -> np.ndarray:
    """A message's ``uint8[]`` field (bytes, memoryview, array or list) as a 1-D uint8 array."""
    try:
        if isinstance(data, bytes | bytearray | memoryview):
            return np.frombuffer(data, dtype=np.uint8)
        arr = np.asarray(data)
    except (TypeError, ValueError, OverflowError):
        arr = None
    if arr is not None and arr.dtype != np.uint8 and arr.dtype.kind in "iu" and (
            arr.size == 0 or (arr.min() >= 0 and arr.max() <= 255)):
        arr = arr.astype(np.uint8)  # a list of ints
    if arr is None or arr.dtype != np.uint8 or arr.ndim != 1:
        raise ImportFailure(f"{where}: image data is not a byte array")
    return np.ascontiguousarray(arr)


def metres_to_mm(metres: np.ndarray) -> np.ndarray:
    """(H, W) float metres -> uint16 mm; NaN, inf, <= 0 and > 65.535 m become 0."""
    mm = np.rint(np.asarray(metres, dtype=np.float64) * 1000.0)
    ok = np.isfinite(mm) & (mm > 0) & (mm <= 65535)
    return np.where(ok, mm, 0).astype(np.uint16)


def image_to_mm(msg: Any, where: str, depth_unit_m: float = 0.001) -> np.ndarray:
    """A decoded ``sensor_msgs/Image`` -> (height, width) uint16 mm.

    depth_unit_m: metres per raw unit of a ``mono16`` image (librealsense's Depth Units).
    """
    enc = str(msg.encoding)
    if enc not in IMAGE_ENCODINGS:
        raise ImportFailure(f"{where}: depth encoding {enc!r} is not supported (supported: "
                            f"{SUPPORTED})")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    itemsize = 4 if enc == "32FC1" else 2
    if not (0 < w <= MAX_SIDE and 0 < h <= MAX_SIDE):
        raise ImportFailure(f"{where}: {enc} image is {w}x{h}, expected 1-{MAX_SIDE} pixels a "
                            "side")
    data = as_bytes(msg.data, where)
    if step < w * itemsize or step % itemsize or data.size != step * h:
        raise ImportFailure(f"{where}: {enc} image {w}x{h} with step {step} does not match its "
                            f"{data.size} data bytes")
    order = ">" if msg.is_bigendian else "<"
    kind = "f4" if enc == "32FC1" else "u2"
    arr = data.view(f"{order}{kind}").reshape(h, step // itemsize)[:, :w]
    if enc == "32FC1":
        return metres_to_mm(arr)
    if enc == "16UC1" or abs(depth_unit_m - 0.001) < 1e-9:  # float32 0.001 included
        return np.ascontiguousarray(arr, dtype="<u2")
    return metres_to_mm(arr * depth_unit_m)


def compressed_format(fmt: str) -> tuple[str, str, str] | None:
    """(base encoding, transport, codec) of a CompressedImage ``format`` that holds depth:
    ("16UC1" | "32FC1", "compressedDepth", "png" | "rvl") or ("16UC1" | "mono16",
    "compressed", "png"); None for anything else (colour JPEG/PNG included)."""
    base, _, rest = str(fmt).partition(";")
    base, words = base.strip(), rest.split()
    if words[:1] == ["compressedDepth"] and base in ("16UC1", "32FC1"):
        codec = words[1] if len(words) > 1 else "png"  # older drivers write no codec: PNG
        return (base, "compressedDepth", codec) if codec in ("png", "rvl") else None
    if words[:2] == ["png", "compressed"] and base in ("16UC1", "mono16"):
        return base, "compressed", "png"
    return None


def compressed_to_mm(msg: Any, where: str, depth_unit_m: float = 0.001) -> np.ndarray:
    """A ``sensor_msgs/CompressedImage`` holding depth (:func:`compressed_format`) -> (H, W)
    uint16 mm. depth_unit_m: metres per unit of a ``mono16`` PNG (as for raw mono16)."""
    fmt = str(msg.format)
    parsed = compressed_format(fmt)
    if parsed is None:
        raise ImportFailure(f"{where}: compressed depth format {fmt!r} is not supported "
                            f"(supported: {SUPPORTED})")
    base, transport, codec = parsed
    data = as_bytes(msg.data, where)
    if transport == "compressed":  # image_transport's plain plugin: the PNG, no header
        png = decode_png16(data, f"{where}: png compressed payload")
        if base == "16UC1" or abs(depth_unit_m - 0.001) < 1e-9:
            return png
        return metres_to_mm(png * depth_unit_m)
    if data.size <= _CONFIG_HEADER.size:
        raise ImportFailure(f"{where}: compressedDepth message of {data.size} bytes is too short "
                            f"for its 12-byte header and {codec.upper()} data")
    _, quant_a, quant_b = _CONFIG_HEADER.unpack(data[:_CONFIG_HEADER.size].tobytes())
    if codec == "rvl":
        png = decode_rvl(data[_CONFIG_HEADER.size:], f"{where}: compressedDepth rvl payload")
    else:
        png = decode_png16(data[_CONFIG_HEADER.size:], f"{where}: compressedDepth payload")
    if base == "16UC1":
        return png
    inv = png.astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        metres = np.where(png > 0, quant_a / (inv - quant_b), np.nan)
    return metres_to_mm(metres)


def png_size(data: np.ndarray | bytes, where: str) -> tuple[int, int]:
    """(width, height) from a PNG's IHDR header, checked against :data:`MAX_SIDE`, for a
    16-bit one-channel (greyscale) image: read before anything is decoded."""
    data = as_bytes(data, where)
    head = data[:8 + _PNG_IHDR.size].tobytes()
    if len(head) < 8 + _PNG_IHDR.size or not head.startswith(_PNG_SIGNATURE):
        raise ImportFailure(f"{where}: not a PNG (no PNG signature and IHDR header)")
    length, tag, w, h, bits, colour, *_ = _PNG_IHDR.unpack(head[8:])
    if tag != b"IHDR" or length != 13:
        raise ImportFailure(f"{where}: PNG does not start with its IHDR header")
    if not (0 < w <= MAX_SIDE and 0 < h <= MAX_SIDE):
        raise ImportFailure(f"{where}: PNG header says {w}x{h}, expected 1-{MAX_SIDE} pixels a "
                            "side")
    if bits != 16 or colour != 0:
        raise ImportFailure(f"{where}: PNG of bit depth {bits}, colour type {colour}; expected "
                            "a 16-bit one-channel (greyscale) PNG")
    return w, h


def _check_png_chunks(data: np.ndarray, where: str) -> None:
    """Every chunk of a PNG complete and matching its CRC, up to IEND (so that a damaged or
    truncated PNG is refused here, before libpng reports it on stderr)."""
    buf, pos = memoryview(data), 8  # slices of a memoryview copy nothing
    while pos + 12 <= len(buf):
        length, tag = struct.unpack_from(">I4s", buf, pos)
        end = pos + 12 + length
        if end > len(buf):
            break
        if zlib.crc32(buf[pos + 4:end - 4]) != struct.unpack_from(">I", buf, end - 4)[0]:
            raise ImportFailure(f"{where}: PNG chunk {tag!r} at byte {pos} fails its CRC "
                                "(damaged)")
        if tag == b"IEND":
            return
        pos = end
    raise ImportFailure(f"{where}: PNG ends before its IEND chunk (truncated)")


def decode_png16(data: np.ndarray | bytes, where: str) -> np.ndarray:
    """A 16-bit one-channel PNG -> (H, W) uint16; its header is checked first
    (:func:`png_size`), then its chunks' CRCs, and the decoded image must be the size the
    header said."""
    data = as_bytes(data, where)
    w, h = png_size(data, where)
    _check_png_chunks(data, where)
    try:
        img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:
        raise ImportFailure(f"{where}: PNG does not decode ({str(exc).strip().splitlines()[-1]})"
                            ) from None
    if img is None or img.dtype != np.uint16 or img.shape != (h, w):
        got = "nothing" if img is None else f"{img.dtype} {img.shape}"
        raise ImportFailure(f"{where}: PNG does not decode to the 16-bit one-channel {w}x{h} "
                            f"image its header says (got {got})")
    return img


def decode_rvl(data: np.ndarray | bytes, where: str) -> np.ndarray:
    """The RVL payload of ``compressedDepth rvl`` -> (H, W) uint16 (Wilson 2017, "Fast
    Lossless Depth Image Compression"; ROS 2 image_transport_plugins' ``rvl_codec``).

    Layout: uint32 LE width, uint32 LE height, then 32-bit LE words each holding 8 nibbles,
    the first in the word's top 4 bits. A value is a variable-length code of nibbles, 3
    payload bits each (least significant first) and bit 3 set when another nibble follows.
    The values alternate: a run of zero pixels (its length), a run of non-zero pixels (its
    length), then one value per non-zero pixel, the zig-zag coded difference to the previous
    non-zero pixel (``(delta << 1) ^ (delta >> 31)``; the first is against 0), until
    width x height pixels are decoded; nibbles after that pad the last word. The size is
    checked against :data:`MAX_SIDE` before anything is decoded, and a stream that ends
    early or runs past the image is refused.
    """
    data = as_bytes(data, where)
    if data.size < _RVL_SIZE.size:
        raise ImportFailure(f"{where}: RVL data of {data.size} bytes is too short for its "
                            "width and height")
    w, h = _RVL_SIZE.unpack(data[:_RVL_SIZE.size].tobytes())
    if not (0 < w <= MAX_SIDE and 0 < h <= MAX_SIDE):
        raise ImportFailure(f"{where}: RVL header says {w}x{h}, expected 1-{MAX_SIDE} pixels a "
                            "side")
    body = data[_RVL_SIZE.size:]
    n_pixels = w * h
    if body.size % 4 or body.size == 0 or body.size > 4 * (3 * n_pixels + 2):
        raise ImportFailure(f"{where}: RVL stream of {body.size} bytes is not whole 32-bit words "
                            f"of a {w}x{h} image (damaged)")
    words = body.view("<u4")
    nibbles = ((words[:, None] >> _NIBBLE_SHIFTS[None, :]) & 0xF).ravel().astype(np.int64)
    ends = np.flatnonzero(nibbles < 8)  # the last nibble of each value
    if ends.size == 0:
        raise ImportFailure(f"{where}: RVL stream holds no complete value (damaged)")
    starts = np.r_[0, ends[:-1] + 1]
    lengths = ends - starts + 1
    if lengths.max() > 9:  # 9 nibbles carry 27 bits: a run of 8192^2 pixels at most
        raise ImportFailure(f"{where}: RVL stream has a value of {lengths.max()} nibbles "
                            "(damaged)")
    used = int(ends[-1]) + 1
    pos = np.arange(used) - np.repeat(starts, lengths)
    values = np.zeros(ends.size, np.int64)
    np.add.at(values, np.repeat(np.arange(ends.size), lengths),
              (nibbles[:used] & 7) << (3 * pos))
    # walk the runs (one step a run, not a pixel): where each non-zero pixel and its value is
    out_pos, val_idx = [], []
    i, pixel, n_values = 0, 0, int(values.size)
    vals = values.tolist()
    while pixel < n_pixels:
        if i + 1 >= n_values:
            raise ImportFailure(f"{where}: RVL stream ends after {pixel} of {n_pixels} pixels "
                                "(truncated)")
        zeros, nonzeros = vals[i], vals[i + 1]
        pixel += zeros
        if pixel + nonzeros > n_pixels or i + 2 + nonzeros > n_values:
            raise ImportFailure(f"{where}: RVL runs do not fit the {w}x{h} image (damaged or "
                                "truncated)")
        if nonzeros:
            out_pos.append((pixel, nonzeros))
            val_idx.append((i + 2, nonzeros))
        pixel += nonzeros
        i += 2 + nonzeros
    out = np.zeros(n_pixels, np.uint16)
    if out_pos:
        starts_px = np.array([p for p, _ in out_pos], np.int64)
        counts = np.array([c for _, c in out_pos], np.int64)
        first_val = np.array([v for v, _ in val_idx], np.int64)
        offsets = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        zigzag = values[np.repeat(first_val, counts) + offsets]
        delta = (zigzag >> 1) ^ -(zigzag & 1)
        # each pixel is the previous non-zero pixel plus its delta, modulo 2^16 (uint16)
        out[np.repeat(starts_px, counts) + offsets] = (np.cumsum(delta) & 0xFFFF
                                                       ).astype(np.uint16)
    return out.reshape(h, w)


def encode_compressed_depth(depth: np.ndarray, base: str = "16UC1", depth_max_m: float = 10.0,
                            quantization: float = 100.0) -> bytes:
    """The compressedDepth payload image_transport writes (for round-trip tests and tools).

    depth: (H, W) uint16 mm for ``16UC1`` or float32 metres (NaN = none) for ``32FC1``.
    """
    if base == "16UC1":
        header = _CONFIG_HEADER.pack(0, 0.0, 0.0)
        img = np.where(depth > depth_max_m * 1000.0, 0, depth).astype(np.uint16)
    else:
        quant_a = quantization * (quantization + 1.0)
        quant_b = 1.0 - quant_a / depth_max_m
        header = _CONFIG_HEADER.pack(0, quant_a, quant_b)
        d = np.asarray(depth, dtype=np.float32)
        ok = np.isfinite(d) & (d > 0) & (d < depth_max_m)
        inv = np.zeros(d.shape, dtype=np.float32)
        inv[ok] = quant_a / d[ok] + quant_b
        img = inv.astype(np.uint16)
    ok, png = cv2.imencode(".png", img)
    if not ok:
        raise RuntimeError("cv2.imencode failed")
    return header + png.tobytes()


def intrinsics_from_info(msg: Any, where: str) -> Intrinsics:
    """``sensor_msgs/CameraInfo`` (ROS 1 ``K`` or ROS 2 ``k``) -> pinhole :class:`Intrinsics`."""
    k = getattr(msg, "k", None)
    if k is None:
        k = getattr(msg, "K", None)
    k = [float(v) for v in (k if k is not None else [])]
    w, h = int(msg.width), int(msg.height)
    if len(k) != 9 or not np.all(np.isfinite(k)) or k[0] <= 0 or k[4] <= 0 or w <= 0 or h <= 0:
        raise ImportFailure(f"{where}: camera info is not a valid pinhole camera "
                            f"({w}x{h}, K={k})")
    return Intrinsics(fx=k[0], fy=k[4], cx=k[2], cy=k[5], width=w, height=h)


def scaled_intrinsics(intr: Intrinsics, width: int, height: int, where: str) -> Intrinsics:
    """``intr`` for an image of ``width`` x ``height`` (binning or a half-size stream)."""
    if (width, height) == (intr.width, intr.height):
        return intr
    sx, sy = width / intr.width, height / intr.height
    if abs(sx - sy) > 1e-6:
        raise ImportFailure(f"{where}: depth images are {width}x{height} but the camera info is "
                            f"{intr.width}x{intr.height}; name the depth stream's own camera "
                            "info with --info-topic")
    return Intrinsics(fx=intr.fx * sx, fy=intr.fy * sy, cx=(intr.cx + 0.5) * sx - 0.5,
                      cy=(intr.cy + 0.5) * sy - 0.5, width=width, height=height)
