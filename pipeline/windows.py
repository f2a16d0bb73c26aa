"""Sliding windows over hand crops, and cross-validation folds (paper §5.2, §6.1).

A window of ``n`` frames ends at frame t of one episode and holds frames t-n+1 .. t of that
same episode; its label is frame t's label. Windows are built from indices into
``frames.npy`` (no image copies) and never cross an episode. Folds are built from episodes
or people, never from windows, so no recording contributes to both sides of a split.
"""

from __future__ import annotations

from typing import Final

import numpy as np
import pandas as pd

from study.errors import UserError

PROTOCOLS = ("episode", "person")


def window_ends(index: pd.DataFrame, n: int, require_valid: bool = True,
                require_label: bool = True) -> np.ndarray:
    """Rows (into frames.npy) of the last frame of every admissible n-frame window.

    A window is admissible when its n frames are consecutive frames of one episode, all
    valid crops (if ``require_valid``) and the last one is labelled (if ``require_label``).
    """
    if n < 1:
        raise ValueError("window length n must be >= 1")
    ends = []
    for _, ep in index.groupby(["participant", "episode"], sort=True):
        ep = ep.sort_values("frame")
        rows = ep["row"].to_numpy()
        frame = ep["frame"].to_numpy()
        ok = ep["valid"].to_numpy() if require_valid else np.ones(len(ep), bool)
        # run length of consecutive admissible frames ending at each position
        run = np.zeros(len(ep), dtype=np.int64)
        for i in range(len(ep)):
            contiguous = i > 0 and frame[i] == frame[i - 1] + 1
            run[i] = (run[i - 1] + 1 if contiguous else 1) if ok[i] else 0
        good = run >= n
        if require_label:
            good &= ep["label"].to_numpy() >= 0
        ends.append(rows[good])
    return np.concatenate(ends) if ends else np.zeros(0, dtype=np.int64)


def folds(index: pd.DataFrame, protocol: str = "episode") -> list[tuple[set, set]]:
    """Two folds as (train keys, test keys); keys are (participant, episode) pairs.

    "episode": the paper's 2-fold split by episode: each person's episodes alternate
    between the folds (sorted episode ids), so both folds see every person.
    "person": people split into two groups (alternating over sorted ids); no person in both.
    """
    if protocol not in PROTOCOLS:
        raise UserError(f"unknown protocol {protocol!r}: expected one of {', '.join(PROTOCOLS)}")
    keys = sorted(set(zip(index["participant"], index["episode"], strict=True)))
    halves: list[set] = [set(), set()]
    if protocol == "episode":
        by_person: dict[str, list] = {}
        for k in keys:
            by_person.setdefault(k[0], []).append(k)
        for eps in by_person.values():
            for i, k in enumerate(sorted(eps, key=lambda k: k[1])):
                halves[i % 2].add(k)
    else:
        people = sorted({k[0] for k in keys})
        group = {p: i % 2 for i, p in enumerate(people)}
        for k in keys:
            halves[group[k[0]]].add(k)
    if not halves[0] or not halves[1]:
        raise UserError(f"cannot make 2 folds by {protocol}: the dataset has "
                        f"{len(keys)} episode(s) of {len({k[0] for k in keys})} person(s)")
    return [(halves[1], halves[0]), (halves[0], halves[1])]


def rows_of(index: pd.DataFrame, keys: set, ends: np.ndarray) -> np.ndarray:
    """The subset of window ``ends`` whose episode is in ``keys``."""
    ep_key = list(zip(index["participant"].to_numpy()[ends], index["episode"].to_numpy()[ends],
                      strict=True))
    return ends[np.array([k in keys for k in ep_key], dtype=bool)]


def label_change_distance(index: pd.DataFrame) -> np.ndarray:
    """(N,) frames from each row to the nearest change of label in its episode, by frame
    number: 0 for the last frame before a change and the first after it, 1 one frame
    further, ...; ``len(index)`` where the episode's label never changes."""
    out = np.full(len(index), len(index), dtype=np.int64)
    for rows in index.groupby(["participant", "episode"], sort=False).indices.values():
        rows = rows[np.argsort(index["frame"].to_numpy()[rows], kind="stable")]
        y = index["label"].to_numpy()[rows]
        change = np.flatnonzero(y[1:] != y[:-1]) + 1  # first position of each new label
        if not len(change):
            continue
        i = np.arange(len(rows))
        after = np.searchsorted(change, i, side="right")  # changes at or before i: < after
        before_d = np.where(after > 0, i - change[np.maximum(after - 1, 0)], len(index))
        next_d = np.where(after < len(change),
                          change[np.minimum(after, len(change) - 1)] - 1 - i, len(index))
        out[rows] = np.minimum(before_d, next_d)
    return out


#: bins of :func:`label_distance_counts`: 0, 1, 2, 3 or more frames to the nearest change
DISTANCE_BINS: Final[tuple[str, ...]] = ("0", "1", "2", "3+")


def label_distance_counts(distance: np.ndarray, wrong: np.ndarray) -> tuple[list[int], list[int]]:
    """Test frames and errors per :data:`DISTANCE_BINS` -> (frames, errors), 4 counts each.

    distance: (M,) :func:`label_change_distance` of each test frame; wrong: (M,) bool."""
    binned = np.minimum(distance, len(DISTANCE_BINS) - 1)
    return ([int((binned == k).sum()) for k in range(len(DISTANCE_BINS))],
            [int((wrong & (binned == k)).sum()) for k in range(len(DISTANCE_BINS))])
