"""Human arm representation (paper §4.1): torso basis, u_rs, arm-length normalisation.

:func:`arm_vector` maps Kinect v2 joints (camera space, metres; (25, 3) or (T, 25, 3)) to
``u_rs = (j_rh - j_rs) . [h, v, n]`` (Eq. 4, metres; NaN when a needed joint is untracked);
:func:`normalised_arm_vector` divides by the arm length (Eq. 5, NA-PM); :func:`mirror_h`
negates the horizontal coordinate (the user mirrors an avatar, §4.2.3).

Method: docs/mapping.md, *Arm representation*.
"""

from __future__ import annotations

from typing import Final

import numpy as np

from pipeline.kinect import JOINT

RS: Final[int] = JOINT["ShoulderRight"]
RE: Final[int] = JOINT["ElbowRight"]
LS: Final[int] = JOINT["ShoulderLeft"]
SC: Final[int] = JOINT["SpineShoulder"]
SP: Final[int] = JOINT["SpineMid"]
#: joints the representation needs (besides the hand joint)
USED: Final[tuple[int, ...]] = (RS, RE, LS, SC, SP)
HAND_JOINTS: Final[tuple[str, ...]] = ("HandRight", "WristRight")


def _unit(v: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / np.linalg.norm(v, axis=-1, keepdims=True)


def torso_basis(joints: np.ndarray) -> np.ndarray:
    """Rows (h, v, n) of the torso frame: (..., 25, 3) joints -> (..., 3, 3)."""
    j = np.asarray(joints, dtype=np.float64)
    v = _unit(j[..., SC, :] - j[..., SP, :])
    h = _unit(j[..., LS, :] - j[..., RS, :])
    n = _unit(np.cross(h, v))
    return np.stack([h, v, n], axis=-2)


def arm_vector(joints: np.ndarray, hand: str = "HandRight", mirror: bool = False) -> np.ndarray:
    """u_rs (..., 3): right hand w.r.t. right shoulder in the torso frame, metres.

    NaN where a needed joint is not tracked. ``mirror`` negates the h coordinate.
    """
    j = np.asarray(joints, dtype=np.float64)
    u = j[..., JOINT[hand], :] - j[..., RS, :]
    out = np.einsum("...ij,...j->...i", torso_basis(j), u)
    out = np.where(tracked(j, hand)[..., None], out, np.nan)  # all-or-nothing per skeleton
    if mirror:
        out = out * np.array([-1.0, 1.0, 1.0])
    return out


def arm_length(joints: np.ndarray, hand: str = "HandRight") -> np.ndarray:
    """|j_re - j_rs| + |j_rh - j_re| (...,), metres: the NA-PM normalisation length."""
    j = np.asarray(joints, dtype=np.float64)
    return (np.linalg.norm(j[..., RE, :] - j[..., RS, :], axis=-1)
            + np.linalg.norm(j[..., JOINT[hand], :] - j[..., RE, :], axis=-1))


def normalised_arm_vector(joints: np.ndarray, hand: str = "HandRight",
                          mirror: bool = False) -> np.ndarray:
    """u_rs' = u_rs / arm length (..., 3), dimensionless (paper Eq. 5)."""
    return arm_vector(joints, hand, mirror) / arm_length(joints, hand)[..., None]


def tracked(joints: np.ndarray, hand: str = "HandRight") -> np.ndarray:
    """(...,) bool: every joint the representation needs is finite."""
    j = np.asarray(joints, dtype=np.float64)
    idx = list(USED) + [JOINT[hand]]
    return np.isfinite(j[..., idx, :]).all(axis=(-1, -2))


def mirror_h(u: np.ndarray) -> np.ndarray:
    """Negate the horizontal (h) coordinate of arm vectors (..., 3)."""
    return np.asarray(u, dtype=np.float64) * np.array([-1.0, 1.0, 1.0])
