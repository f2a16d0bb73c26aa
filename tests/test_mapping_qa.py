"""Calibration QA: accepts the author's calibration, rejects the mistakes users make."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from _fixtures_mapping import X_AUTHOR, Y_ROBOT

from pipeline.mapping import CalibrationQA
from pipeline.mapping.config import HoldConfig
from pipeline.mapping.session import Hold


def _codes(qa: CalibrationQA) -> set[str]:
    return {r.code for r in qa.reasons_}


@pytest.mark.parametrize("kernel", ["r", "r2logr"])
def test_accepts_the_authors_published_calibration(kernel):
    qa = CalibrationQA(kernel=kernel).fit(X_AUTHOR, Y_ROBOT)
    assert qa.accepted_, qa.reasons_
    assert qa.metrics_["fold_fraction"] == 0.0
    assert qa.metrics_["min_det_ratio"] > 0.3


def test_rejects_the_authors_calibration_with_two_keyposes_swapped():
    for i, j in itertools.combinations(range(16), 2):
        X = X_AUTHOR.copy()
        X[[i, j]] = X[[j, i]]
        qa = CalibrationQA().fit(X, Y_ROBOT)
        assert not qa.accepted_, (i, j)
        assert "fold_over" in _codes(qa), (i, j)


def test_rejects_keyposes_too_close_together():
    X = X_AUTHOR.copy()
    X[3] = X[4] + 0.01
    qa = CalibrationQA().fit(X, Y_ROBOT)
    assert "too_close" in _codes(qa)
    assert any(r.keyposes == (3, 4) for r in qa.reasons_ if r.code == "too_close")


def test_rejects_a_mirrored_calibration():
    qa = CalibrationQA().fit(X_AUTHOR * [-1, 1, 1], Y_ROBOT)
    assert "fold_over" in _codes(qa)


def test_rejects_a_lazy_arm_given_the_arm_length():
    centre = X_AUTHOR.mean(0)
    lazy = centre + 0.5 * (X_AUTHOR - centre)  # consistent, but a fraction of the reach
    assert CalibrationQA().fit(lazy, Y_ROBOT).accepted_  # geometry alone cannot tell
    qa = CalibrationQA().fit(lazy, Y_ROBOT, arm_length_m=0.58)
    assert _codes(qa) == {"lazy_arm"}
    assert CalibrationQA().fit(X_AUTHOR, Y_ROBOT, arm_length_m=0.58).accepted_


def test_rejects_bending_out_of_proportion():
    X = X_AUTHOR.copy()
    X[[2, 10]] = X[[2, 10]] + [[0.0, 0.0, -0.12], [0.0, 0.0, -0.12]]  # two poses pulled in
    qa = CalibrationQA().fit(X, Y_ROBOT)
    assert not qa.accepted_
    assert qa.metrics_["bending_ratio"] > CalibrationQA().fit(X_AUTHOR, Y_ROBOT) \
        .metrics_["bending_ratio"]


def _holds(**change) -> list[Hold]:
    holds = [Hold(k, 4.0, 2.2, 66, 1.0, 0.01) for k in range(16)]
    for k, h in change.items():
        holds[int(k[1:])] = h
    return holds


def test_hold_checks_name_the_keyposes():
    h = HoldConfig()
    qa = CalibrationQA(hold_config=h).fit(X_AUTHOR, Y_ROBOT, _holds(
        k3=Hold(3, 2.0, 0.2, 6, 1.0, 0.01), k7=Hold(7, 4.0, 2.2, 66, 1.0, 0.09),
        k9=Hold(9, 4.0, 2.2, 20, 0.3, 0.01)))
    by = {r.code: r for r in qa.reasons_}
    assert by["hold_short"].keyposes == (3,)
    assert by["hold_unstable"].keyposes == (7,)
    assert by["hold_tracking"].keyposes == (9,)
    assert CalibrationQA().fit(X_AUTHOR, Y_ROBOT, _holds()).accepted_


def test_untracked_keypose_is_a_rejection_with_a_reason():
    X = X_AUTHOR.copy()
    X[6] = np.nan
    qa = CalibrationQA().fit(X, Y_ROBOT)
    assert _codes(qa) == {"untracked"} and qa.reasons_[0].keyposes == (6,)


def test_degenerate_keyposes_are_a_rejection_not_a_crash():
    X = X_AUTHOR.copy()
    X[:, 1] = -0.1  # a flat calibration
    qa = CalibrationQA().fit(X, Y_ROBOT)
    assert "degenerate" in _codes(qa)


def test_verdict_is_deterministic():
    a = CalibrationQA().fit(X_AUTHOR, Y_ROBOT).metrics_
    b = CalibrationQA().fit(X_AUTHOR, Y_ROBOT).metrics_
    assert a == b
