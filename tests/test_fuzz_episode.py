"""Fuzzing the episode reader and the import decoders: damaged bytes end in a UserError.

Whatever is truncated, flipped or overwritten, reading an episode (what ingest, viz and
calibrate do) and decoding a recorded depth message either succeed or raise
:class:`~study.errors.UserError`; never any other exception. Bounded: 80 examples a test,
derandomised, so the file runs in seconds and the same way every time
(``FUZZ_EXAMPLES=5000 FUZZ_SEED=1`` runs a longer, random search).
"""

from __future__ import annotations

import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from _fixtures_data import small_episode
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from pipeline.episode import MAX_SIDE, Episode, open_episode, write_episode
from pipeline.importers.depth import (
    compressed_to_mm,
    decode_png16,
    encode_compressed_depth,
    image_to_mm,
)
from pipeline.kinect import Intrinsics
from study.errors import UserError

ROOT = Path(__file__).resolve().parents[1]
FUZZ = settings(max_examples=int(os.environ.get("FUZZ_EXAMPLES", "80")), deadline=None,
                derandomize="FUZZ_SEED" not in os.environ, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])


def tiny_episode(n: int = 4) -> Episode:
    """A synthetic episode cut to a 32 x 24 window (K moved with it), with SDK hand states:
    every topic of the format in a file of a few tens of kilobytes."""
    ep = small_episode(n_frames=n)[0]
    x0, y0, w, h = 240, 200, 32, 24
    intr = ep.intrinsics
    small = Intrinsics(fx=intr.fx, fy=intr.fy, cx=intr.cx - x0, cy=intr.cy - y0, width=w,
                       height=h)
    states = np.array([2, 3, -1, 4] * n, np.int8)[:n]
    return Episode(ep.meta, ep.stamps_ns, ep.joints,
                   np.ascontiguousarray(ep.depth_mm[:, y0:y0 + h, x0:x0 + w]), ep.labels,
                   None, small, states)


@pytest.fixture(scope="module")
def episodes(tmp_path_factory) -> dict[str, bytes]:
    """The bytes of one tiny episode per chunk compression (small chunks: several of them)."""
    folder = tmp_path_factory.mktemp("fuzz")
    ep = tiny_episode()
    return {c: write_episode(folder / f"syn01_{c}.mcap", ep, chunk_size=2048,
                             compression=c).read_bytes() for c in ("zstd", "lz4", "none")}


def outcome(exc: UserError) -> str:
    """The kind of refusal, for hypothesis' statistics (``--hypothesis-show-statistics``)."""
    return str(exc).split(": ", 2)[-1][:28]


def record_starts(data: bytes) -> list[int]:
    """Offsets of an MCAP's records (opcode, length, fields), those inside uncompressed
    chunks included: where a damaged byte is a damaged length, string, id or time."""
    starts, pos = [], 8
    while pos + 9 <= len(data):
        opcode, length = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        starts.append(pos)
        if opcode == 0x06:  # Chunk: times, sizes, crc, compression, then its records
            (n,) = struct.unpack_from("<I", data, pos + 9 + 28)
            if data[pos + 9 + 32:pos + 9 + 32 + n] == b"":
                inner = pos + 9 + 32 + n + 8
                starts += [inner + s - 8 for s in record_starts(b"\0" * 8 + data[
                    inner:pos + 9 + length])]
        pos += 9 + length
    return starts


def mutate(data: bytes, edits: list[tuple[str, float | tuple[float, int], int]],
           cut: float | None, keep: int = 0, anchors: list[int] | None = None) -> bytes:
    """``data`` with bits flipped (``("flip", where, bit)``) and bytes overwritten
    (``("set", where, value)``), then a fraction of it cut off the end (the first ``keep``
    bytes always stay). ``where``: a fraction of the length past ``keep``, or (a fraction of
    ``anchors``, an offset from that anchor)."""
    buf = bytearray(data)
    span = len(buf) - keep
    for what, where, value in edits:
        if isinstance(where, tuple) and anchors:
            i = anchors[min(int(where[0] * len(anchors)), len(anchors) - 1)] + where[1]
        else:
            i = keep + int((where[0] if isinstance(where, tuple) else where) * span)
        i = min(max(i, keep), len(buf) - 1)
        buf[i] = buf[i] ^ (1 << (value % 8)) if what == "flip" else value
    if cut is not None:
        buf = buf[:len(buf) - int(cut * span)]
    return bytes(buf)


fraction = st.floats(0.0, 1.0)
where = st.one_of(fraction, st.tuples(fraction, st.integers(0, 48)),  # anywhere, or near
                st.tuples(fraction, st.integers(0, 16)))  # a record start (its fields)
edit = st.tuples(st.sampled_from(["flip", "flip", "set"]), where, st.integers(0, 255))
edits = st.lists(edit, min_size=1, max_size=4)
damage = st.one_of(  # edits, a cut, or both
    st.tuples(edits, st.none()), st.tuples(st.just([]), fraction), st.tuples(edits, fraction))


@FUZZ
@given(compression=st.sampled_from(["zstd", "lz4", "none"]), damage=damage,
       salvage=st.booleans())
def test_damaged_episode_reads_or_raises_user_error(episodes, tmp_path, compression, damage,
                                                    salvage):
    path = tmp_path / "damaged.mcap"
    # the 8 magic bytes stay: a file without them is refused at once (test_episode_format)
    data = episodes[compression]
    path.write_bytes(mutate(data, *damage, keep=8, anchors=record_starts(data)))
    try:
        reader = open_episode(path, salvage=salvage, kind="hands")  # what ingest calls
        for frame in reader.frames():
            assert frame.depth_mm.shape == (24, 32) and frame.joints.shape == (25, 3)
        event("read")
    except UserError as exc:
        assert str(path) in str(exc) and "\n" not in str(exc)
        event(outcome(exc))


# ----------------------------------------------------------------------------- decoders

def _recrc(png: bytearray) -> bytearray:
    """Every complete PNG chunk given its right CRC again (so that a mutation reaches the
    header checks and libpng, not only the CRC check)."""
    pos = 8
    while pos + 12 <= len(png):
        (length,) = struct.unpack_from(">I", png, pos)
        end = pos + 12 + length
        if end > len(png):
            break
        png[end - 4:end] = struct.pack(">I", zlib.crc32(png[pos + 4:end - 4]))
        pos = end
    return png


@pytest.fixture(scope="module")
def payloads() -> dict[str, bytes]:
    img = (np.arange(24 * 32).reshape(24, 32) * 7 % 5000).astype(np.uint16)
    metres = np.where(img > 0, img / 1000.0, np.nan).astype(np.float32)
    return {"16UC1": encode_compressed_depth(img), "32FC1": encode_compressed_depth(metres,
                                                                                    "32FC1")}


sides = st.integers(-2, 64) | st.integers(MAX_SIDE - 1, 2**32 - 1)
maybe_side = st.one_of(st.none(), st.none(), sides)  # mostly the PNG's own size
formats = st.one_of(st.just("{}; compressedDepth png"), st.just("{}; compressedDepth"),
                    st.sampled_from(["{}; png", "{}; compressedDepth rvl", "", "{}"]))


@FUZZ
@given(base=st.sampled_from(["16UC1", "32FC1"]), damage=damage | st.just(([], None)),
       width=maybe_side, height=maybe_side, fix_crcs=st.booleans(), fmt=formats)
def test_compressed_depth_decodes_or_raises_user_error(payloads, base, damage, width, height,
                                                       fix_crcs, fmt):
    data = bytearray(mutate(payloads[base], *damage))
    png_at = 12  # the compressedDepth ConfigHeader, then the PNG: IHDR width/height at 16-24
    for offset, value in ((16, width), (20, height)):
        if value is not None and len(data) >= png_at + offset + 4:
            data[png_at + offset:png_at + offset + 4] = struct.pack(">I", value % 2**32)
    if fix_crcs:
        data[png_at:] = _recrc(data[png_at:])
    msg = SimpleNamespace(format=fmt.format(base), data=np.frombuffer(bytes(data), np.uint8))
    try:
        mm = compressed_to_mm(msg, "t")
    except UserError as exc:
        event(outcome(exc))
        return
    event("decoded")
    assert mm.dtype == np.uint16 and mm.ndim == 2
    assert 0 < mm.shape[0] <= MAX_SIDE and 0 < mm.shape[1] <= MAX_SIDE


@FUZZ
@given(h=st.integers(1, 16), w=st.integers(1, 16), seed=st.integers(0, 2**16),
       channels=st.sampled_from([1, 1, 1, 3]), depth=st.sampled_from([np.uint16, np.uint16,
                                                                     np.uint8]),
       damage=damage | st.just(([], None)), fix_crcs=st.booleans(),
       which=st.integers(0, 4), junk=st.binary(max_size=64))
def test_png_decoder_on_damaged_pngs(h, w, seed, channels, depth, damage, fix_crcs, which,
                                     junk):
    """A plain 16-bit PNG (what a compressed transport holds): PNGs of other depths and
    channel counts, damaged ones (CRCs right again or not), or arbitrary bytes."""
    if which == 0:
        blob = junk
    else:
        shape = (h, w) if channels == 1 else (h, w, channels)
        img = np.random.default_rng(seed).integers(0, np.iinfo(depth).max, shape).astype(depth)
        png = bytearray(mutate(cv2.imencode(".png", img)[1].tobytes(), *damage, keep=8))
        blob = bytes(_recrc(png) if fix_crcs else png)
    try:
        img = decode_png16(blob, "t")
    except UserError as exc:
        event(outcome(exc))
        return
    event("decoded")
    assert img.dtype == np.uint16 and img.ndim == 2


@st.composite
def raw_images(draw):
    """(encoding, height, width, step, data length): mostly consistent headers (a padded
    step, the data they imply), sometimes one field off or absurd."""
    encoding = draw(st.sampled_from(["16UC1", "32FC1", "mono16"] * 3 + ["8UC1", "rgb8", ""]))
    itemsize = 4 if encoding == "32FC1" else 2
    height, width = draw(st.integers(1, 40)), draw(st.integers(1, 40))
    step = width * itemsize + draw(st.sampled_from([0, 0, 0, 1, 2, 4, 8]))
    n = step * height
    fields = {"height": height, "width": width, "step": step, "n": n}
    for name in draw(st.lists(st.sampled_from(sorted(fields)), max_size=2, unique=True)):
        fields[name] = draw(st.integers(-4, 64) | st.integers(MAX_SIDE - 1, 2**33))
    fields["n"] = max(0, min(fields["n"], 20_000))
    return encoding, fields["height"], fields["width"], fields["step"], fields["n"]


@FUZZ
@given(image=raw_images(), bigendian=st.integers(0, 255), seed=st.integers(0, 2**16),
       unit=st.sampled_from([0.001, 0.000125, 1.0, 1e-9]), as_bytes=st.booleans())
def test_raw_image_decodes_or_raises_user_error(image, bigendian, seed, unit, as_bytes):
    encoding, height, width, step, n = image
    raw = bytes(np.random.default_rng(seed).integers(0, 256, n, dtype=np.uint8))
    msg = SimpleNamespace(encoding=encoding, height=height, width=width, step=step,
                          is_bigendian=bigendian,
                          data=raw if as_bytes else np.frombuffer(raw, np.uint8))
    try:
        mm = image_to_mm(msg, "t", depth_unit_m=unit)
    except UserError as exc:
        event(outcome(exc))
        return
    event("decoded")
    assert mm.shape == (height, width) and mm.dtype == np.uint16


# ----------------------------------------------------------------------------- the CLI

def _files(folder: Path) -> set[Path]:
    return {p for p in folder.rglob("*")}


@pytest.mark.parametrize("damage", ["head16", "flip"])
def test_ingest_cli_on_a_damaged_file_is_one_line_exit_2(episodes, tmp_path, damage):
    """``head -c 16 ep.mcap > t.mcap; python -m pipeline ingest t.mcap --out x``: exit 2,
    one line on stderr, no traceback, nothing written outside --out."""
    data = episodes["zstd"]
    bad = tmp_path / "t.mcap"
    if damage == "head16":
        bad.write_bytes(data[:16])
    else:  # a bit of the first chunk's compressed stream (a zstd error, not only a CRC)
        bad.write_bytes(mutate(data, [("flip", 0.05, 3)], None))
    before = _files(tmp_path)
    out = tmp_path / "x"
    r = subprocess.run([sys.executable, "-m", "pipeline", "ingest", str(bad), "--out", str(out)],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert str(bad) in lines[0] and "corrupt" in lines[0]
    assert {p for p in _files(tmp_path) - before if out not in p.parents and p != out} == set()
