"""An articulated body made of capsules: Kinect v2 joints and renderable geometry.

:func:`pose_body` poses a person's :class:`BodyGeometry` for a :class:`BodyPose` (hand target
in the torso frame, ``closure`` 0 = fingers spread, 1 = fist; :class:`HandShape`);
:func:`skeleton` gives its 25 Kinect v2 joints (camera space, metres);
:func:`camera_from_room` converts room coordinates to camera space.

Method: docs/synthetic-data.md, *Body and hand*.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np

from pipeline.kinect import JOINT, N_JOINTS
from pipeline.synth.people import Person

PART_BODY, PART_RIGHT_HAND, PART_LEFT_HAND = 0, 1, 2

# Vertical joint heights above SpineBase as fractions of body height, from the segment
# tables of Winter (4th ed., Fig. 4.1): hip 0.52 H, shoulder 0.818 H, chin 0.87 H, head 0.936 H.
_SPINE_MID, _SPINE_SHOULDER, _NECK, _HEAD = 0.11, 0.29, 0.34, 0.415
_SHOULDER, _KNEE, _ANKLE, _FOOT = 0.285, -0.245, -0.48, -0.50
_HIP_HEIGHT = 0.52

# Joint flexion of a full fist (degrees): MCP, PIP, DIP, from typical ranges of motion.
_FIST_FLEXION = np.deg2rad([85.0, 100.0, 65.0])
# Finger lengths (fraction of hand length) index, middle, ring, little; phalanx split.
_FINGER_LENGTH = np.array([0.40, 0.45, 0.42, 0.34])
_PHALANX_SPLIT = np.array([0.45, 0.31, 0.24])
_FINGER_SPREAD = np.deg2rad([9.0, 2.0, -5.0, -13.0])  # abduction of a fanned open hand
_N_PALM = 9  # the first parts of a hand are its palm spheres
_PALM_RELIEF = 0.35  # the palm is a flat slab, not a row of balls


@dataclass
class BodyPose:
    """Pose of a person at one instant.

    hand_rs: (3,) desired right hand centre w.r.t. the right shoulder in the torso frame
        (h, v, n), metres, for an open hand; the wrist is placed so that the open hand's centre
        lands there (a closing hand's centre then moves towards the wrist).
    closure: 0 open (fingers spread) ... 1 fist.
    wrist_roll: rotation of the hand about its finger axis (0 = palm faces the camera), rad.
    wrist_pitch: flexion of the hand about its thumb axis (positive tips the fingers forward).
    left_hand_rs: (3,) left hand centre w.r.t. the left shoulder (h, v, n), None = hanging arm.
    sway: (3,) displacement of the whole body in the room, metres.
    lean: forward lean of the upper body about its h axis, rad; twist: extra yaw, rad.
    """

    hand_rs: np.ndarray
    closure: float = 0.0
    wrist_roll: float = 0.0
    wrist_pitch: float = 0.0
    left_hand_rs: np.ndarray | None = None
    sway: np.ndarray = field(default_factory=lambda: np.zeros(3))
    lean: float = 0.0
    twist: float = 0.0
    shape: HandShape | None = None  # finger/thumb/sleeve variation (None = the default hand)


@dataclass(frozen=True)
class HandShape:
    """Variation of one hand beyond its closure (domain randomisation, docs/synthetic-data.md).

    spin: in-plane rotation of the hand about the torso's forward axis, rad (0 = fingers up);
    curl: (4,) extra flexion of index..little as a fraction of the remaining range (partial
        curls of an open hand; a finger at closure c is drawn at c + curl (1 - c));
    spread: factor on the open hand's finger abduction: 1 fans the fingers out from the
        middle finger, 0 holds them parallel, -1 (the default) presses them together so that
        the tips touch (why that is the default: docs/synthetic-data.md, *Why the upright
        hand presses its fingers together*);
    finger_scale: factor on finger lengths; thumb_deg: angle of the open thumb from the
        fingers (small = tucked along the palm, 50 = default, 75 = out);
    forearm_scale: factor on the forearm's radius (sleeves, muscle);
    object_radius_m: radius of a held cylinder across the palm (0 = none), drawn when the
        hand is more than half closed.
    """

    spin: float = 0.0
    curl: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    spread: float = -1.0
    finger_scale: float = 1.0
    thumb_deg: float = 50.0
    forearm_scale: float = 1.0
    object_radius_m: float = 0.0

    def finger_closure(self, closure: float) -> np.ndarray:
        """(4,) closure of index..little for the hand's closure ``closure``."""
        c = float(np.clip(closure, 0.0, 1.0))
        return np.clip(c + np.asarray(self.curl) * (1.0 - c), 0.0, 1.0)


DEFAULT_SHAPE = HandShape()


@dataclass
class BodyGeometry:
    """Joints and capsules of a posed body, all in camera space (metres).

    joints (25, 3); capsules a (K, 3), b (K, 3) end points, radius (K,), part (K,) int,
    relief (K,): depth of the capsule's front surface as a fraction of its radius (1 = round,
    smaller = flattened towards the camera, e.g. the palm).
    """

    joints: np.ndarray
    a: np.ndarray
    b: np.ndarray
    radius: np.ndarray
    part: np.ndarray
    relief: np.ndarray


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix about a unit ``axis`` by ``angle`` (Rodrigues)."""
    x, y, z = axis / np.linalg.norm(axis)
    c, s, C = np.cos(angle), np.sin(angle), 1 - np.cos(angle)
    return np.array([[c + x * x * C, x * y * C - z * s, x * z * C + y * s],
                     [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
                     [z * x * C - y * s, z * y * C + x * s, c + z * z * C]])


_LEFT, _UP, _FWD = np.eye(3)


def camera_from_room(person: Person) -> tuple[np.ndarray, np.ndarray]:
    """(R, c): a room point p maps to camera space as ``R @ (p - c)``."""
    c = np.array([0.0, person.camera_height_m, 0.0])
    # pitch down by theta: the camera's forward axis tilts towards -y
    R = _rot(np.array([1.0, 0.0, 0.0]), person.camera_pitch_rad)
    return R, c


def _two_link(shoulder: np.ndarray, wrist: np.ndarray, l1: float, l2: float,
              pole: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Elbow of a two-link arm reaching ``wrist`` (clamped to reach), bending towards ``pole``."""
    d_vec = wrist - shoulder
    d = float(np.linalg.norm(d_vec))
    d_clamped = float(np.clip(d, abs(l1 - l2) + 1e-3, (l1 + l2) * 0.999))
    e = d_vec / max(d, 1e-9)
    wrist = shoulder + e * d_clamped
    a = (l1 * l1 - l2 * l2 + d_clamped * d_clamped) / (2 * d_clamped)
    r = np.sqrt(max(l1 * l1 - a * a, 0.0))
    p = pole - np.dot(pole, e) * e
    p /= max(np.linalg.norm(p), 1e-9)
    return shoulder + a * e + r * p, wrist


def _hand_parts(person: Person, closure: float,
                shape: HandShape = DEFAULT_SHAPE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Capsules of a right hand in its own frame (x thumb side, y fingers, z palm normal).

    Returns a (K, 3), b (K, 3), radius (K,); the wrist is the origin.
    """
    L, W = person.hand_length_m, person.hand_width_m
    palm_len = 0.47 * L
    a, b, r = [], [], []
    for py in (0.18, 0.5, 0.82):  # palm: 3 x 3 spheres
        for px in (-0.33, 0.0, 0.33):
            c = np.array([px * W, py * palm_len, 0.0])
            a.append(c)
            b.append(c)
            r.append(0.22 * W)
    fingers = shape.finger_closure(closure)
    for k in range(4):
        flex = fingers[k] * _FIST_FLEXION
        base = np.array([(0.375 - 0.25 * k) * W, palm_len, 0.0])
        spread = _FINGER_SPREAD[k] * shape.spread * (1.0 - fingers[k])
        direction = np.array([np.sin(spread), np.cos(spread), 0.0])
        angle = 0.0
        p = base
        for j in range(3):
            angle += flex[j]
            # flexion curls the finger towards the palm side (+z)
            d = np.cos(angle) * direction + np.sin(angle) * np.array([0.0, 0.0, 1.0])
            q = p + d * _FINGER_LENGTH[k] * _PHALANX_SPLIT[j] * L * shape.finger_scale
            a.append(p)
            b.append(q)
            r.append(0.085 * W * (1.0 - 0.12 * j))
            p = q
    # thumb: from the palm's thumb side, outwards and up; folds across the palm when closed
    closure = float(np.clip(closure, 0.0, 1.0))
    t0 = np.array([0.42 * W, 0.2 * palm_len, 0.01])
    th = np.deg2rad(shape.thumb_deg)
    open_dir = np.array([np.sin(th), np.cos(th), 0.15 + 0.3 * max(0.0, 0.7 - th)])
    closed_dir = np.array([-0.55, 0.45, 0.7])
    d1 = (1 - closure) * open_dir + closure * closed_dir
    d1 /= np.linalg.norm(d1)
    t1 = t0 + d1 * 0.22 * L
    d2 = (1 - closure) * open_dir + closure * np.array([-0.9, -0.1, 0.4])
    d2 /= np.linalg.norm(d2)
    t2 = t1 + d2 * 0.17 * L
    a += [t0, t1]
    b += [t1, t2]
    r += [0.1 * W, 0.085 * W]
    return np.array(a), np.array(b), np.array(r)


def _hand_centre(a: np.ndarray, b: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Volume-weighted centroid of capsules (the tracker's idea of the hand's centre)."""
    mid = 0.5 * (a + b)
    vol = r ** 2 * (np.linalg.norm(b - a, axis=1) + 4.0 / 3.0 * r)
    return (mid * vol[:, None]).sum(0) / vol.sum()


def _open_hand_offset(person: Person, shape: HandShape = DEFAULT_SHAPE) -> np.ndarray:
    """(3,) open hand's centre in the hand's frame, metres (read-only).

    Cached: every frame of a person poses the same open hand (a quarter of
    :func:`pose_body`'s time). The key keeps only what shapes the hand itself, so that a
    spin drawn per frame, the sleeve or a held object do not miss the cache."""
    return _open_hand_centre(person, replace(shape, spin=0.0, forearm_scale=1.0,
                                             object_radius_m=0.0))


@lru_cache(maxsize=256)
def _open_hand_centre(person: Person, shape: HandShape) -> np.ndarray:
    centre = _hand_centre(*_hand_parts(person, 0.0, shape))
    centre.flags.writeable = False
    return centre


def pose_body(person: Person, pose: BodyPose) -> BodyGeometry:
    """Joints and capsules of ``person`` in ``pose``, in camera space."""
    H = person.height_m
    sw, hw = person.shoulder_width_m, person.hip_width_m
    # body-local -> room
    yaw = person.yaw_rad + 0.0
    B = _rot(_UP, yaw) @ np.column_stack([-_LEFT, _UP, -_FWD])  # local (l,u,f) -> room
    root = np.array([person.lateral_m, _HIP_HEIGHT * H, person.distance_m]) + pose.sway
    # upper body rotation (lean about the left axis, twist about up), about SpineBase
    U = _rot(_UP, pose.twist) @ _rot(_LEFT, -pose.lean)

    loc = np.zeros((N_JOINTS, 3))
    up = lambda f, x=0.0, z=0.0: np.array([x, f * H, z])  # noqa: E731
    loc[JOINT["SpineBase"]] = 0.0
    loc[JOINT["SpineMid"]] = U @ up(_SPINE_MID)
    loc[JOINT["SpineShoulder"]] = U @ up(_SPINE_SHOULDER)
    loc[JOINT["Neck"]] = U @ up(_NECK, z=0.005)
    loc[JOINT["Head"]] = U @ up(_HEAD, z=0.01)
    sl = U @ up(_SHOULDER, x=sw / 2)
    sr = U @ up(_SHOULDER, x=-sw / 2)
    loc[JOINT["ShoulderLeft"]], loc[JOINT["ShoulderRight"]] = sl, sr
    for side, sx in (("Left", 1.0), ("Right", -1.0)):
        x = sx * hw / 2
        loc[JOINT[f"Hip{side}"]] = up(-0.02, x=x)
        loc[JOINT[f"Knee{side}"]] = up(_KNEE, x=x, z=0.01)
        loc[JOINT[f"Ankle{side}"]] = up(_ANKLE, x=x, z=-0.01)
        loc[JOINT[f"Foot{side}"]] = up(_FOOT, x=x, z=0.08)

    # right arm: wrist placed so the open hand's centre lands on the target
    shape = pose.shape or DEFAULT_SHAPE
    hand_R = U @ _rot(_FWD, shape.spin) @ np.column_stack([_LEFT, _UP, _FWD])  # hand axes
    hand_R = hand_R @ _rot(np.array([0.0, 1.0, 0.0]), pose.wrist_roll) \
        @ _rot(np.array([1.0, 0.0, 0.0]), -pose.wrist_pitch)
    target = sr + U @ np.asarray(pose.hand_rs, dtype=float)
    wrist_goal = target - hand_R @ _open_hand_offset(person, shape)
    elbow_r, wrist_r = _two_link(sr, wrist_goal, person.upper_arm_m, person.forearm_m,
                                 U @ np.array([-0.45, -1.0, -0.35]))
    ha, hb, hr = _hand_parts(person, float(np.clip(pose.closure, 0.0, 1.0)), shape)
    ha, hb = wrist_r + ha @ hand_R.T, wrist_r + hb @ hand_R.T
    loc[JOINT["ElbowRight"]], loc[JOINT["WristRight"]] = elbow_r, wrist_r
    loc[JOINT["HandRight"]] = _hand_centre(ha, hb, hr)
    loc[JOINT["HandTipRight"]] = hb[9 + 3 * 1 + 2]  # middle finger tip
    loc[JOINT["ThumbRight"]] = hb[-1]

    # left arm: hanging by the side unless a target is given
    if pose.left_hand_rs is None:
        l_goal = sl + U @ np.array([0.04, -0.96 * person.arm_m, 0.03])
    else:
        l_goal = sl + U @ np.asarray(pose.left_hand_rs, dtype=float)
    elbow_l, wrist_l = _two_link(sl, l_goal, person.upper_arm_m, person.forearm_m,
                                 U @ np.array([0.45, -1.0, -0.35]))
    fore_l = (wrist_l - elbow_l) / np.linalg.norm(wrist_l - elbow_l)
    hand_l = wrist_l + fore_l * 0.4 * person.hand_length_m
    loc[JOINT["ElbowLeft"]], loc[JOINT["WristLeft"]] = elbow_l, wrist_l
    loc[JOINT["HandLeft"]] = hand_l
    loc[JOINT["HandTipLeft"]] = wrist_l + fore_l * 0.95 * person.hand_length_m
    loc[JOINT["ThumbLeft"]] = hand_l + U @ np.array([0.0, 0.0, 0.04])

    j = loc
    caps: list[tuple[np.ndarray, np.ndarray, float, int, float]] = []

    def cap(p: np.ndarray, q: np.ndarray, rad: float, part: int = PART_BODY,
            relief: float = 1.0) -> None:
        caps.append((p, q, rad, part, relief))

    for sx in (-1.0, 1.0):  # torso as two capsules side by side
        cap(U @ up(0.03, x=sx * 0.2 * sw), U @ up(0.255, x=sx * 0.26 * sw), 0.06 * H,
            relief=0.6)
    cap(j[JOINT["HipLeft"]], j[JOINT["HipRight"]], 0.065 * H)
    cap(j[JOINT["SpineShoulder"]], j[JOINT["Head"]] - U @ up(0.05), 0.03 * H)
    cap(j[JOINT["Head"]], j[JOINT["Head"]], 0.062 * H)
    for side in ("Left", "Right"):
        fore = shape.forearm_scale if side == "Right" else 1.0
        cap(j[JOINT[f"Shoulder{side}"]], j[JOINT[f"Elbow{side}"]], 0.026 * H * fore ** 0.5)
        cap(j[JOINT[f"Elbow{side}"]], j[JOINT[f"Wrist{side}"]], 0.019 * H * fore)
        cap(j[JOINT[f"Hip{side}"]], j[JOINT[f"Knee{side}"]], 0.04 * H)
        cap(j[JOINT[f"Knee{side}"]], j[JOINT[f"Ankle{side}"]], 0.028 * H)
        cap(j[JOINT[f"Ankle{side}"]], j[JOINT[f"Foot{side}"]], 0.022 * H)
    cap(wrist_l + fore_l * 0.02, loc[JOINT["HandTipLeft"]], 0.3 * person.hand_width_m,
        PART_LEFT_HAND)
    for i, (p, q, rad) in enumerate(zip(ha, hb, hr, strict=True)):
        cap(p, q, float(rad), PART_RIGHT_HAND, _PALM_RELIEF if i < _N_PALM else 1.0)
    if shape.object_radius_m > 0 and pose.closure > 0.5:  # a cylinder held across the palm
        ro = shape.object_radius_m
        mid = np.array([0.0, 0.62 * 0.47 * person.hand_length_m, ro + 0.012])
        half = np.array([0.75 * person.hand_width_m, 0.0, 0.0])
        cap(wrist_r + hand_R @ (mid - half), wrist_r + hand_R @ (mid + half), ro)

    a = np.array([c[0] for c in caps])
    b = np.array([c[1] for c in caps])
    R, c0 = camera_from_room(person)
    to_cam = lambda p: (R @ ((p @ B.T) + root - c0).T).T  # noqa: E731
    return BodyGeometry(joints=to_cam(loc), a=to_cam(a), b=to_cam(b),
                        radius=np.array([c[2] for c in caps]),
                        part=np.array([c[3] for c in caps], dtype=np.int8),
                        relief=np.array([c[4] for c in caps]))


def skeleton(person: Person, pose: BodyPose) -> np.ndarray:
    """Ideal (noise-free) Kinect v2 joints (25, 3) of ``person`` in ``pose``, camera space."""
    return pose_body(person, pose).joints
