"""Episode format: exact round trip, and one clear error for every kind of bad file."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from _fixtures_data import small_episode, write_raw_bag

from pipeline.episode import EpisodeError, open_episode, read_episode, write_episode


@pytest.fixture(scope="module")
def episode():
    return small_episode(n_frames=10)[0]


@pytest.fixture(scope="module")
def bag(tmp_path_factory, episode):
    return write_episode(tmp_path_factory.mktemp("ep") / "syn01_e1.mcap", episode,
                         chunk_size=256 * 1024)


def test_round_trip_is_exact(bag, episode):
    back = read_episode(bag)
    assert back.meta == episode.meta
    np.testing.assert_array_equal(back.stamps_ns, episode.stamps_ns)
    np.testing.assert_array_equal(back.depth_mm, episode.depth_mm)
    np.testing.assert_array_equal(back.joints, episode.joints)  # NaN positions included
    np.testing.assert_array_equal(back.labels, episode.labels)
    assert back.intrinsics == episode.intrinsics


@pytest.mark.parametrize("compression", ["lz4", "none"])
def test_every_chunk_compression_round_trips_exactly(tmp_path, episode, compression):
    back = read_episode(write_episode(tmp_path / "c.mcap", episode, compression=compression))
    np.testing.assert_array_equal(back.depth_mm, episode.depth_mm)
    np.testing.assert_array_equal(back.joints, episode.joints)
    assert back.meta == episode.meta


def test_the_writer_encodes_the_bytes_of_the_published_definitions(tmp_path, episode):
    """Each message decodes, with mcap-ros2-support reading the file's own schemas, to what
    the episode holds (so the CDR fits MSGDEFS, not only our reader)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = write_episode(tmp_path / "d.mcap", episode, depth_encoding="32FC1")
    seen: dict[str, list] = {}
    with open(path, "rb") as fh:
        for _, channel, _, msg in make_reader(fh, decoder_factories=[DecoderFactory()]
                                              ).iter_decoded_messages():
            seen.setdefault(channel.topic, []).append(msg)
    poses = seen["/body/joints"]
    got = np.array([[(p.position.x, p.position.y, p.position.z) for p in m.poses]
                    for m in poses])
    np.testing.assert_array_equal(got, episode.joints)
    assert all((p.orientation.w, p.orientation.x) == (1.0, 0.0) for p in poses[0].poses)
    image = seen["/camera/depth/image_raw"][3]
    metres = np.frombuffer(bytes(image.data), "<f4").reshape(image.height, image.width)
    np.testing.assert_allclose(metres * 1000.0, episode.depth_mm[3], atol=1e-3)
    assert image.step == 4 * image.width and image.encoding == "32FC1"
    assert [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in poses] == \
        episode.stamps_ns.tolist()
    info = seen["/camera/depth/camera_info"][0]
    assert list(info.k) == episode.intrinsics.k_matrix() and info.width == image.width


def test_float_metres_encoding_reads_back_as_millimetres(tmp_path, episode):
    path = write_episode(tmp_path / "f.mcap", episode, depth_encoding="32FC1")
    np.testing.assert_array_equal(read_episode(path).depth_mm, episode.depth_mm)


def _truncate(src, dst, keep: float):
    data = src.read_bytes()
    dst.write_bytes(data[: int(len(data) * keep)])
    return dst


def test_truncated_file_is_refused_with_recoverable_count(bag, tmp_path):
    cut = _truncate(bag, tmp_path / "cut.mcap", 0.6)
    with pytest.raises(EpisodeError, match=r"truncated or corrupt MCAP .*\d+ frames could be "
                                           r"recovered; rerun with --salvage"):
        open_episode(cut)


def test_salvage_recovers_complete_chunks_and_counts_losses(bag, tmp_path, episode):
    cut = _truncate(bag, tmp_path / "cut.mcap", 0.6)
    reader = open_episode(cut, salvage=True)
    frames = list(reader.frames())
    assert 0 < len(frames) < len(episode)
    assert reader.frames_lost == len(episode) - len(frames)
    for f, t in zip(frames, range(len(frames)), strict=True):  # salvaged frames are exact
        np.testing.assert_array_equal(f.depth_mm, episode.depth_mm[t])


def test_flipped_byte_fails_the_crc(bag, tmp_path):
    data = bytearray(bag.read_bytes())
    data[len(data) // 2] ^= 0xFF
    bad = tmp_path / "flip.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(EpisodeError, match="corrupt"):
        list(open_episode(bad).frames())


def test_empty_file(tmp_path):
    (tmp_path / "e.mcap").write_bytes(b"")
    with pytest.raises(EpisodeError, match="empty file"):
        open_episode(tmp_path / "e.mcap")


def test_not_an_mcap(tmp_path):
    (tmp_path / "x.mcap").write_bytes(b"hello world, not a bag")
    with pytest.raises(EpisodeError, match="not an MCAP file"):
        open_episode(tmp_path / "x.mcap")


def test_bag_without_depth_topic(tmp_path):
    p = write_raw_bag(tmp_path / "b.mcap", topics=("/body/joints",))
    with pytest.raises(EpisodeError, match="lacks the /camera/depth/image_raw topic"):
        open_episode(p)


def test_bag_without_skeleton_topic(tmp_path):
    p = write_raw_bag(tmp_path / "b.mcap", topics=("/camera/depth/image_raw",
                                                   "/camera/depth/camera_info"))
    with pytest.raises(EpisodeError, match="lacks the /body/joints topic"):
        open_episode(p)


def test_wrong_encoding(tmp_path):
    p = write_raw_bag(tmp_path / "b.mcap", encoding="rgb8")
    with pytest.raises(EpisodeError, match="encoding 'rgb8' is not supported"):
        list(open_episode(p).frames())


def test_wrong_image_size(tmp_path):
    p = write_raw_bag(tmp_path / "b.mcap", width=640, height=480)
    with pytest.raises(EpisodeError, match="image is 640x480, expected 512x424"):
        list(open_episode(p).frames())


def test_missing_joints(tmp_path):
    p = write_raw_bag(tmp_path / "b.mcap", n_joints=20)
    with pytest.raises(EpisodeError, match="has 20 poses, expected 25"):
        list(open_episode(p).frames())


def test_timestamps_backwards(tmp_path):
    p = write_raw_bag(tmp_path / "b.mcap", stamps=[3_000_000_000, 3_033_000_000, 2_000_000_000])
    with pytest.raises(EpisodeError, match="timestamps on .* go backwards"):
        list(open_episode(p).frames())


def test_unreadable_format_version(tmp_path):
    meta = {"format_version": "9.0", "participant": "x1", "episode": "e1", "fps": "30"}
    p = write_raw_bag(tmp_path / "b.mcap", metadata=meta)
    with pytest.raises(EpisodeError, match="format version 9.0 is not readable"):
        open_episode(p)


def test_path_trick_in_ids_is_refused(tmp_path):
    meta = {"format_version": "1.0", "participant": "../etc", "episode": "e1", "fps": "30"}
    p = write_raw_bag(tmp_path / "b.mcap", metadata=meta)
    with pytest.raises(EpisodeError, match="invalid participant id"):
        open_episode(p)


def test_cli_reports_one_line_and_exit_2(tmp_path):
    (tmp_path / "e.mcap").write_bytes(b"")
    out = tmp_path / "hands"
    r = subprocess.run([sys.executable, "-m", "pipeline", "ingest", str(tmp_path / "e.mcap"),
                        "--out", str(out)], capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "empty file" in r.stderr
    assert not out.exists()


def test_message_that_does_not_decode_as_its_type(tmp_path):
    from mcap.writer import Writer

    from pipeline import rosmsg
    from pipeline.episode import FORMAT_VERSION, METADATA_NAME

    path = tmp_path / "garbage.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2", library="test")
        ids = {}
        for topic, type_name in (("/calibration/keypose", "std_msgs/msg/UInt8"),
                                 ("/body/joints", "geometry_msgs/msg/PoseArray")):
            sid = w.register_schema(type_name, "ros2msg", rosmsg.MSGDEFS[type_name].encode())
            ids[topic] = w.register_channel(topic, "cdr", sid)
        w.add_metadata(METADATA_NAME, {"format_version": FORMAT_VERSION, "participant": "x1",
                                       "episode": "e1", "fps": "30", "kind": "calibration"})
        w.add_message(ids["/body/joints"], log_time=1, publish_time=1, data=b"\x00\x01\x02")
        w.finish()
    with pytest.raises(EpisodeError, match="does not decode as geometry_msgs/msg/PoseArray"):
        list(open_episode(path, kind=None).frames())


def test_frames_stream_without_waiting_for_topics_the_file_lacks(tmp_path, episode):
    from dataclasses import replace

    unlabelled = replace(episode, labels=None)
    reader = open_episode(write_episode(tmp_path / "u.mcap", unlabelled))
    consumed = []
    inner = reader._decoded

    def counting():
        for item in inner():
            consumed.append(item[0])
            yield item

    reader._decoded = counting
    first = next(reader.frames())
    assert first.label == -1
    # the first frame comes out after a couple of messages, not after the whole episode
    assert len(consumed) < 2 * 3


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"label": 2}, r"/hand_state/label = 2 .*expected 0-1"),
    ({"keypose": 17}, r"/calibration/keypose = 17 .*expected 0-16"),
])
def test_labels_and_prompts_out_of_range_are_refused_on_read(tmp_path, kwargs, match):
    p = write_raw_bag(tmp_path / "b.mcap", **kwargs)
    with pytest.raises(EpisodeError, match=match):
        list(open_episode(p).frames())


def _broken(episode, what):
    import dataclasses

    n = len(episode)
    if what == "label":
        labels = episode.labels.copy()
        labels[3] = 2
        return dataclasses.replace(episode, labels=labels), r"labels value\(s\) \[2\]"
    if what == "prompt":
        return (dataclasses.replace(episode, keyposes=np.full(n, 17, np.int8)),
                r"keyposes value\(s\) \[17\]")
    if what == "stamps":
        stamps = episode.stamps_ns.copy()
        stamps[5] = stamps[4]
        return dataclasses.replace(episode, stamps_ns=stamps), "repeat at frame 5"
    if what == "joints":
        return dataclasses.replace(episode, joints=episode.joints[:, :20]), r"expected \(10, 25"
    if what == "depth":
        return (dataclasses.replace(episode, depth_mm=episode.depth_mm.astype(np.float32)),
                "depth_mm is float32")
    if what == "id":
        meta = dataclasses.replace(episode.meta, participant="../x")
        return dataclasses.replace(episode, meta=meta), "invalid participant id"
    if what == "kind":  # a hands episode without depth
        return dataclasses.replace(episode, depth_mm=None), "'hands' episode needs"
    raise AssertionError(what)


@pytest.mark.parametrize("what", ["label", "prompt", "stamps", "joints", "depth", "id", "kind"])
def test_the_writer_refuses_what_the_reader_refuses(tmp_path, episode, what):
    bad, match = _broken(episode, what)
    out = tmp_path / "syn01_e1.mcap"
    with pytest.raises(EpisodeError, match=match):
        write_episode(out, bad)
    assert not list(tmp_path.iterdir())  # nothing written, no temporary left
