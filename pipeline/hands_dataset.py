"""The hand-crop dataset (paper §5.1): one folder, written, read and hashed only here.

A folder holds ``frames.npy`` ((N, 50, 50) uint8 crops, 1 = hand), ``index.parquet`` (one
row per crop, the columns of :data:`FEATURES`), ``info.json`` and ``ingest.json``.
:func:`write_hands`, :func:`read_hands` (the one reader, which checks the files against
``info.json``), :func:`dataset_hash` and :func:`make_info`.

Method: docs/hand-dataset.md.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import pandas as pd

from study.atomic import atomic_dir, write_json
from study.errors import UserError
from study.jsonio import read_json

FORMAT: Final[str] = "tps-lrcn-teleop/hand-crops"
#: major.minor: a reader accepts the same major version
FORMAT_VERSION: Final[str] = "1.0"
FRAMES_FILE: Final[str] = "frames.npy"
INDEX_FILE: Final[str] = "index.parquet"
INFO_FILE: Final[str] = "info.json"
REPORT_FILE: Final[str] = "ingest.json"
#: Every file a dataset folder holds.
HAND_DATASET_FILES: Final[tuple[str, ...]] = (FRAMES_FILE, INDEX_FILE, INFO_FILE, REPORT_FILE)
CROP_SHAPE: Final[tuple[int, int]] = (50, 50)

#: Every feature of the dataset: the crops and the index columns, in index order.
FEATURES: Final[dict[str, dict[str, Any]]] = {
    "image": {"file": FRAMES_FILE, "dtype": "uint8", "shape": list(CROP_SHAPE),
              "units": "binary mask: 1 = hand (depth within threshold_m of the hand), 0 else"},
    "row": {"dtype": "int64", "shape": [], "units": "row of frames.npy (0..N-1)"},
    "participant": {"dtype": "str", "shape": [], "units": "participant id (study.ids)"},
    "episode": {"dtype": "str", "shape": [], "units": "episode id (study.ids)"},
    "frame": {"dtype": "int64", "shape": [], "units": "frame number in its episode"},
    "time": {"dtype": "float64", "shape": [], "units": "s since the episode's first frame"},
    "stamp_ns": {"dtype": "int64", "shape": [], "units": "ns, the frame's stamp"},
    "label": {"dtype": "int8", "shape": [], "units": "0 open, 1 closed, -1 unknown"},
    "valid": {"dtype": "bool", "shape": [], "units": "a hand crop could be cut"},
    "reason": {"dtype": "str", "shape": [], "units": "why not valid ('' when valid)"},
    "u": {"dtype": "float64", "shape": [], "units": "px, hand centre column (NaN if lost)"},
    "v": {"dtype": "float64", "shape": [], "units": "px, hand centre row (NaN if lost)"},
    "hand_depth_m": {"dtype": "float64", "shape": [], "units": "m, depth of the hand"},
    "side_px": {"dtype": "float64", "shape": [], "units": "px, side of the square cut"},
    "hand_fraction": {"dtype": "float64", "shape": [], "units": "fraction of hand pixels"},
}
INDEX_COLUMNS: Final[tuple[str, ...]] = tuple(k for k in FEATURES if k != "image")
#: Columns after INDEX_COLUMNS that an index has only when its episodes record them.
OPTIONAL_FEATURES: Final[dict[str, dict[str, Any]]] = {
    "sdk_hand_state": {"dtype": "int8", "shape": [],
                       "units": "the body tracker's right-hand state (Kinect SDK HandState "
                                "code 0-4, -1 none); only when an episode records "
                                "/body/hand_state"},
}
SDK_HAND_STATE: Final[str] = "sdk_hand_state"


@dataclass(frozen=True)
class HandDataset:
    """A dataset as read: frames (N, 50, 50) uint8 (memory-mapped), the index, its record
    (``info.json``; None for a folder written before records existed) and the hash."""

    frames: np.ndarray
    index: pd.DataFrame
    info: dict[str, Any] | None
    hash: str

    @property
    def crop(self) -> dict[str, Any] | None:
        """The crop configuration the crops were cut with, when recorded."""
        return None if self.info is None else self.info.get("crop")


def dataset_hash(frames: np.ndarray, index: pd.DataFrame) -> str:
    """The one hash recipe: SHA-256 of the crops' bytes, then of pandas' per-row hashes of
    the whole index (column order and dtypes matter); the first 16 hex digits."""
    digest = hashlib.sha256(np.ascontiguousarray(frames).tobytes())
    digest.update(pd.util.hash_pandas_object(index, index=False).to_numpy().tobytes())
    return digest.hexdigest()[:16]


def file_sha256(path: str | os.PathLike[str]) -> str:
    """SHA-256 (hex) of a file's bytes, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _dtype_name(s: pd.Series) -> str:
    if pd.api.types.is_string_dtype(s) or s.dtype == object:
        return "str"
    return str(s.dtype)


def _check_index(index: pd.DataFrame, where: str) -> None:
    cols = tuple(index.columns)
    optional = tuple(c for c in OPTIONAL_FEATURES if c in cols)
    if cols != INDEX_COLUMNS + optional:
        missing = [c for c in INDEX_COLUMNS if c not in cols]
        extra = [c for c in cols if c not in INDEX_COLUMNS and c not in OPTIONAL_FEATURES]
        raise UserError(f"{where}: index columns differ from the format's (missing {missing}, "
                        f"unexpected {extra}); re-run ingest")
    declared = {**FEATURES, **OPTIONAL_FEATURES}
    wrong = {c: _dtype_name(index[c]) for c in INDEX_COLUMNS + optional
             if _dtype_name(index[c]) != declared[c]["dtype"]}
    if wrong:
        raise UserError(f"{where}: column dtypes {wrong}; expected "
                        f"{ {c: declared[c]['dtype'] for c in wrong} }")
    if not (index["row"].to_numpy() == np.arange(len(index))).all():
        raise UserError(f"{where}: column row is not 0..N-1")
    bad = sorted(set(index["label"].unique().tolist()) - {-1, 0, 1})
    if bad:
        raise UserError(f"{where}: label value(s) {bad}; expected -1, 0 or 1")


def _check_frames(frames: np.ndarray, n: int, where: str) -> None:
    if frames.dtype != np.uint8 or frames.ndim != 3 or frames.shape[1:] != CROP_SHAPE:
        raise UserError(f"{where}: {frames.dtype} {frames.shape}; expected uint8 "
                        f"(N, {CROP_SHAPE[0]}, {CROP_SHAPE[1]})")
    if len(frames) != n:
        raise UserError(f"{where}: {len(frames)} frames but the index has {n} rows; re-run "
                        "ingest")


def make_info(frames: np.ndarray, index: pd.DataFrame, crop: dict[str, Any],
              sources: list[dict[str, Any]]) -> dict[str, Any]:
    """The ``info.json`` record of a dataset (see the module docstring).

    sources: one dict per source episode: participant, episode, file, sha256, frames, valid.
    """
    return {"format": FORMAT, "format_version": FORMAT_VERSION,
            "total_frames": int(len(index)), "valid_frames": int(index["valid"].sum()),
            "files": {"frames": FRAMES_FILE, "index": INDEX_FILE},
            "features": {**FEATURES, **{c: f for c, f in OPTIONAL_FEATURES.items()
                                        if c in index.columns}},
            "crop": dict(crop), "source_episodes": sources,
            "dataset_hash": dataset_hash(frames, index)}


def write_hands(out: str | os.PathLike[str], frames: np.ndarray, index: pd.DataFrame,
                crop: dict[str, Any], sources: list[dict[str, Any]],
                report: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write a dataset folder ``out`` (replaced atomically); returns its info record.

    frames (N, 50, 50) uint8; index with the columns of :data:`INDEX_COLUMNS` (dtypes of
    :data:`FEATURES`); crop: the CropConfig as a dict; report: written as ``ingest.json``.
    Checked as :func:`read_hands` checks, before anything is written.
    """
    out = Path(out)
    _check_index(index, f"{out / INDEX_FILE} (to write)")
    _check_frames(frames, len(index), f"{out / FRAMES_FILE} (to write)")
    info = make_info(frames, index, crop, sources)
    with atomic_dir(out) as tmp:
        np.save(tmp / FRAMES_FILE, frames)
        index.to_parquet(tmp / INDEX_FILE, index=False)
        write_json(tmp / INFO_FILE, info)
        if report is not None:
            write_json(tmp / REPORT_FILE, report)
    return info


def read_info(directory: str | os.PathLike[str]) -> dict[str, Any] | None:
    """``info.json`` of a dataset, checked for format and version; None when absent."""
    path = Path(directory) / INFO_FILE
    if not path.is_file():
        return None
    try:
        info = read_json(path)
    except UserError as exc:
        raise UserError(f"{exc}; re-run ingest") from None
    if not isinstance(info, dict) or info.get("format") != FORMAT:
        raise UserError(f"{path}: not a hand-crop dataset record (expected format {FORMAT!r})")
    version = str(info.get("format_version", ""))
    if version.split(".")[0] != FORMAT_VERSION.split(".")[0]:
        raise UserError(f"{path}: format version {version!r} is not readable by this code "
                        f"(reads {FORMAT_VERSION.split('.')[0]}.x); re-run ingest")
    return info


def read_hands(directory: str | os.PathLike[str], verify_hash: bool = True) -> HandDataset:
    """Read a dataset folder: frames memory-mapped, the index, the record and the hash.

    Every file is checked against the format (and against ``info.json`` when present:
    the frame count and, with ``verify_hash``, the dataset hash); a missing or
    inconsistent file is a :class:`UserError`.
    """
    directory = Path(directory)
    frames_path, index_path = directory / FRAMES_FILE, directory / INDEX_FILE
    for p in (frames_path, index_path):
        if not p.is_file():
            raise UserError(f"{p}: missing; run `python -m pipeline ingest` (make ingest) first")
    try:
        frames = np.load(frames_path, mmap_mode="r")
    except (ValueError, OSError) as exc:
        raise UserError(f"{frames_path}: not a readable .npy file ({exc})") from None
    try:
        index = pd.read_parquet(index_path)
    except (OSError, ValueError) as exc:
        raise UserError(f"{index_path}: not a readable parquet file ({exc})") from None
    if len(index) != len(frames):
        raise UserError(f"{directory}: index.parquet and frames.npy disagree "
                        f"({len(index)} rows vs {len(frames)} frames); re-run ingest")
    _check_index(index, str(index_path))
    _check_frames(frames, len(index), str(frames_path))
    info = read_info(directory)
    h = dataset_hash(frames, index)
    if info is not None:
        if int(info.get("total_frames", -1)) != len(index):
            raise UserError(f"{directory / INFO_FILE}: records {info.get('total_frames')} "
                            f"frames, the files hold {len(index)}; re-run ingest")
        if verify_hash and info.get("dataset_hash") != h:
            raise UserError(f"{directory}: dataset hash {h} differs from the recorded "
                            f"{info.get('dataset_hash')} (files changed after ingest); re-run "
                            "ingest")
    return HandDataset(frames, index, info, h)
