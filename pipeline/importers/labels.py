"""Frame labels from a topic or a CSV of time ranges.

Hands episodes: 0 open, 1 closed (also the words ``open`` / ``closed``). Calibration
episodes: the prompted keypose 0-15, 16 = arm stretch. CSV columns ``start_s,end_s,label``,
seconds from the first frame of the recording; a frame with start_s <= t < end_s takes the
label; frames in no range stay unlabelled.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline.episode import UNKNOWN
from pipeline.importers import ImportFailure
from pipeline.importers.matching import match_to_frames, take

_WORDS = {"open": 0, "closed": 1}
MAX_LABEL = {"hands": 1, "calibration": 16}


def _value(raw: Any, kind: str, where: str) -> int:
    text = str(raw).strip().lower()
    if text in _WORDS and kind == "hands":
        value = _WORDS[text]
    elif text in ("true", "false"):
        value = int(text == "true")
    else:
        try:
            value = int(float(text))
        except ValueError:
            raise ImportFailure(f"{where}: label {raw!r} is not a number or open/closed"
                                ) from None
    if not 0 <= value <= MAX_LABEL[kind]:
        raise ImportFailure(f"{where}: label {value} out of range for a {kind!r} episode "
                            f"(0-{MAX_LABEL[kind]})")
    return value


def labels_from_csv(path: str | Path, frame_stamps: np.ndarray, kind: str) -> np.ndarray:
    """(T,) int8 labels of the frames from a CSV of time ranges."""
    path = Path(path)
    try:
        table = pd.read_csv(path)
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        raise ImportFailure(f"{path}: not a readable labels CSV ({type(exc).__name__})"
                            ) from None
    missing = {"start_s", "end_s", "label"} - set(table.columns)
    if missing:
        raise ImportFailure(f"{path}: labels CSV lacks columns {sorted(missing)} (expected "
                            "start_s,end_s,label)")
    t = (frame_stamps - frame_stamps[0]) / 1e9
    out = np.full(len(frame_stamps), UNKNOWN, np.int8)
    for i, row in table.iterrows():
        where = f"{path}: row {int(i) + 2}"
        try:
            start, end = float(row["start_s"]), float(row["end_s"])
        except (TypeError, ValueError):
            raise ImportFailure(f"{where}: start_s/end_s are not numbers") from None
        if not (np.isfinite(start) and np.isfinite(end)) or end <= start:
            raise ImportFailure(f"{where}: time range {start}-{end} s is empty or not finite")
        value = _value(row["label"], kind, where)
        inside = (t >= start) & (t < end)
        clash = inside & (out != UNKNOWN) & (out != value)
        if clash.any():
            raise ImportFailure(f"{where}: range {start}-{end} s overlaps another with a "
                                "different label")
        out[inside] = value
    return out


def labels_from_messages(messages: Iterable[tuple[int, Any]], frame_stamps: np.ndarray,
                         kind: str, where: str) -> np.ndarray:
    """(T,) int8 labels matched by nearest stamp from (stamp ns, std_msgs message) pairs."""
    pairs = sorted((s, _value(m.data, kind, where)) for s, m in messages)
    if not pairs:
        raise ImportFailure(f"{where}: holds no label messages")
    stamps = np.array([s for s, _ in pairs], np.int64)
    values = np.array([v for _, v in pairs], np.int8)
    idx = match_to_frames(frame_stamps, stamps, f"labels {where}", "the frames")
    return take(values, idx, UNKNOWN)
