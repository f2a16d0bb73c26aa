"""Input checks shared by the mapping estimators: one clear line per problem."""

from __future__ import annotations

import warnings

import numpy as np

from study.errors import UserError


class MappingError(UserError, ValueError):
    """Bad input to a pose map (a :class:`UserError`, so the CLI exits 2; also a ValueError)."""


class DegenerateKeyposesWarning(UserWarning):
    """Keyposes that are legal but nearly degenerate (the fit is ill-conditioned)."""


def as_points(a: object, name: str, n_min: int = 1) -> np.ndarray:
    """``a`` as a float64 (n, 3) array of finite points, n >= n_min; else :class:`MappingError`."""
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise MappingError(f"{name} must have shape (n, 3) (points in metres), got "
                           f"{arr.shape}")
    if arr.shape[0] < n_min:
        raise MappingError(f"{name} has {arr.shape[0]} points, expected at least {n_min}")
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        rows = ", ".join(str(i) for i in np.flatnonzero(bad)[:5])
        raise MappingError(f"{name} holds NaN or infinite coordinates (row {rows}); "
                           "expected finite metres")
    return arr


def check_unisolvent(X: np.ndarray, name: str = "keyposes", rel_tol: float = 1e-8,
                     warn_ratio: float = 1e-3) -> None:
    """Refuse duplicate or coplanar points: the affine part of a 3-D map is then undetermined.

    X: (n, 3). Duplicates are points closer than ``rel_tol`` times the extent; coplanar
    (or collinear) means the smallest singular value of the centred points is below
    ``rel_tol`` times the largest. Between that and ``warn_ratio`` the fit is legal but
    ill-conditioned, which warns.
    """
    extent = float(np.ptp(X, axis=0).max()) if len(X) else 0.0
    if extent == 0.0:
        raise MappingError(f"{name}: all {len(X)} points coincide; expected distinct, "
                           "non-coplanar points")
    d2 = ((X[:, None, :] - X[None, :, :]) ** 2).sum(-1)
    iu = np.triu_indices(len(X), 1)
    close = np.sqrt(d2[iu]) <= rel_tol * extent
    if close.any():
        k = int(np.flatnonzero(close)[0])
        i, j = int(iu[0][k]), int(iu[1][k])
        raise MappingError(f"{name} {i} and {j} are duplicates ({X[i].round(4).tolist()}); "
                           "expected distinct points")
    s = np.linalg.svd(X - X.mean(0), compute_uv=False)
    ratio = s[-1] / s[0]
    if ratio <= rel_tol:
        raise MappingError(f"{name} are coplanar or collinear (singular values "
                           f"{np.array2string(s, precision=3)}): the affine part of the map is "
                           "not determined; expected points spanning 3-D")
    if ratio < warn_ratio:
        warnings.warn(f"{name} are nearly coplanar (singular value ratio {ratio:.2e}); the "
                      "fit is ill-conditioned", DegenerateKeyposesWarning, stacklevel=3)
