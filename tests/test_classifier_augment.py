"""Training augmentation: one transform per window, binary crops, the paper's method untouched."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _fixtures_classifier import blob

from pipeline.classify.model.augment import (
    AugmentConfig,
    augment_crops,
    occluder_mask,
    profile_augment,
    temporal_rows,
)
from pipeline.classify.model.networks import CNNConfig, LRCNConfig, build_model
from pipeline.classify.model.train import TrainConfig, WindowSet, fit
from study.errors import UserError


def crops(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.stack([blob(rng, bool(i % 2), 0.0) for i in range(n)])


def test_frames_of_one_group_share_the_transform():
    c = crops(1)
    stack = np.repeat(c, 6, axis=0)
    cfg = AugmentConfig(edge_dropout=0.0, pixel_dropout=0.0, probability=1.0)
    out = augment_crops(stack, np.array([0, 0, 0, 1, 1, 1]), cfg, np.random.default_rng(3))
    assert set(np.unique(out)) <= {0, 1} and out.dtype == np.uint8
    assert (out[0] == out[1]).all() and (out[1] == out[2]).all()
    assert (out[3] == out[4]).all()
    assert not (out[0] == out[3]).all()  # another window, another transform


def test_zero_ranges_are_the_identity_and_input_is_not_modified():
    c = crops(4)
    before = c.copy()
    cfg = AugmentConfig(rotation_deg=0, scale=0, shift_px=0, morph_px=0, edge_dropout=0,
                        pixel_dropout=0)
    out = augment_crops(c, np.arange(4), cfg, np.random.default_rng(0))
    assert (out == c).all() and (c == before).all()


def test_rotation_by_90_degrees_turns_the_hand():
    c = crops(1)  # open hand: fingers up
    cfg = AugmentConfig(rotation_deg=90, scale=0, shift_px=0, morph_px=0, edge_dropout=0,
                        pixel_dropout=0, probability=1.0)
    rng = np.random.default_rng(0)
    out = augment_crops(np.repeat(c, 200, 0), np.arange(200), cfg, rng)
    # the pixel count survives a rotation (up to resampling and pixels rotated out)
    assert abs(out.sum((1, 2)).mean() - c.sum()) < 0.1 * c.sum()
    assert (out != c).any(axis=(1, 2)).mean() > 0.9


def test_dilation_grows_and_erosion_shrinks():
    c = crops(1)
    base = dict(rotation_deg=0, scale=0, shift_px=0, edge_dropout=0, pixel_dropout=0,
                probability=1.0, morph_px=2)
    out = augment_crops(np.repeat(c, 40, 0), np.arange(40), AugmentConfig(**base),
                        np.random.default_rng(1))
    sums = out.sum((1, 2))
    assert sums.max() > c.sum() > sums.min()


def test_occluders_only_add_mass_and_keep_off_the_crop_centre():
    c = crops(6)
    cfg = AugmentConfig(rotation_deg=0, scale=0, shift_px=0, morph_px=0, edge_dropout=0,
                        pixel_dropout=0, probability=1.0, occluder=1.0, occluder_gap=0.2)
    out = augment_crops(np.repeat(c, 30, 0), np.arange(180), cfg, np.random.default_rng(2))
    src = np.repeat(c, 30, 0)
    assert (out >= src).all()  # merged into the silhouette: nothing removed
    assert (out != src).any(axis=(1, 2)).mean() > 0.8
    size = c.shape[-1]
    yy, xx = np.mgrid[0:size, 0:size] - (size - 1) / 2.0
    centre = xx ** 2 + yy ** 2 <= (0.2 * size) ** 2
    assert (out[:, centre] == src[:, centre]).all()


def test_occluder_masks_are_binary_and_leave_the_gap_free():
    rng = np.random.default_rng(0)
    size, gap = 50, 0.25
    yy, xx = np.mgrid[0:size, 0:size] - (size - 1) / 2.0
    centre = xx ** 2 + yy ** 2 <= (gap * size) ** 2
    masks = np.stack([occluder_mask(rng, size, gap) for _ in range(300)])
    assert set(np.unique(masks)) == {0, 1} and not masks[:, centre].any()
    cover = masks.mean((1, 2))
    assert 0.02 < np.median(cover) < 0.3  # an edge of the crop, never most of it


def test_occluders_come_only_with_augmented_windows():
    c = crops(8)
    cfg = AugmentConfig(probability=0.0, occluder=1.0)
    assert (augment_crops(c, np.arange(8), cfg, np.random.default_rng(5)) == c).all()


def test_bad_config_is_a_user_error():
    with pytest.raises(UserError):
        AugmentConfig.from_dict({"rotation": 10})
    with pytest.raises(UserError):
        AugmentConfig(scale=1.5)
    with pytest.raises(UserError):
        AugmentConfig(occluder_gap=0.6)
    assert profile_augment(None) is None
    assert profile_augment({"enabled": False}) is None


@pytest.mark.parametrize("cfg,block", [(CNNConfig((5,), 2, (4, 0), (0.0, 0.0)), 1),
                                       (LRCNConfig((5,), 2, 3, (0.0, 0.0), n=3), 1),
                                       (LRCNConfig((5,), 2, 3, (0.0, 0.0), n=3), 4)])
def test_fit_calls_the_hook_with_one_group_per_window(cfg, block):
    frames = crops(40)
    rows = np.arange(2, 40)[:, None] + np.arange(-cfg.n + 1, 1)[None]
    data = WindowSet(frames, rows, (np.arange(2, 40) % 2).astype(np.int64))
    seen = []

    def hook(c, g, rng):
        seen.append((len(c), len(np.unique(g))))
        return c

    torch.manual_seed(0)
    fit(build_model(cfg), data, TrainConfig(epochs=1, batch_size=8, block=block), 0, hook)
    assert seen
    for n_crops, n_groups in seen:
        if block == 1:  # every window is its own group with its own n frames
            assert n_crops == n_groups * cfg.n
        else:  # a block's windows share their frames
            assert n_crops < 8 * cfg.n


def test_identity_hook_trains_exactly_as_without_augmentation():
    frames = crops(40)
    rows = np.arange(40)[:, None]
    data = WindowSet(frames, rows, (np.arange(40) % 2).astype(np.int64))
    cfg = CNNConfig((5,), 2, (4, 0), (0.0, 0.0))
    out = []
    for hook in (None, lambda c, g, rng: c):
        torch.manual_seed(0)
        m = build_model(cfg)
        out.append(fit(m, data, TrainConfig(epochs=2, batch_size=8), 0, hook)["train_loss"])
    assert np.allclose(out[0], out[1])


def windows(b: int = 200, n: int = 15) -> np.ndarray:
    return (np.arange(b) * 3 + 100)[:, None] + np.arange(-n + 1, 1)[None]


@pytest.mark.parametrize("cfg", [AugmentConfig(still_window=0.5),
                                 AugmentConfig(frame_repeat=0.4),
                                 AugmentConfig(slow_rate=0.3),
                                 AugmentConfig(still_window=0.2, frame_repeat=0.2, slow_rate=0.5)])
def test_retimed_windows_keep_their_last_frame_and_never_look_ahead(cfg):
    rows = windows()
    out = temporal_rows(rows, cfg, np.random.default_rng(0))
    assert out.shape == rows.shape and out.dtype == rows.dtype
    assert np.array_equal(out[:, -1], rows[:, -1])  # the labelled frame
    assert (np.diff(out, axis=1) >= 0).all()  # time runs forward, frames only repeat
    assert ((out >= rows[:, :1]) & (out <= rows[:, -1:])).all()  # inside the window
    assert not np.array_equal(out, rows)


def test_each_temporal_factor_does_what_it_says():
    rows, rng = windows(4000), np.random.default_rng(1)
    still = temporal_rows(rows, AugmentConfig(still_window=0.3), rng)
    is_still = (still == still[:, -1:]).all(axis=1)
    assert abs(is_still.mean() - 0.3) < 0.03
    assert np.array_equal(still[~is_still], rows[~is_still])
    rep = temporal_rows(rows, AugmentConfig(frame_repeat=0.25), rng)
    repeated = np.diff(rep, axis=1) == 0  # frame k+1 repeats frame k
    assert abs(repeated[:, :-1].mean() - 0.25) < 0.02 and not repeated[:, -1].any()
    slow = temporal_rows(rows, AugmentConfig(slow_rate=0.5), rng)
    span = slow[:, -1] - slow[:, 0]  # (n - 1) r, r in [0.5, 1]
    assert span.min() >= 7 - 1 and span.max() == 14 and span.mean() == pytest.approx(10.5, abs=0.3)


def test_temporal_factors_off_draw_nothing_and_change_nothing():
    rows, rng = windows(), np.random.default_rng(2)
    state = rng.bit_generator.state
    assert temporal_rows(rows, AugmentConfig(), rng) is rows
    assert rng.bit_generator.state == state
    with pytest.raises(UserError):
        AugmentConfig(slow_rate=0.0)
    with pytest.raises(UserError):
        AugmentConfig(still_window=1.5)


def test_fit_retimes_the_windows_it_trains_on():
    frames = crops(40)
    rows = np.arange(4, 40)[:, None] + np.arange(-4, 1)[None]
    data = WindowSet(frames, rows, (np.arange(4, 40) % 2).astype(np.int64))
    seen = []

    def retime(r, rng):
        seen.append(r.copy())
        return np.repeat(r[:, -1:], r.shape[1], axis=1)

    torch.manual_seed(0)
    fit(build_model(LRCNConfig((5,), 2, 3, (0.0, 0.0), n=5)), data,
        TrainConfig(epochs=1, batch_size=8), 0, retime=retime)
    assert sum(len(r) for r in seen) == len(data)
    # the hook gets the batch's windows as the data hold them
    assert all(np.array_equal(np.sort(r, axis=0), rows[np.isin(rows[:, -1], r[:, -1])])
               for r in seen)
