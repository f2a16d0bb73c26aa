"""Naive affine pose mapping, NA-PM (paper §4.2.1, from the authors' VISAPP'19 system).

With u_rs' = u_rs / arm length (Eq. 5) and a mirror mode eta in {-1, 1}::

    P_G = [eta * w_x * u_z' + d_x,  eta * w_y * u_x' + d_y,  w_z * u_y' + d_z]    (Eq. 6)

in the robot base frame: the user's forward axis n drives the robot's x, the horizontal h
its y, the vertical v its z. The paper tunes omega and delta by hand; here they are derived
once for everybody by sending a nominal box of normalised hand positions (``u_range``, a
profile setting) onto the bounding box of the robot workspace, which is what a careful
manual tuning approximates. The only per-user calibration is the arm length, measured from
an arm-stretch recording. Targets outside the workspace are projected onto it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.arm import arm_length, mirror_h, tracked
from pipeline.mapping._checks import MappingError
from pipeline.robot.workspace import RobotWorkspace

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

# robot axis k is driven by normalised hand axis _SRC[k] (x <- u_z, y <- u_x, z <- u_y)
_SRC = np.array([2, 0, 1])


def stretch_arm_length(joints: np.ndarray, hand: str = "HandRight",
                       top_fraction: float = 0.5, min_frames: int = 5) -> float:
    """Arm length (m) from an arm-stretch recording, joints (T, 25, 3).

    The median of |j_re - j_rs| + |j_rh - j_re| over the ``top_fraction`` most stretched
    tracked frames (the user also moves into and out of the stretch).
    """
    J = np.asarray(joints, dtype=np.float64)
    if J.ndim != 3 or J.shape[1:] != (25, 3):
        raise MappingError(f"arm-stretch joints must have shape (T, 25, 3), got {J.shape}")
    ok = tracked(J, hand)
    if ok.sum() < min_frames:
        raise MappingError(f"arm-stretch recording has {int(ok.sum())} frames with the right "
                           f"arm tracked, expected at least {min_frames}")
    lengths = np.sort(arm_length(J[ok], hand))[::-1]
    k = max(min_frames, int(np.ceil(top_fraction * len(lengths))))
    return float(np.median(lengths[:k]))


class NaiveAffineMap:
    """NA-PM as an estimator: u_rs (n, 3) -> robot targets (n, 3), metres.

    Parameters
    ----------
    omega : (3,) mapping proportions (w_x, w_y, w_z), metres per unit of normalised reach.
    delta : (3,) displacement (d_x, d_y, d_z), metres.
    eta : {1, -1} mirror mode of the horizontal and normal axes.
    mirror : apply the interface's mirror (negate h) to u_rs first, as TPS-PM does.
    arm_length : metres; set by :meth:`fit` from an arm-stretch recording.
    """

    def __init__(self, omega: ArrayLike, delta: ArrayLike, eta: int = 1, mirror: bool = True,
                 arm_length: float | None = None) -> None:
        self.omega = omega
        self.delta = delta
        self.eta = eta
        self.mirror = mirror
        self.arm_length = arm_length

    @classmethod
    def tuned(cls, u_range: ArrayLike, bounds: ArrayLike, eta: int = 1, mirror: bool = True,
              arm_length: float | None = None) -> NaiveAffineMap:
        """omega, delta sending the normalised box ``u_range`` onto the robot box ``bounds``.

        u_range: (2, 3) low/high of (u_x', u_y', u_z'); bounds: (2, 3) low/high of robot
        (x, y, z), metres.
        """
        U = np.asarray(u_range, dtype=np.float64)
        B = np.asarray(bounds, dtype=np.float64)
        if U.shape != (2, 3) or B.shape != (2, 3) or np.any(U[1] <= U[0]) \
                or np.any(B[1] < B[0]):
            raise MappingError("NA-PM tuning needs u_range and bounds as [[low x, y, z], "
                               "[high x, y, z]] with high > low")
        if eta not in (1, -1):
            raise MappingError(f"NA-PM eta must be 1 or -1, got {eta!r}")
        src_lo, src_hi = U[0, _SRC], U[1, _SRC]
        omega = (B[1] - B[0]) / (src_hi - src_lo)
        sign = np.array([eta, eta, 1.0])
        # sign * omega * u + delta sends [lo, hi] to [B0, B1] (reversed where sign < 0)
        delta = np.where(sign > 0, B[0] - omega * src_lo, B[1] + omega * src_lo)
        return cls(omega, delta, eta=eta, mirror=mirror, arm_length=arm_length)

    def fit(self, stretch_joints: np.ndarray, hand: str = "HandRight") -> NaiveAffineMap:
        """Measure the arm length from an arm-stretch recording, joints (T, 25, 3)."""
        self.arm_length = stretch_arm_length(stretch_joints, hand)
        return self

    def _params(self) -> tuple[np.ndarray, np.ndarray, float]:
        omega = np.asarray(self.omega, dtype=np.float64).reshape(3)
        delta = np.asarray(self.delta, dtype=np.float64).reshape(3)
        if self.eta not in (1, -1):
            raise MappingError(f"NA-PM eta must be 1 or -1, got {self.eta!r}")
        if self.arm_length is None or not self.arm_length > 0:
            raise MappingError("NA-PM has no arm length; fit it on an arm-stretch recording "
                               "or pass arm_length")
        return omega, delta, float(self.arm_length)

    def predict(self, u_rs: ArrayLike) -> np.ndarray:
        """Robot targets (n, 3) for raw arm vectors u_rs (n, 3) (before projection)."""
        omega, delta, L = self._params()
        u = np.asarray(u_rs, dtype=np.float64)
        if self.mirror:
            u = mirror_h(u)
        sign = np.array([self.eta, self.eta, 1.0])
        return (sign * omega) * (u[..., _SRC] / L) + delta

    def predict_one(self, u_rs: ArrayLike) -> np.ndarray:
        return self.predict(np.asarray(u_rs, dtype=np.float64))

    def predict_projected(self, u_rs: ArrayLike, workspace: RobotWorkspace
                          ) -> tuple[np.ndarray, np.ndarray]:
        """Targets (n, 3) moved onto ``workspace`` (a RobotWorkspace), and which were moved."""
        return workspace.project(self.predict(np.atleast_2d(u_rs)))

    def jacobian(self) -> np.ndarray:
        """Constant 3x3 Jacobian d P_G / d u_rs (before projection)."""
        omega, _, L = self._params()
        J = np.zeros((3, 3))
        sign = np.array([self.eta, self.eta, 1.0])
        m = np.array([-1.0, 1.0, 1.0]) if self.mirror else np.ones(3)
        for k in range(3):
            J[k, _SRC[k]] = sign[k] * omega[k] / L * m[_SRC[k]]
        return J

    def to_dict(self) -> dict[str, Any]:
        omega, delta, L = self._params()
        return {"omega": omega.tolist(), "delta": delta.tolist(), "eta": int(self.eta),
                "mirror": bool(self.mirror), "arm_length_m": L}

    def __repr__(self) -> str:
        return (f"NaiveAffineMap(omega={self.omega!r}, delta={self.delta!r}, eta={self.eta}, "
                f"mirror={self.mirror}, arm_length={self.arm_length!r})")
