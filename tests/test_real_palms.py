"""Real depth of open palms from another sensor (RealSense SR305): cut through pipeline.hands
with K scaled by the focal length ratio, and read as open by the deployed quick models."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.classify.evaluation.realpalms import (
    REAL_DIR,
    SR305,
    nearest_blob_joint,
    read_real_palms,
    real_crop,
    score_real_palms,
)
from pipeline.hands import CropConfig
from pipeline.kinect import KINECT_V2

MODELS = Path(__file__).resolve().parents[1] / "dataset" / "derived" / "models"
needs_data = pytest.mark.skipif(not REAL_DIR.is_dir(), reason=f"{REAL_DIR} not present")


def test_the_data_folder_is_found_relative_to_the_repository():
    assert REAL_DIR == Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real" \
        / "lada-sr305-open-palms"


def test_nearest_blob_is_the_nearest_object():
    depth = np.full((480, 640), 1500, np.uint16)
    depth[100:160, 400:440] = 500  # a near object
    depth[300:420, 50:300] = 900
    j = nearest_blob_joint(depth, SR305)
    u, v = SR305.project(j)
    assert abs(u - 419.5) < 1 and abs(v - 129.5) < 1 and j[2] == pytest.approx(0.5)


@needs_data
def test_real_palms_are_cut_with_the_scaled_crop_constant():
    frames = read_real_palms()
    assert len(frames) == 19 and sum(f.has_hand for f in frames) == 18
    cfg = CropConfig()
    for f in frames:
        c = real_crop(f, cfg)
        assert c.valid and c.image.shape == (50, 50)
        # b = K f / (f_KinectV2 d): the same metric square as on the Kinect v2
        k = cfg.k * SR305.fx / KINECT_V2.fx
        assert c.side_px == pytest.approx(k / c.depth_m)
        if f.has_hand:
            assert 0.4 < c.depth_m < 0.7  # README: the hand about 0.45-0.55 m away
            assert 0.2 < c.image.mean() < 0.75  # a hand, not an empty or full square


@needs_data
@pytest.mark.parametrize("family", ["cnn", "lrcn"])
def test_deployed_models_read_the_real_open_palms_as_open(family):
    path = MODELS / f"{family}.safetensors"
    if not path.is_file():
        pytest.skip(f"{path} absent (make grid)")
    from pipeline.classify.model.modelfile import load_model

    res = score_real_palms(load_model(path), read_real_palms(), CropConfig())
    assert res["hand_frames"] == 18
    assert res["read_open"] >= 17, res["frames"]
