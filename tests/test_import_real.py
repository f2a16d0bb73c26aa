"""``python -m pipeline import`` on the real recordings under ../shared/data/real.

Every real file either imports or is refused with one line and exit code 2; nothing is
written on refusal; the decoded depth is the driver's metres.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from _fixtures_import import REAL, k4abt_json, write_json

from pipeline.__main__ import COMMANDS
from pipeline.cli import run_commands
from pipeline.episode import read_episode
from pipeline.importers.bags import Bag
from pipeline.importers.mkv import read_mkv_depth

pytestmark = pytest.mark.skipif(not REAL.is_dir(), reason="../shared/data/real is absent")

XTION = sorted((REAL / "xtion-hsr-ros1").glob("*.bag"))
ROSBAG2 = sorted((REAL / "rosbag2-test-bags").glob("*.mcap"))
REALSENSE = REAL / "realsense-d435-ros1" / "single_depth_color_640x480.bag"
MKV = REAL / "azure-kinect-mkv" / "recording.mkv"
KINECTRON = REAL / "kinectron-kinect2-body" / "recorded_skeleton.json"


def run_import(capsys, *args) -> tuple[int, str, str]:
    code = run_commands("python -m pipeline", "", COMMANDS, ["import", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


def assert_refused(code: int, err: str, out_dir, *words: str) -> None:
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    for w in words:
        assert w in err, err
    assert not out_dir.exists() or not any(out_dir.iterdir()), "refusal wrote files"


def test_fixture_counts():
    assert len(XTION) == 5 and len(ROSBAG2) == 20 and REALSENSE.is_file() and MKV.is_file()


@pytest.mark.parametrize("bag", ROSBAG2, ids=lambda p: p.name[:48])
def test_rosbag2_bags_refused_cleanly(bag, tmp_path, capsys):
    out = tmp_path / "out"
    code, _, err = run_import(capsys, bag, "--out", out, "--participant", "p1", "--episode",
                              "e1")
    assert_refused(code, err, out)
    assert "no depth stream" in err or "not a readable ROS bag" in err


@pytest.mark.parametrize("bag", XTION, ids=lambda p: p.stem)
def test_xtion_without_body_names_the_missing_stream(bag, tmp_path, capsys):
    out = tmp_path / "out"
    code, _, err = run_import(capsys, bag, "--out", out, "--participant", "p1", "--episode",
                              "e1")
    assert_refused(code, err, out, "no body stream", "/hero/head_rgbd_sensor/depth_registered")


def test_xtion_with_a_body_of_another_time_says_both_ranges(tmp_path, capsys):
    out = tmp_path / "out"
    code, _, err = run_import(capsys, XTION[0], "--body", KINECTRON, "--out", out,
                              "--participant", "p1", "--episode", "e1")
    # kinectron recorded in 2018, the Xtion bags in 2019
    assert_refused(code, err, out, "does not overlap", "1518026639.648", "1556880")


@pytest.mark.parametrize("bag", XTION, ids=lambda p: p.stem)
def test_xtion_depth_decodes_to_metres(bag, tmp_path, capsys):
    out = tmp_path / "out"
    # the kinectron body is another recording's: --force-body past the plausibility check
    code, stdout, err = run_import(capsys, bag, "--body", KINECTRON, "--body-time-offset",
                                   "start", "--force-body", "--out", out, "--participant", "p1",
                                   "--episode", "e1")
    assert code == 0, err
    ep = read_episode(out / "p1_e1.mcap")
    assert ep.depth_mm.shape == (1, 480, 640)
    assert ep.intrinsics.fx == pytest.approx(537.03, abs=0.01)  # the colour CameraInfo
    with Bag([bag]) as b:
        raw = b.first("/hero/head_rgbd_sensor/depth_registered/image")
    metres = np.frombuffer(raw.data.tobytes(), "<f4").reshape(480, 640)
    nan = ~np.isfinite(metres)
    assert nan.mean() > 0.3  # the real driver leaves many pixels without reading
    assert (ep.depth_mm[0][nan] == 0).all()  # NaN -> no reading
    assert np.abs(ep.depth_mm[0][~nan] - metres[~nan] * 1000).max() <= 0.5
    # the person stands about 1.9 m away: the most common reading in the image's middle
    mid = ep.depth_mm[0][120:360, 200:440]
    hist, edges = np.histogram(mid[mid > 0] / 1000.0, bins=np.arange(0.5, 8.0, 0.1))
    assert 1.65 <= edges[np.argmax(hist)] + 0.05 <= 2.05
    assert ep.hand_states is not None  # the SDK body carries its hand state


def test_realsense_mono16_depth_units(tmp_path, capsys):
    out = tmp_path / "out"
    code, _, err = run_import(capsys, REALSENSE, "--body", KINECTRON, "--body-time-offset",
                              "start", "--force-body", "--out", out, "--participant", "p1",
                              "--episode", "e1")
    assert code == 0, err
    ep = read_episode(out / "p1_e1.mcap")
    assert ep.depth_mm.shape == (2, 480, 640)
    assert ep.intrinsics.fx == pytest.approx(390.43, abs=0.01)  # the Depth_0 camera info
    with Bag([REALSENSE]) as b:
        raw = b.first("/device_0/sensor_0/Depth_0/image/data")
    units = np.frombuffer(raw.data.tobytes(), "<u2").reshape(480, 640)
    np.testing.assert_array_equal(ep.depth_mm[0], units)  # depth unit 0.001 m
    wall = np.median(ep.depth_mm[0][ep.depth_mm[0] > 0]) / 1000.0
    assert 1.2 < wall < 1.6  # the office wall


def test_azure_kinect_mkv_with_k4abt_body(tmp_path, capsys):
    depth = read_mkv_depth(MKV)
    assert depth.mode == "NFOV_UNBINNED" and depth.depth_mm[0].shape == (576, 640)
    assert depth.intrinsics.fx == pytest.approx(0.49278 * 1024, abs=0.05)
    # a body stream on the same device clock (k4abt's timestamp_usec)
    from pipeline.episode import Episode, EpisodeMeta
    fake = Episode(EpisodeMeta("p1", "e1"), depth.stamps_ns, np.full((1, 25, 3), 0.5))
    fake.joints[..., 2] = 1.5
    body = write_json(tmp_path / "body.json", k4abt_json(fake))
    out = tmp_path / "out"
    code, _, err = run_import(capsys, MKV, "--body", body, "--force-body", "--out", out,
                              "--participant", "p1", "--episode", "e1")
    assert code == 0, err
    ep = read_episode(out / "p1_e1.mcap")
    import av
    with av.open(str(MKV)) as c:
        s = next(s for s in c.streams.video if s.metadata.get("title") == "DEPTH")
        pkt = next(p for p in c.demux(s) if p.size)
        big = np.frombuffer(bytes(pkt), ">u2").reshape(576, 640)
    np.testing.assert_array_equal(ep.depth_mm[0], big)
    table = np.median(big[big > 0]) / 1000.0
    assert 1.0 < table < 2.0  # a mug on a table about 1.5 m away
    np.testing.assert_allclose(ep.joints[0, 11], [0.5, 0.5, 1.5], atol=1e-9)


def test_azure_kinect_mkv_without_body_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    code, _, err = run_import(capsys, MKV, "--out", out, "--participant", "p1", "--episode",
                              "e1")
    assert_refused(code, err, out, "no body stream")


def test_kinectron_body_json_reads_hand_states():
    from pipeline.importers.bodies import read_body_file
    body = read_body_file(KINECTRON)
    assert body.joints.shape == (286, 25, 3) and body.clock
    raw = json.loads(KINECTRON.read_text())
    np.testing.assert_array_equal(body.hand_state, [b["rightHandState"] for b in raw])
    assert {2, 3} <= set(body.hand_state.tolist())  # real Open and Closed runs
    assert np.nanmedian(body.joints[:, 0, 2]) == pytest.approx(2.2, abs=0.3)


def test_existing_target_needs_force(tmp_path, capsys):
    out = tmp_path / "out"
    args = [XTION[3], "--body", KINECTRON, "--body-time-offset", "start", "--force-body",
            "--out", out, "--participant", "p1", "--episode", "e1"]
    assert run_import(capsys, *args)[0] == 0
    before = (out / "p1_e1.mcap").read_bytes()
    code, _, err = run_import(capsys, *args[:-1], "e1")
    assert code == 2 and "--force" in err and len(err.strip().splitlines()) == 1
    assert (out / "p1_e1.mcap").read_bytes() == before
    code, _, err = run_import(capsys, XTION[4], *args[1:], "--force")
    assert code == 0, err
    assert (out / "p1_e1.mcap").read_bytes() != before
    assert sorted(p.name for p in out.iterdir()) == ["p1_e1.mcap"]  # no temp file left


def test_unknown_topic_lists_the_topics(tmp_path, capsys):
    out = tmp_path / "out"
    code, _, err = run_import(capsys, XTION[0], "--depth-topic", "/camera/depth/image_raw",
                              "--body", KINECTRON, "--out", out, "--participant", "p1",
                              "--episode", "e1")
    assert_refused(code, err, out, "/camera/depth/image_raw",
                   "/hero/head_rgbd_sensor/rgb/image_raw (sensor_msgs/msg/Image)")


def test_unsupported_encoding_names_the_supported(tmp_path, capsys):
    out = tmp_path / "out"
    code, _, err = run_import(capsys, XTION[0], "--depth-topic",
                              "/hero/head_rgbd_sensor/rgb/image_raw", "--body", KINECTRON,
                              "--body-time-offset", "start", "--out", out, "--participant",
                              "p1", "--episode", "e1")
    assert_refused(code, err, out, "'rgb8' is not supported", "16UC1", "32FC1", "mono16",
                   "compressedDepth")


def test_path_tricks_in_ids_refused(tmp_path, capsys):
    out = tmp_path / "out"
    code, _, err = run_import(capsys, XTION[0], "--body", KINECTRON, "--out", out,
                              "--participant", "../etc", "--episode", "e1")
    assert_refused(code, err, out, "participant")


ALL_FILES = sorted(p for p in REAL.rglob("*") if p.is_file())


@pytest.mark.parametrize("path", ALL_FILES, ids=lambda p: f"{p.parent.name}/{p.name}"[:60])
def test_every_real_file_alone_is_refused_in_one_line(path, tmp_path, capsys):
    """None of the real files holds depth and a body together: each alone is refused."""
    out = tmp_path / "out"
    code, _, err = run_import(capsys, path, "--out", out, "--participant", "p1", "--episode",
                              "e1")
    assert_refused(code, err, out)


@pytest.mark.parametrize("damage", ["empty", "truncated", "garbage"])
def test_damaged_recordings_refused_and_existing_episode_kept(damage, tmp_path, capsys):
    src = tmp_path / f"{damage}.bag"
    data = XTION[0].read_bytes()
    src.write_bytes({"empty": b"", "truncated": data[:600_000],
                     "garbage": b"#ROSBAG V2.0\n" + bytes(5000)}[damage])
    out = tmp_path / "out"
    out.mkdir()
    (out / "p1_e1.mcap").write_bytes(b"previous episode")
    code, _, err = run_import(capsys, src, "--body", KINECTRON, "--out", out, "--participant",
                              "p1", "--episode", "e1", "--force")
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert sorted(p.name for p in out.iterdir()) == ["p1_e1.mcap"]
    assert (out / "p1_e1.mcap").read_bytes() == b"previous episode"


def test_body_file_given_as_the_recording(tmp_path, capsys):
    out = tmp_path / "out"
    code, _, err = run_import(capsys, KINECTRON, "--out", out, "--participant", "p1",
                              "--episode", "e1")
    assert_refused(code, err, out, "--body")
