"""3-D thin-plate spline (paper §4.2.2) as a scikit-learn style estimator.

:class:`ThinPlateSpline` (``kernel="r"`` or ``"r2logr"``, ``smoothing``) fits sources X
(m, 3) to targets Y (m, 3) in closed form and offers ``predict`` ((n, 3) -> (n, 3)),
``predict_one`` (the live loop's single point), the analytic ``jacobian`` (n, 3, 3), the
affine and non-affine parts and the bending energy; it equals
``scipy.interpolate.RBFInterpolator`` with ``degree=1``.

Method: docs/mapping.md, *Thin-plate spline*.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Final

import numpy as np

from pipeline.mapping._checks import MappingError, as_points, check_unisolvent

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

#: kernel name -> sign s such that phi = s * U is conditionally positive definite
KERNELS: Final[dict[str, float]] = {"r": -1.0, "r2logr": 1.0}
#: scipy.interpolate.RBFInterpolator kernel with the same phi (degree 1)
SCIPY_KERNEL: Final[dict[str, str]] = {"r": "linear", "r2logr": "thin_plate_spline"}
_TINY: Final[float] = 1e-300  # log(r^2 + tiny) is finite at r = 0, and r^2 * it is 0
_CHUNK: Final[int] = 1024  # evaluation rows per block (temporaries stay in cache)


def check_kernel(kernel: str) -> str:
    if kernel not in KERNELS:
        raise MappingError(f"unknown TPS kernel {kernel!r}: expected one of "
                           f"{', '.join(repr(k) for k in KERNELS)}")
    return kernel


def kernel_phi(kernel: str, r2: np.ndarray) -> np.ndarray:
    """phi(r) from squared distances ``r2`` (any shape), with the CPD sign of ``KERNELS``."""
    if kernel == "r":
        return -np.sqrt(r2)
    return 0.5 * r2 * np.log(r2 + _TINY)


def _kernel_g(kernel: str, r2: np.ndarray) -> np.ndarray:
    """phi'(r) / r from squared distances (0 where r = 0: the point's own node adds nothing)."""
    if kernel == "r":
        out = np.zeros_like(r2)
        np.divide(-1.0, np.sqrt(r2), out=out, where=r2 > 0)
        return out
    out = np.log(r2 + _TINY) + 1.0
    out[r2 == 0] = 0.0
    return out


def _sq_dists(P: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Squared distances (n, m) between rows of P and X (direct differences; small inputs)."""
    return ((P[:, None, :] - X[None, :, :]) ** 2).sum(-1)


class _Evaluator:
    """Blocked evaluation of squared distances to the m nodes, for many query points.

    r^2 = [p, |p|^2, 1] @ [[-2 X^T], [1], [|x|^2]] is one small matrix product per block of
    ``_CHUNK`` rows (sized to stay in cache); the few entries close to a node, where that
    expansion loses digits to cancellation, are recomputed by direct differences.

    The evaluator holds only read-only node data; the block buffers belong to a
    :class:`_Scratch` that each evaluation allocates for itself, so concurrent calls (threads
    sharing one fitted map) never write into each other's buffers.
    """

    def __init__(self, X: np.ndarray) -> None:
        m = len(X)
        self.X = X
        self.B = np.vstack([-2.0 * X.T, np.ones((1, m)), (X * X).sum(1)[None]])  # (5, m)
        self.thr = 1e-6 * max(float(np.ptp(X, axis=0).max()) ** 2, 1e-30)

    def scratch(self, n: int) -> _Scratch:
        """Buffers for blocks of up to min(n, _CHUNK) query rows."""
        return _Scratch(min(max(n, 1), _CHUNK), len(self.X))

    def r2(self, q: np.ndarray, ws: _Scratch) -> np.ndarray:
        """Squared distances (k, m) of the block q (k <= ws rows, 3), in ``ws``'s buffer."""
        k = len(q)
        a, r2 = ws.A[:k], ws.R[:k]
        a[:, :3] = q
        np.einsum("ij,ij->i", q, q, out=a[:, 3])
        np.dot(a, self.B, out=r2)
        if r2.min() < self.thr:
            np.maximum(r2, 0.0, out=r2)
            i, j = np.nonzero(r2 < self.thr)
            r2[i, j] = ((q[i] - self.X[j]) ** 2).sum(1)
        return r2

    def phi(self, kernel: str, q: np.ndarray, ws: _Scratch) -> np.ndarray:
        """phi (k, m) of the block q, in ``ws``'s buffer."""
        r2 = self.r2(q, ws)
        if kernel == "r":
            np.sqrt(r2, out=r2)
            np.negative(r2, out=r2)
        else:
            t = ws.T[: len(q)]
            np.add(r2, _TINY, out=t)
            np.log(t, out=t)
            np.multiply(r2, t, out=r2)
            np.multiply(r2, 0.5, out=r2)
        return r2


class _Scratch:
    """Per-call block buffers of :class:`_Evaluator` (rows x 5 and rows x m, float64)."""

    __slots__ = ("A", "R", "T")

    def __init__(self, rows: int, m: int) -> None:
        self.A = np.empty((rows, 5))
        self.A[:, 4] = 1.0
        self.R = np.empty((rows, m))
        self.T = np.empty((rows, m))


class ThinPlateSpline:
    """Thin-plate spline map R^3 -> R^3 through keypose correspondences.

    Parameters
    ----------
    kernel : {"r", "r2logr"}
        Radial basis U: ``"r"`` (3-D biharmonic, default) or ``"r2logr"`` (Bookstein 2-D).
    smoothing : float
        lambda >= 0 added to the diagonal of the (CPD-signed) kernel matrix; 0 interpolates
        exactly, large values tend to the least-squares affine fit.

    Attributes
    ----------
    nodes_ : (m, 3) fitted source points x_i (metres).
    weights_ : (m, 3) non-affine coefficients w of the paper's form (for U itself).
    affine_ : (4, 3) affine part D on homogeneous rows [1, x, y, z].
    n_features_in_ : 3.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> X = rng.normal(size=(16, 3)); Y = X @ np.diag([2.0, 1.0, 0.5]) + 1.0
    >>> tps = ThinPlateSpline().fit(X, Y)
    >>> bool(np.allclose(tps.predict(X + 0.1), (X + 0.1) @ np.diag([2.0, 1.0, 0.5]) + 1.0))
    True
    """

    def __init__(self, kernel: str = "r", smoothing: float = 0.0) -> None:
        self.kernel = kernel
        self.smoothing = smoothing

    # ------------------------------------------------------------------ fitting
    def fit(self, X: ArrayLike, Y: ArrayLike) -> ThinPlateSpline:
        """Solve the TPS system for sources X (m, 3) and targets Y (m, 3); returns self."""
        kernel = check_kernel(self.kernel)
        lam = float(self.smoothing)
        if not np.isfinite(lam) or lam < 0:
            raise MappingError(f"TPS smoothing must be a finite number >= 0, got "
                               f"{self.smoothing!r}")
        X = as_points(X, "source keyposes", n_min=4)
        Y = as_points(Y, "target keyposes", n_min=4)
        if len(X) != len(Y):
            raise MappingError(f"source and target keyposes differ in number ({len(X)} vs "
                               f"{len(Y)}); expected one target per source")
        check_unisolvent(X, "source keyposes")
        m = len(X)
        Phi = kernel_phi(kernel, _sq_dists(X, X))
        # polynomial columns on shifted, scaled coordinates (as scipy does, for conditioning)
        lo, hi = X.min(0), X.max(0)
        shift, scale = (lo + hi) / 2, (hi - lo) / 2
        scale[scale == 0] = 1.0
        Pm = np.hstack([np.ones((m, 1)), (X - shift) / scale])
        A = np.zeros((m + 4, m + 4))
        A[:m, :m] = Phi + lam * np.eye(m)
        A[:m, m:] = Pm
        A[m:, :m] = Pm.T
        rhs = np.zeros((m + 4, 3))
        rhs[:m] = Y
        try:
            sol = np.linalg.solve(A, rhs)
        except np.linalg.LinAlgError:
            raise MappingError(f"TPS system is singular for these {m} keyposes (kernel "
                               f"{kernel!r}, smoothing {lam}); expected distinct, "
                               "non-coplanar keyposes") from None
        if not np.isfinite(sol).all():
            raise MappingError("TPS system has no finite solution for these keyposes")
        c, a = sol[:m], sol[m:]
        # back to raw coordinates: f_aff(x) = a0 + sum_j a_j (x_j - shift_j) / scale_j
        lin = a[1:] / scale[:, None]
        D = np.vstack([a[0] - shift @ lin, lin])
        self.nodes_ = X
        self.coef_ = c  # kernel coefficients for phi = s * U
        self.weights_ = KERNELS[kernel] * c
        self.affine_ = D
        self.n_features_in_ = 3
        self.targets_ = Y
        self._ev = None
        self._init_fast()
        return self

    def _evaluator(self) -> _Evaluator:
        if getattr(self, "_ev", None) is None:
            self._ev = _Evaluator(self.nodes_)
        return self._ev

    def _check_fitted(self) -> None:
        if not hasattr(self, "coef_"):
            raise MappingError("this ThinPlateSpline is not fitted yet; call fit(X, Y) first")

    # ------------------------------------------------------------------ evaluation
    def _blocks(self, P: ArrayLike) -> tuple[np.ndarray, bool]:
        self._check_fitted()
        arr = np.asarray(P, dtype=np.float64)
        single = arr.ndim == 1
        return as_points(arr[None] if single else arr, "query points"), single

    def predict(self, P: ArrayLike) -> np.ndarray:
        """Mapped points (n, 3) of P (n, 3); a single (3,) point gives (3,).

        Re-entrant: the result is a new array and the block buffers are the call's own, so
        threads may share one fitted map (unlike :meth:`predict_one`).
        """
        Q, single = self._blocks(P)
        out = np.empty((len(Q), 3))
        ev = self._evaluator()
        ws = ev.scratch(len(Q))
        for s in range(0, len(Q), _CHUNK):
            q = Q[s:s + _CHUNK]
            o = out[s:s + _CHUNK]
            np.dot(ev.phi(self.kernel, q, ws), self.coef_, out=o)
            o += q @ self.affine_[1:]
            o += self.affine_[0]
        return out[0] if single else out

    def predict_affine(self, P: ArrayLike) -> np.ndarray:
        """Affine part ``[1, p] D`` of the map at P (n, 3)."""
        Q, single = self._blocks(P)
        out = Q @ self.affine_[1:] + self.affine_[0]
        return out[0] if single else out

    def predict_nonaffine(self, P: ArrayLike) -> np.ndarray:
        """Non-affine part ``sum_i w_i U(|p - x_i|)`` at P (n, 3)."""
        Q, single = self._blocks(P)
        out = np.empty((len(Q), 3))
        ev = self._evaluator()
        ws = ev.scratch(len(Q))
        for s in range(0, len(Q), _CHUNK):
            np.dot(ev.phi(self.kernel, Q[s:s + _CHUNK], ws), self.coef_,
                   out=out[s:s + _CHUNK])
        return out[0] if single else out

    def jacobian(self, P: ArrayLike) -> np.ndarray:
        """Analytic Jacobians (n, 3, 3), J[k, a, b] = d f_a / d p_b at P[k]; (3,) gives (3, 3).

        For kernel "r" the map is not differentiable at the nodes themselves (a cone); there
        the node's own term is taken as 0.
        """
        Q, single = self._blocks(P)
        out = np.empty((len(Q), 3, 3))
        ev = self._evaluator()
        ws = ev.scratch(len(Q))
        for s in range(0, len(Q), _CHUNK):
            q = Q[s:s + _CHUNK]
            g = _kernel_g(self.kernel, ev.r2(q, ws).copy())  # (n, m)
            diff = q[:, None, :] - self.nodes_[None, :, :]  # (n, m, 3)
            out[s:s + _CHUNK] = np.einsum("nm,ma,nmb->nab", g, self.coef_, diff) \
                + self.affine_[1:].T[None]
        return out[0] if single else out

    def bending_energy(self) -> float:
        """``trace(c^T Phi c)`` over the three outputs: the spline's bending energy up to the
        kernel's constant factor (>= 0; 0 exactly when the map is affine)."""
        self._check_fitted()
        Phi = kernel_phi(self.kernel, _sq_dists(self.nodes_, self.nodes_))
        return float(np.einsum("ia,ij,ja->", self.coef_, Phi, self.coef_))

    # ------------------------------------------------------------------ fast single point
    _FAST_BUFFERS = ("_z", "_phi", "_zp", "_d", "_t", "_ones3", "_C")

    def __getstate__(self) -> dict[str, Any]:
        # _phi and _zp are views into _z; pickle would copy them apart, and predict_one would
        # then read stale buffers. They are rebuilt on unpickling instead.
        return {k: v for k, v in self.__dict__.items() if k not in self._FAST_BUFFERS}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        if hasattr(self, "coef_"):
            self._init_fast()

    def _init_fast(self) -> None:
        m = len(self.nodes_)
        self._z = np.ones(m + 4)  # [phi_1..phi_m, p_x, p_y, p_z, 1]
        self._phi = self._z[:m]
        self._zp = self._z[m:m + 3]
        self._d = np.empty((m, 3))
        self._t = np.empty(m)
        self._ones3 = np.ones(3)
        self._C = np.vstack([self.coef_, self.affine_[1:], self.affine_[:1]])  # (m + 4, 3)

    def predict_one(self, p: ArrayLike, out: np.ndarray | None = None) -> np.ndarray:
        """Map one point p (3,) -> (3,), using buffers preallocated at fit time.

        For the live loop: a handful of in-place numpy calls on the m nodes. Only the shape
        is checked (a scalar or a (1, 3) array is refused, never broadcast), not the values.
        The result is a new array unless ``out``, a (3,) float64 array, is given. Not
        thread-safe: the intermediate buffers belong to the map (use :meth:`predict` from
        several threads).
        """
        self._check_fitted()
        p = np.asarray(p, dtype=np.float64)
        if p.shape != (3,):
            raise MappingError(f"predict_one takes one point of shape (3,), got shape "
                               f"{p.shape}; expected (x, y, z) in metres (use predict for "
                               "many points)")
        d, phi = self._d, self._phi
        np.subtract(self.nodes_, p, out=d)
        np.multiply(d, d, out=d)
        np.dot(d, self._ones3, out=phi)
        if self.kernel == "r":
            np.sqrt(phi, out=phi)
            np.negative(phi, out=phi)
        else:
            np.add(phi, _TINY, out=self._t)
            np.log(self._t, out=self._t)
            np.multiply(phi, self._t, out=phi)
            np.multiply(phi, 0.5, out=phi)
        self._zp[:] = p
        if out is None:
            return np.dot(self._z, self._C)
        return np.dot(self._z, self._C, out=out)

    # ------------------------------------------------------------------ persistence
    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON description (kernel, smoothing, nodes, targets, coefficients)."""
        self._check_fitted()
        return {"kernel": self.kernel, "smoothing": float(self.smoothing),
                "nodes": self.nodes_.tolist(), "targets": self.targets_.tolist(),
                "weights": self.weights_.tolist(), "affine": self.affine_.tolist()}

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "map") -> ThinPlateSpline:
        """Rebuild from :meth:`to_dict` output by refitting, then check the stored coefficients.

        Refitting (rather than trusting the numbers) means a hand-edited file cannot give a
        map that no longer passes through its keyposes unnoticed.
        """
        try:
            tps = cls(kernel=d["kernel"], smoothing=d.get("smoothing", 0.0)).fit(
                d["nodes"], d["targets"])
        except KeyError as exc:
            raise MappingError(f"{where}: TPS record lacks {exc.args[0]!r}") from None
        for key, have in (("weights", tps.weights_), ("affine", tps.affine_)):
            if key in d:
                stored = np.asarray(d[key], dtype=np.float64)
                if stored.shape != have.shape or not np.allclose(stored, have, rtol=1e-6,
                                                                 atol=1e-9):
                    raise MappingError(f"{where}: stored TPS {key} do not match the keyposes "
                                       "(file edited or corrupt); expected the fitted values")
        return tps

    def __repr__(self) -> str:
        return f"ThinPlateSpline(kernel={self.kernel!r}, smoothing={self.smoothing!r})"
