"""Joint tables: how each body tracker's joints map onto the 25 Kinect v2 joints.

Every body source ends as (N, 25, 3) float64 in the episode's camera space (Kinect SDK:
x to the sensor's left, y up, z forward, metres; NaN = not tracked). The tables are
documented in docs/episode-format.md ("Body sources").
"""

from __future__ import annotations

from typing import Final

import numpy as np

from pipeline.kinect import JOINT, JOINT_NAMES, N_JOINTS

#: Azure Kinect / Orbbec body tracking (k4abt_joint_id_t order, 32 joints).
K4ABT_NAMES: Final[tuple[str, ...]] = (
    "PELVIS", "SPINE_NAVEL", "SPINE_CHEST", "NECK", "CLAVICLE_LEFT", "SHOULDER_LEFT",
    "ELBOW_LEFT", "WRIST_LEFT", "HAND_LEFT", "HANDTIP_LEFT", "THUMB_LEFT", "CLAVICLE_RIGHT",
    "SHOULDER_RIGHT", "ELBOW_RIGHT", "WRIST_RIGHT", "HAND_RIGHT", "HANDTIP_RIGHT",
    "THUMB_RIGHT", "HIP_LEFT", "KNEE_LEFT", "ANKLE_LEFT", "FOOT_LEFT", "HIP_RIGHT",
    "KNEE_RIGHT", "ANKLE_RIGHT", "FOOT_RIGHT", "HEAD", "NOSE", "EYE_LEFT", "EAR_LEFT",
    "EYE_RIGHT", "EAR_RIGHT",
)
N_K4ABT: Final[int] = len(K4ABT_NAMES)

#: Kinect v2 joint -> k4abt joint. Both trackers name sides anatomically (the person's own
#: left). SpineShoulder (between the shoulders, at the clavicles) has no k4abt joint of its
#: own: SPINE_CHEST is the closest on the spine; the face joints (nose, eyes, ears) and the
#: clavicles have no Kinect v2 counterpart and are dropped.
K4ABT_FOR_KINECT2: Final[dict[str, str]] = {
    "SpineBase": "PELVIS", "SpineMid": "SPINE_NAVEL", "Neck": "NECK", "Head": "HEAD",
    "ShoulderLeft": "SHOULDER_LEFT", "ElbowLeft": "ELBOW_LEFT", "WristLeft": "WRIST_LEFT",
    "HandLeft": "HAND_LEFT", "ShoulderRight": "SHOULDER_RIGHT", "ElbowRight": "ELBOW_RIGHT",
    "WristRight": "WRIST_RIGHT", "HandRight": "HAND_RIGHT", "HipLeft": "HIP_LEFT",
    "KneeLeft": "KNEE_LEFT", "AnkleLeft": "ANKLE_LEFT", "FootLeft": "FOOT_LEFT",
    "HipRight": "HIP_RIGHT", "KneeRight": "KNEE_RIGHT", "AnkleRight": "ANKLE_RIGHT",
    "FootRight": "FOOT_RIGHT", "SpineShoulder": "SPINE_CHEST", "HandTipLeft": "HANDTIP_LEFT",
    "ThumbLeft": "THUMB_LEFT", "HandTipRight": "HANDTIP_RIGHT", "ThumbRight": "THUMB_RIGHT",
}
#: index array: kinect2 joint j takes k4abt joint K4ABT_INDEX[j]
K4ABT_INDEX: Final[np.ndarray] = np.array(
    [K4ABT_NAMES.index(K4ABT_FOR_KINECT2[name]) for name in JOINT_NAMES], dtype=np.int64)

assert len(K4ABT_FOR_KINECT2) == N_JOINTS and set(K4ABT_FOR_KINECT2) == set(JOINT)


def k4abt_to_kinect2(points: np.ndarray, unit_m: float) -> np.ndarray:
    """(..., 32, 3) k4a depth-camera coordinates -> (..., 25, 3) episode camera space, metres.

    The Azure Kinect depth camera frame is the optical one (x right, y down, z forward, as
    k4abt and the ROS driver's markers give it); the episode's is x left, y up, z forward.
    unit_m: metres per input unit (0.001 for k4abt JSON millimetres, 1 for ROS markers).
    """
    points = np.asarray(points, dtype=np.float64)
    if points.shape[-2:] != (N_K4ABT, 3):
        raise ValueError(f"expected (..., {N_K4ABT}, 3) k4abt joints, got {points.shape}")
    out = points[..., K4ABT_INDEX, :] * unit_m
    return out * np.array([-1.0, -1.0, 1.0])


def untracked_to_nan(joints: np.ndarray) -> np.ndarray:
    """Joints at the origin or behind the sensor (z <= 0) -> NaN; (..., 25, 3) float64."""
    joints = np.array(joints, dtype=np.float64)
    bad = ~np.isfinite(joints).all(-1) | (joints[..., 2] <= 0)
    joints[bad] = np.nan
    return joints


#: Kinect for Windows SDK 1.x skeleton (NUI_SKELETON_POSITION_INDEX / JointType order, 20
#: joints), the same camera space as Kinect v2 (x to the sensor's left, y up, z forward, m).
KINECT1_NAMES: Final[tuple[str, ...]] = (
    "HipCenter", "Spine", "ShoulderCenter", "Head", "ShoulderLeft", "ElbowLeft", "WristLeft",
    "HandLeft", "ShoulderRight", "ElbowRight", "WristRight", "HandRight", "HipLeft",
    "KneeLeft", "AnkleLeft", "FootLeft", "HipRight", "KneeRight", "AnkleRight", "FootRight",
)
N_KINECT1: Final[int] = len(KINECT1_NAMES)

#: Kinect v2 joint -> Kinect v1 joint, or None where v1 has none (marked missing, never
#: invented). HipCenter is v2's SpineBase and Spine its SpineMid; ShoulderCenter, between
#: the shoulders, is v2's SpineShoulder (v2 added a Neck above it); the limbs and the head
#: keep their names. Kinect v1 has no Neck, hand tips or thumbs.
KINECT1_FOR_KINECT2: Final[dict[str, str | None]] = {
    "SpineBase": "HipCenter", "SpineMid": "Spine", "Neck": None, "Head": "Head",
    "ShoulderLeft": "ShoulderLeft", "ElbowLeft": "ElbowLeft", "WristLeft": "WristLeft",
    "HandLeft": "HandLeft", "ShoulderRight": "ShoulderRight", "ElbowRight": "ElbowRight",
    "WristRight": "WristRight", "HandRight": "HandRight", "HipLeft": "HipLeft",
    "KneeLeft": "KneeLeft", "AnkleLeft": "AnkleLeft", "FootLeft": "FootLeft",
    "HipRight": "HipRight", "KneeRight": "KneeRight", "AnkleRight": "AnkleRight",
    "FootRight": "FootRight", "SpineShoulder": "ShoulderCenter", "HandTipLeft": None,
    "ThumbLeft": None, "HandTipRight": None, "ThumbRight": None,
}
#: index array: kinect2 joint j takes kinect1 joint KINECT1_INDEX[j] (-1: missing)
KINECT1_INDEX: Final[np.ndarray] = np.array(
    [-1 if KINECT1_FOR_KINECT2[n] is None else KINECT1_NAMES.index(KINECT1_FOR_KINECT2[n])
     for n in JOINT_NAMES], dtype=np.int64)

assert set(KINECT1_FOR_KINECT2) == set(JOINT)


def kinect1_to_kinect2(points: np.ndarray) -> np.ndarray:
    """(..., 20, 3) Kinect v1 skeleton -> (..., 25, 3) Kinect v2 joints (NaN where v1 has
    no joint); the camera space is the same."""
    points = np.asarray(points, dtype=np.float64)
    if points.shape[-2:] != (N_KINECT1, 3):
        raise ValueError(f"expected (..., {N_KINECT1}, 3) Kinect v1 joints, got {points.shape}")
    out = points[..., np.maximum(KINECT1_INDEX, 0), :].copy()
    out[..., KINECT1_INDEX < 0, :] = np.nan
    return out
