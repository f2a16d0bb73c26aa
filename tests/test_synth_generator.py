"""Generator invariants: labels follow the hand's closure, people differ, seeds reproduce."""

from __future__ import annotations

import numpy as np
from _fixtures_data import small_episode

from pipeline.kinect import JOINT
from pipeline.synth.body import BodyPose, pose_body, skeleton
from pipeline.synth.episodes import SynthConfig, generate_episode
from pipeline.synth.people import sample_people


def torso_frame(j: np.ndarray) -> np.ndarray:
    h = j[JOINT["ShoulderLeft"]] - j[JOINT["ShoulderRight"]]
    v = j[JOINT["SpineShoulder"]] - j[JOINT["SpineMid"]]
    h, v = h / np.linalg.norm(h), v / np.linalg.norm(v)
    n = np.cross(h, v)
    return np.column_stack([h, v, n / np.linalg.norm(n)])


def test_labels_are_the_hands_closure():
    ep, closure = small_episode(n_frames=120)
    np.testing.assert_array_equal(ep.labels, (closure > SynthConfig().closed_threshold))
    assert 0 < ep.labels.mean() < 1  # both states occur
    # transitions take several frames: closure passes through intermediate values
    assert ((closure > 0.1) & (closure < 0.9)).sum() >= 3


def test_hand_target_lands_in_the_torso_frame_for_any_posture():
    person = sample_people(3, seed=1)[2]
    target = np.array([-0.12, 0.05, 0.38])
    for lean, twist in [(0.0, 0.0), (0.15, -0.3), (-0.05, 0.4)]:
        j = skeleton(person, BodyPose(hand_rs=target, lean=lean, twist=twist))
        u = (j[JOINT["HandRight"]] - j[JOINT["ShoulderRight"]]) @ torso_frame(j)
        np.testing.assert_allclose(u, target, atol=1e-9)


def test_closing_the_hand_moves_its_centre_towards_the_wrist():
    person = sample_people(1, seed=2)[0]
    dist = []
    for c in (0.0, 0.5, 1.0):
        j = skeleton(person, BodyPose(hand_rs=np.array([-0.1, 0.0, 0.4]), closure=c))
        dist.append(np.linalg.norm(j[JOINT["HandRight"]] - j[JOINT["WristRight"]]))
    assert dist[0] > dist[1] > dist[2]


def test_fist_is_more_compact_than_an_open_hand():
    person = sample_people(1, seed=2)[0]
    spans = []
    for c in (0.0, 1.0):
        g = pose_body(person, BodyPose(hand_rs=np.array([-0.1, 0.0, 0.4]), closure=c))
        pts = np.concatenate([g.a[g.part == 1], g.b[g.part == 1]])
        spans.append(np.ptp(pts[:, :2], axis=0).prod())
    assert spans[1] < 0.7 * spans[0]


def test_people_differ():
    people = sample_people(7, seed=0)
    for attr in ("height_m", "arm_m", "hand_length_m", "distance_m", "yaw_rad"):
        values = [getattr(p, attr) for p in people]
        assert np.unique(values).size == 7
        assert np.ptp(values) > 0.05 * abs(np.mean(values)) or attr == "yaw_rad"
    assert len({p.pid for p in people}) == 7


def test_same_seed_same_episode_other_seed_other_episode():
    a, _ = small_episode(n_frames=6)
    b, _ = small_episode(n_frames=6)
    np.testing.assert_array_equal(a.depth_mm, b.depth_mm)
    np.testing.assert_array_equal(a.joints, b.joints)
    other = sample_people(2, seed=4)[0]
    c, _ = generate_episode(other, 0, SynthConfig(), n_frames=6)
    assert not np.array_equal(a.depth_mm, c.depth_mm)


def test_sensor_effects_are_present():
    ep, _ = small_episode(n_frames=3)
    d = ep.depth_mm[0]
    assert d.dtype == np.uint16 and d.shape == (424, 512)
    assert 0.0 < (d == 0).mean() < 0.2  # missing pixels exist but are a minority
    valid = d[d > 0]
    assert valid.min() >= 500 and valid.max() <= 4500  # Kinect v2 range, millimetres


def test_synth_cli_is_deterministic_for_a_seed(tmp_path):
    import json
    import subprocess
    import sys

    def run(out, seed):
        cmd = [sys.executable, "-m", "pipeline", "synth", "--out", str(out), "--seed", str(seed),
               "--people", "1", "--frames", "8", "--jobs", "1"]
        subprocess.run(cmd, check=True, capture_output=True)
        return [e["sha256"] for e in json.loads((out / "manifest.json").read_text())["episodes"]]

    a, b, c = run(tmp_path / "a", 5), run(tmp_path / "b", 5), run(tmp_path / "c", 6)
    assert a == b and len(a) == 2
    assert set(a).isdisjoint(c)


def test_synth_cli_writes_the_generated_compression_and_the_same_frames(tmp_path):
    """Generated episodes carry GENERATED_COMPRESSION chunks; the frames read back are the
    generator's, whatever the compression."""
    import subprocess
    import sys

    from mcap.reader import make_reader

    from pipeline.episode import read_episode, write_episode
    from pipeline.generated import GENERATED_COMPRESSION

    cmd = [sys.executable, "-m", "pipeline", "synth", "--out", str(tmp_path), "--seed", "3",
           "--people", "1", "--frames", "8", "--jobs", "1"]
    subprocess.run(cmd, check=True, capture_output=True)
    path = sorted(tmp_path.glob("*.mcap"))[0]
    with open(path, "rb") as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    assert chunks and {c.compression for c in chunks} == {GENERATED_COMPRESSION}
    ep = read_episode(path)
    other = read_episode(write_episode(tmp_path / "zstd" / path.name, ep, compression="zstd"))
    assert np.array_equal(ep.depth_mm, other.depth_mm)
    assert np.array_equal(ep.labels, other.labels)


def test_open_hand_offset_is_cached_read_only_and_unchanged():
    from pipeline.synth.body import (
        DEFAULT_SHAPE,
        HandShape,
        _hand_centre,
        _hand_parts,
        _open_hand_offset,
    )
    person = sample_people(1, 4)[0]
    for shape in (DEFAULT_SHAPE, HandShape(spread=0.4, thumb_deg=25.0)):
        fresh = _hand_centre(*_hand_parts(person, 0.0, shape))
        cached = _open_hand_offset(person, shape)
        assert np.array_equal(cached, fresh)
        assert _open_hand_offset(person, shape) is cached
        assert not cached.flags.writeable
