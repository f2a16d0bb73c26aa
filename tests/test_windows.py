"""Sliding windows stay inside one episode and carry the last frame's label; folds."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.windows import folds, rows_of, window_ends
from study.errors import UserError


def make_index(lengths: dict[tuple[str, str], int], invalid: set[int] = frozenset()):
    rows = []
    for (p, e), n in lengths.items():
        for f in range(n):
            rows.append((p, e, f))
    idx = pd.DataFrame(rows, columns=["participant", "episode", "frame"])
    idx.insert(0, "row", np.arange(len(idx)))
    rng = np.random.default_rng(0)
    idx["label"] = rng.integers(0, 2, len(idx)).astype(np.int8)
    idx["valid"] = ~idx["row"].isin(invalid)
    return idx


@pytest.mark.parametrize("n", [1, 5, 15])
def test_windows_never_cross_episodes(n):
    idx = make_index({("a1", "e1"): 20, ("a1", "e2"): 7, ("b1", "e1"): 16}, invalid={30})
    ends = window_ends(idx, n)
    for end in ends:
        rows = end + np.arange(-n + 1, 1)
        assert len(set(zip(idx.participant[rows], idx.episode[rows], strict=True))) == 1
        assert (np.diff(idx.frame.to_numpy()[rows]) == 1).all()
        assert idx.valid.to_numpy()[rows].all()
    # brute force: every (episode, end) whose n frames are all valid
    expected = 0
    for _, ep in idx.groupby(["participant", "episode"]):
        valid = ep.valid.to_numpy()
        expected += sum(valid[e - n + 1:e + 1].all() for e in range(n - 1, len(ep)))
    assert len(ends) == expected


def test_episode_folds_put_each_persons_episodes_on_both_sides():
    idx = make_index({(p, e): 3 for p in ("a1", "b1", "c1") for e in ("e1", "e2")})
    (tr0, te0), (tr1, te1) = folds(idx, "episode")
    assert tr0 == te1 and tr1 == te0 and not (tr0 & te0)
    assert {k[0] for k in te0} == {k[0] for k in te1} == {"a1", "b1", "c1"}


def test_person_folds_share_no_person():
    idx = make_index({(p, e): 3 for p in ("a1", "b1", "c1", "d1") for e in ("e1", "e2")})
    for train, test in folds(idx, "person"):
        assert not ({k[0] for k in train} & {k[0] for k in test})
        ends = window_ends(idx, 1)
        sel = rows_of(idx, test, ends)
        assert set(idx.participant[sel]) == {k[0] for k in test}


def test_unknown_protocol_and_too_small_dataset():
    idx = make_index({("a1", "e1"): 3})
    with pytest.raises(UserError, match="unknown protocol"):
        folds(idx, "window")
    with pytest.raises(UserError, match="cannot make 2 folds"):
        folds(idx, "person")


def test_label_change_distance_counts_frames_to_the_nearest_change_in_the_episode():
    import pandas as pd

    from pipeline.windows import label_change_distance

    y = [0, 0, 0, 1, 1, 1, 1, 1, 0]
    idx = pd.DataFrame({"participant": ["a"] * 9 + ["b"] * 3, "episode": ["e1"] * 12,
                        "frame": list(range(9)) + [0, 1, 2], "label": y + [1, 1, 1]})
    # shuffled rows: the distance follows the frame order within each episode
    perm = np.random.default_rng(0).permutation(len(idx))
    d = label_change_distance(idx.iloc[perm].reset_index(drop=True))
    want = np.array([2, 1, 0, 0, 1, 2, 1, 0, 0, 12, 12, 12])
    assert np.array_equal(d, want[perm])
