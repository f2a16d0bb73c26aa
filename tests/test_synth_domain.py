"""Domain randomisation and sensor profiles: factors in range, labels from the rendered hand."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.kinect import JOINT, KINECT_V2
from pipeline.synth.body import (
    _N_PALM,
    DEFAULT_SHAPE,
    BodyPose,
    HandShape,
    _hand_parts,
    pose_body,
)
from pipeline.synth.domain import DomainConfig, draw_domain, teleop_points
from pipeline.synth.episodes import SynthConfig, generate_episode
from pipeline.synth.people import sample_people
from pipeline.synth.render import SENSORS, sensor_depth_mm
from study.errors import UserError


def test_default_shape_is_the_original_hand():
    person = sample_people(1, seed=0)[0]
    for c in (0.0, 0.4, 1.0):
        a, b, r = _hand_parts(person, c)
        a2, b2, r2 = _hand_parts(person, c, HandShape())
        assert np.array_equal(a, a2) and np.array_equal(b, b2) and np.array_equal(r, r2)
    assert DEFAULT_SHAPE == HandShape()


FINGERS = _N_PALM + 3 * np.arange(4)  # the first phalanx of index..little in _hand_parts


def test_open_fingers_fan_out_and_more_spread_fans_them_wider():
    """Abduction moves each finger away from the middle finger: the gaps between neighbouring
    fingertips are wider than between their bases, and grow with ``spread``."""
    person = sample_people(1, seed=0)[0]

    def tip_gaps(spread: float) -> np.ndarray:
        a, b, _ = _hand_parts(person, 0.0, HandShape(spread=spread))
        base_x, tip_x = a[FINGERS, 0], b[FINGERS + 2, 0]
        return np.abs(np.diff(tip_x)) - np.abs(np.diff(base_x))

    assert np.all(tip_gaps(1.0) > 0)
    assert np.all(tip_gaps(1.6) > tip_gaps(1.0))
    assert np.allclose(tip_gaps(0.0), 0.0, atol=1e-9)  # together: parallel fingers


def test_the_default_open_hand_presses_its_fingers_together():
    """The upright default hand (spread -1) is the mirror of the fanned one: its tips lean
    towards the middle finger by the same angles, so they are closer than the knuckles."""
    person = sample_people(1, seed=0)[0]
    a, b, _ = _hand_parts(person, 0.0)
    assert np.all(np.abs(np.diff(b[FINGERS + 2, 0])) < np.abs(np.diff(a[FINGERS, 0])))
    fanned = _hand_parts(person, 0.0, HandShape(spread=1.0))
    lean = b[FINGERS + 2, 0] - a[FINGERS, 0]
    assert np.allclose(lean, -(fanned[1][FINGERS + 2, 0] - fanned[0][FINGERS, 0]))
    assert DomainConfig().spread == (-1.0, 1.6)  # the randomised hand spans both


def test_drawn_factors_lie_in_their_ranges():
    cfg = DomainConfig(sensors={"kinect_v2": 1.0, "stereo": 1.0}, appearance_p=1.0)
    people = sample_people(5, seed=0)
    doms = [draw_domain(p, e, cfg) for p in people for e in range(6)]
    d = np.array([x.person.distance_m for x in doms])
    assert d.min() >= 0.8 and d.max() <= 3.5 and np.ptp(d) > 1.0
    spin = np.rad2deg([x.shape.spin for x in doms])
    assert np.abs(spin).max() <= 90 and np.ptp(spin) > 60
    assert {x.sensor for x in doms} == {"kinect_v2", "stereo"}
    assert all(0.85 * p.hand_length_m <= x.person.hand_length_m <= 1.18 * p.hand_length_m
               for p, x in zip(np.repeat(people, 6), doms, strict=True))
    # deterministic per (person, episode)
    assert draw_domain(people[0], 2, cfg) == draw_domain(people[0], 2, cfg)
    # without appearance randomisation: the upright default hand, the rest still drawn
    plain = [draw_domain(p, e, DomainConfig(appearance_p=0.0)) for p in people for e in range(3)]
    assert all(x.shape.spin == 0 and x.shape.curl == (0.0,) * 4 and x.roll == 0 for x in plain)
    assert np.ptp([x.person.distance_m for x in plain]) > 1.0


def test_camera_placement_is_drawn_per_episode_only_when_asked():
    people = sample_people(5, seed=0)
    cfg = DomainConfig(appearance_p=0.0)
    moved = DomainConfig(appearance_p=0.0, camera_height_m=(0.8, 1.25),
                         camera_pitch_deg=(-4.0, 9.0))
    for p in people:
        for e in range(4):
            a, b = draw_domain(p, e, cfg), draw_domain(p, e, moved)
            assert a.person.camera_height_m == p.camera_height_m  # the person's own
            assert a.person.camera_pitch_rad == p.camera_pitch_rad
            assert 0.8 <= b.person.camera_height_m <= 1.25
            assert -4.0 <= np.rad2deg(b.person.camera_pitch_rad) <= 9.0
            # every other draw is the same with or without the camera factors
            assert b.person.distance_m == a.person.distance_m and b.shape == a.shape
            assert b.meta()["camera_height_m"] == f"{b.person.camera_height_m:.3f}"
    heights = [draw_domain(p, e, moved).person.camera_height_m for p in people for e in range(4)]
    assert np.ptp(heights) > 0.25


def test_an_absolute_hand_length_range_replaces_the_persons_scaled_hand():
    people = sample_people(6, seed=0)
    cfg = DomainConfig(appearance_p=0.0, hand_length_m=(0.155, 0.225))
    doms = [draw_domain(p, e, cfg) for p in people for e in range(5)]
    lengths = np.array([d.person.hand_length_m for d in doms])
    assert lengths.min() >= 0.155 and lengths.max() <= 0.225 and np.ptp(lengths) > 0.04
    plain = [draw_domain(p, e, DomainConfig(appearance_p=0.0)) for p in people for e in range(5)]
    for d, q in zip(doms, plain, strict=True):  # the episode's proportions, other draws kept
        assert d.person.hand_width_m / d.person.hand_length_m == pytest.approx(
            q.person.hand_width_m / q.person.hand_length_m)
        assert d.person.distance_m == q.person.distance_m and d.shape == q.shape
    with pytest.raises(UserError):  # a length no hand has, from a profile
        from pipeline.profiles import build_config
        build_config(DomainConfig, {"hand_length_m": [0.155, 2.0]}, "synth.domain")


def test_unknown_keys_and_sensors_are_user_errors():
    with pytest.raises(UserError):
        DomainConfig.from_dict({"distance": [1, 2]})
    with pytest.raises(UserError):
        DomainConfig.from_dict({"sensors": {"lidar": 1.0}})
    assert not DomainConfig.from_dict(None).enabled


def test_teleop_points_span_the_keyposes_and_task_region():
    person = sample_people(1, seed=0)[0]
    pts = teleop_points(person)
    assert pts.shape == (24, 3)
    assert np.linalg.norm(pts[:16], axis=1).max() == pytest.approx(person.comfortable_reach_m)
    assert np.ptp(pts[:, 0]) > 0.3 and np.ptp(pts[:, 1]) > 0.2


def test_in_plane_rotation_turns_the_fingers_in_the_image():
    person = sample_people(1, seed=0)[0]
    tips = []
    for spin in (0.0, np.pi / 2):
        j = pose_body(person, BodyPose(hand_rs=np.array([-0.1, 0.0, 0.4]),
                                       shape=HandShape(spin=spin))).joints
        d = KINECT_V2.project(j[JOINT["HandTipRight"]]) - KINECT_V2.project(j[JOINT["WristRight"]])
        tips.append(d / np.linalg.norm(d))
    assert abs(tips[0][1]) > 0.8  # fingers up in the image (v decreases)
    assert abs(tips[1][0]) > 0.8  # fingers sideways


def test_labels_follow_the_rendered_mean_finger_closure():
    person = sample_people(2, seed=3)[1]
    cfg = SynthConfig(domain={"curl_p": 1.0, "curl_max": 0.4, "appearance_p": 1.0})
    ep, closure = generate_episode(person, 0, cfg, n_frames=90)
    np.testing.assert_array_equal(ep.labels, closure > 0.5)
    assert ep.meta.extra["sensor"] == "kinect_v2" and "spin_deg" in ep.meta.extra
    curl = np.array([float(x) for x in ep.meta.extra["curl"].split(",")])
    # a curled finger never opens further than its curl: the open hand's true closure is
    # at least the mean curl
    assert closure.min() >= curl.mean() - 1e-9


def _scene():
    z = np.full((60, 80), 3.0, np.float32)
    z[20:40, 30:50] = 1.2  # a near block in front of a wall
    return z, np.ones_like(z)


def test_structured_light_quantises_disparity_and_shadows_an_edge():
    z, cos = _scene()
    s = SENSORS["kinect_v1"]
    mm = sensor_depth_mm(z, cos, np.random.default_rng(0), s)
    wall = mm[5:15, :][mm[5:15, :] > 0].astype(float) / 1000
    disp = s.focal_baseline_px_m / wall
    steps = disp / s.disparity_step_px
    assert np.abs(steps - np.round(steps)).max() < 0.02  # on the 1/8-pixel grid
    # the projector's shadow: missing wall left of the block's left edge, none on the right
    left = (mm[22:38, 30 - 12:30] == 0).mean()
    right = (mm[22:38, 51:60] == 0).mean()
    assert left > 0.5 > right


def test_stereo_noise_grows_with_depth_and_tof_is_unchanged():
    rng = np.random.default_rng(1)
    for near, far in [(1.0, 3.0)]:
        out = []
        for d in (near, far):
            z = np.full((80, 80), d, np.float32)
            mm = sensor_depth_mm(z, np.ones_like(z), rng, SENSORS["stereo"]).astype(float)
            out.append(mm[mm > 0].std())
        assert out[1] > 4 * out[0]
    z, cos = _scene()
    a = sensor_depth_mm(z, cos, np.random.default_rng(2), SENSORS["kinect_v2"])
    from pipeline.synth.render import SensorModel

    b = sensor_depth_mm(z, cos, np.random.default_rng(2), SensorModel())
    assert np.array_equal(a, b)
