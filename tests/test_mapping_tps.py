"""ThinPlateSpline: interpolation, affine reproduction, scipy agreement, limits, Jacobian."""

from __future__ import annotations

import numpy as np
import pytest
from _fixtures_mapping import X_AUTHOR, Y_ROBOT
from scipy.interpolate import RBFInterpolator

from pipeline.mapping import MappingError, ThinPlateSpline
from pipeline.mapping.tps import SCIPY_KERNEL
from study.errors import UserError

KERNELS = ("r", "r2logr")


def random_set(seed: int, m: int = 16) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.normal(0, 0.2, (m, 3))
    return X, X @ rng.normal(size=(3, 3)) + 0.05 * np.sin(7 * X) + rng.normal(size=3)


def queries(X: np.ndarray, n: int = 500, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return X.mean(0) + rng.normal(0, 1.5 * X.std(), (n, 3))


@pytest.mark.parametrize("kernel", KERNELS)
def test_passes_through_its_nodes(kernel):
    tps = ThinPlateSpline(kernel).fit(X_AUTHOR, Y_ROBOT)
    np.testing.assert_allclose(tps.predict(X_AUTHOR), Y_ROBOT, atol=1e-12)
    for x, y in zip(X_AUTHOR, Y_ROBOT, strict=True):
        np.testing.assert_allclose(tps.predict_one(x), y, atol=1e-12)


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("smoothing", [0.0, 0.5])
def test_reproduces_affine_maps_exactly(kernel, smoothing):
    rng = np.random.default_rng(3)
    A, b = rng.normal(size=(3, 3)), rng.normal(size=3)
    tps = ThinPlateSpline(kernel, smoothing).fit(X_AUTHOR, X_AUTHOR @ A + b)
    P = queries(X_AUTHOR)
    np.testing.assert_allclose(tps.predict(P), P @ A + b, atol=1e-10)
    np.testing.assert_allclose(tps.weights_, 0.0, atol=1e-10)
    np.testing.assert_allclose(tps.affine_, np.vstack([b, A]), atol=1e-10)
    assert abs(tps.bending_energy()) < 1e-12


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("data", ["author", 0, 1, 2])
@pytest.mark.parametrize("smoothing", [0.0, 1e-3])
def test_agrees_with_scipy_rbf(kernel, data, smoothing):
    X, Y = (X_AUTHOR, Y_ROBOT) if data == "author" else random_set(data)
    ours = ThinPlateSpline(kernel, smoothing).fit(X, Y)
    ref = RBFInterpolator(X, Y, kernel=SCIPY_KERNEL[kernel], degree=1, smoothing=smoothing)
    P = np.vstack([queries(X), X])
    np.testing.assert_allclose(ours.predict(P), ref(P), rtol=0, atol=1e-9)
    np.testing.assert_allclose(ours.predict_one(P[7]), ref(P[7:8])[0], rtol=0, atol=1e-9)


@pytest.mark.parametrize("kernel", KERNELS)
def test_tends_to_affine_least_squares_as_lambda_grows(kernel):
    M = np.hstack([np.ones((16, 1)), X_AUTHOR])
    D, *_ = np.linalg.lstsq(M, Y_ROBOT, rcond=None)
    P = queries(X_AUTHOR)
    errs = [np.abs(ThinPlateSpline(kernel, lam).fit(X_AUTHOR, Y_ROBOT).predict(P)
                   - np.hstack([np.ones((len(P), 1)), P]) @ D).max() for lam in (1, 1e2, 1e4, 1e6)]
    assert all(b < a for a, b in zip(errs, errs[1:], strict=False))
    assert errs[-1] < 1e-5


@pytest.mark.parametrize("kernel", KERNELS)
def test_jacobian_matches_finite_differences(kernel):
    tps = ThinPlateSpline(kernel).fit(X_AUTHOR, Y_ROBOT)
    P = queries(X_AUTHOR, 50)
    h = 1e-6
    fd = np.stack([(tps.predict(P + h * e) - tps.predict(P - h * e)) / (2 * h)
                   for e in np.eye(3)], axis=-1)
    np.testing.assert_allclose(tps.jacobian(P), fd, atol=1e-6)
    np.testing.assert_allclose(tps.jacobian(P[0]), fd[0], atol=1e-6)


@pytest.mark.parametrize("kernel", KERNELS)
def test_parts_add_up_and_side_conditions_hold(kernel):
    tps = ThinPlateSpline(kernel).fit(X_AUTHOR, Y_ROBOT)
    P = queries(X_AUTHOR)
    np.testing.assert_allclose(tps.predict_affine(P) + tps.predict_nonaffine(P),
                               tps.predict(P), atol=1e-12)
    M = np.hstack([np.ones((16, 1)), X_AUTHOR])
    np.testing.assert_allclose(M.T @ tps.weights_, 0.0, atol=1e-10)  # M^T w = 0
    assert tps.bending_energy() > 0


def test_predict_one_matches_batch_and_writes_out():
    tps = ThinPlateSpline("r2logr").fit(X_AUTHOR, Y_ROBOT)
    P = queries(X_AUTHOR, 20)
    out = np.empty(3)
    for p, ref in zip(P, tps.predict(P), strict=True):
        assert tps.predict_one(p, out=out) is out
        np.testing.assert_allclose(out, ref, atol=1e-13)


def test_invariant_to_rigid_motion_of_the_sources():
    rng = np.random.default_rng(5)
    R, t = np.linalg.qr(rng.normal(size=(3, 3)))[0], rng.normal(size=3)
    P = queries(X_AUTHOR)
    a = ThinPlateSpline().fit(X_AUTHOR, Y_ROBOT).predict(P)
    b = ThinPlateSpline().fit(X_AUTHOR @ R.T + t, Y_ROBOT).predict(P @ R.T + t)
    np.testing.assert_allclose(a, b, atol=1e-10)


def test_round_trip_and_tamper_detection():
    tps = ThinPlateSpline().fit(X_AUTHOR, Y_ROBOT)
    d = tps.to_dict()
    again = ThinPlateSpline.from_dict(d)
    np.testing.assert_allclose(again.predict(X_AUTHOR + 0.01), tps.predict(X_AUTHOR + 0.01))
    d["weights"][3][1] += 0.5
    with pytest.raises(UserError, match="do not match the keyposes"):
        ThinPlateSpline.from_dict(d)


# ---------------------------------------------------------------------- bad input
def test_duplicate_keyposes_are_refused():
    X = X_AUTHOR.copy()
    X[5] = X[2]
    with pytest.raises(MappingError, match="2 and 5 are duplicates"):
        ThinPlateSpline().fit(X, Y_ROBOT)


def test_coplanar_keyposes_are_refused():
    X = X_AUTHOR.copy()
    X[:, 2] = 0.3
    with pytest.raises(MappingError, match="coplanar"):
        ThinPlateSpline().fit(X, Y_ROBOT)


def test_nan_keyposes_are_refused():
    X = X_AUTHOR.copy()
    X[4, 1] = np.nan
    with pytest.raises(MappingError, match=r"NaN .*row 4"):
        ThinPlateSpline().fit(X, Y_ROBOT)


def test_unknown_kernel_is_refused():
    with pytest.raises(MappingError, match="unknown TPS kernel 'gaussian'"):
        ThinPlateSpline("gaussian").fit(X_AUTHOR, Y_ROBOT)


@pytest.mark.parametrize("X, Y, match", [
    (X_AUTHOR[:, :2], Y_ROBOT, r"shape \(n, 3\)"),
    (X_AUTHOR[:10], Y_ROBOT, "differ in number"),
    (X_AUTHOR[:3], Y_ROBOT[:3], "at least 4"),
])
def test_shape_errors(X, Y, match):
    with pytest.raises(MappingError, match=match):
        ThinPlateSpline().fit(X, Y)


def test_negative_smoothing_and_unfitted():
    with pytest.raises(MappingError, match="smoothing"):
        ThinPlateSpline(smoothing=-1).fit(X_AUTHOR, Y_ROBOT)
    with pytest.raises(MappingError, match="not fitted"):
        ThinPlateSpline().predict(X_AUTHOR)
    with pytest.raises(MappingError, match="not fitted"):
        ThinPlateSpline().predict_one(X_AUTHOR[0])


@pytest.mark.parametrize("bad", [0.3, [0.3], [[0.1, 0.2, 0.3]], [0.1, 0.2], np.zeros(4)])
def test_predict_one_refuses_anything_but_one_point(bad):
    tps = ThinPlateSpline().fit(X_AUTHOR, Y_ROBOT)
    with pytest.raises(MappingError, match=r"shape \(3,\)"):
        tps.predict_one(bad)


def test_predict_is_reentrant_across_threads():
    from concurrent.futures import ThreadPoolExecutor

    tps = ThinPlateSpline().fit(X_AUTHOR, Y_ROBOT)
    rng = np.random.default_rng(11)
    blocks = [queries(X_AUTHOR, 3000) + rng.normal(0, 0.01, 3) for _ in range(8)]
    alone = [tps.predict(b) for b in blocks]
    with ThreadPoolExecutor(4) as pool:
        together = list(pool.map(tps.predict, blocks))
    for a, b in zip(alone, together, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("kernel", ["r", "r2logr"])
def test_pickle_round_trip_keeps_predict_one(kernel):
    """A map sent to another process (pickled) maps every point as the original does, on
    both paths: predict_one's preallocated buffers are rebuilt, not copied apart."""
    import pickle

    X, Y = random_set(3)
    tps = ThinPlateSpline(kernel=kernel).fit(X, Y)
    back = pickle.loads(pickle.dumps(tps))
    for p in queries(X, n=20):
        np.testing.assert_allclose(back.predict_one(p), tps.predict_one(p), atol=1e-12)
    np.testing.assert_allclose(back.predict(queries(X)), tps.predict(queries(X)), atol=1e-12)
