"""The task scene: geometry of the paper's objects, the layout's consistency, bad scene files."""

from __future__ import annotations

import json

import numpy as np
import pytest
from _fixtures_simulate import run_cli, scene_and_clamp

from pipeline.robot.keyposes import default_robot_keyposes
from pipeline.simulate.scene import (
    DEFAULT_SCENE,
    Region,
    load_scene,
    regions_overlap,
    scene_from_dict,
)
from study.errors import UserError


def _doc() -> dict:
    return json.loads(DEFAULT_SCENE.read_text())


def test_default_scene_matches_the_paper_and_the_robot_keyposes():
    scene, ws, _ = scene_and_clamp()
    pf = scene.platform
    assert (pf.bottom_diameter, pf.top_diameter, pf.height, scene.cube_size) == \
        (0.10, 0.075, 0.12, 0.05)  # paper §7.2
    low = default_robot_keyposes()[:8]
    assert np.allclose(scene.workspace_xy, low[:, :2])  # the lower keypose ring
    assert scene.cube_z == pytest.approx(low[0, 2])  # a cube on the table: on the lower layer
    pts = np.array(list(scene.targets().values()))
    assert ws.contains(pts).all()
    for r in scene.regions.values():
        assert scene.inside_workspace(r.outline()).all()
    names = list(scene.regions)
    assert not any(regions_overlap(scene.regions[a], scene.regions[b])
                   for i, a in enumerate(names) for b in names[i + 1:])


def test_region_overlap_rules():
    a = Region("A", (0.0, 0.0), "square", 0.07)
    assert regions_overlap(a, Region("B", (0.069, 0.0), "square", 0.07))
    assert not regions_overlap(a, Region("B", (0.0705, 0.0), "square", 0.07))
    assert regions_overlap(a, Region("D", (0.08, 0.0), "circle", 0.1))
    assert not regions_overlap(a, Region("D", (0.0855, 0.0), "circle", 0.1))
    c = Region("C", (0.0, 0.0), "circle", 0.1)
    assert regions_overlap(c, Region("D", (0.099, 0.0), "circle", 0.1))


def test_overlapping_regions_are_refused():
    _, ws, _ = scene_and_clamp()
    d = _doc()
    d["regions"]["B"]["center"] = list(np.add(d["regions"]["A"]["center"], [0.03, 0.0]))
    with pytest.raises(UserError, match="regions A and B overlap"):
        scene_from_dict(d, ws)


def test_unreachable_target_is_refused():
    _, ws, _ = scene_and_clamp()
    d = _doc()
    d["home"] = [0.5, 0.0, 0.15]  # beyond the keypose workspace
    with pytest.raises(UserError, match="unreachable target 'home'"):
        scene_from_dict(d, ws)
    d = _doc()
    d["table_z"] = -0.2  # cubes on the table below what the gripper reaches
    with pytest.raises(UserError, match="unreachable target 'cube in A'"):
        scene_from_dict(d, ws)


def test_region_outside_the_workspace_is_refused():
    _, ws, _ = scene_and_clamp()
    d = _doc()
    d["regions"]["C"]["center"] = [0.14, 0.09]  # near the robot base, past the inner edge
    with pytest.raises(UserError, match="region C leaves the workspace area"):
        scene_from_dict(d, ws)


@pytest.mark.parametrize("change, message", [
    ({"format": "other"}, "not a task-scene file"),
    ({"version": 9}, "version 9"),
    ({"cube_size": -1}, "'cube_size' = -1"),
    ({"regions": {"A": {}}}, "expected exactly A, B, C, D"),
])
def test_malformed_scene_files(change, message):
    _, ws, _ = scene_and_clamp()
    d = {**_doc(), **change}
    with pytest.raises(UserError, match=message):
        scene_from_dict(d, ws)


def test_cli_refuses_a_bad_scene_with_one_line(tmp_path):
    d = _doc()
    d["regions"]["B"]["center"] = d["regions"]["A"]["center"]
    bad = tmp_path / "scene.json"
    bad.write_text(json.dumps(d))
    r = run_cli("simulate", "scene", str(bad))
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "overlap" in r.stderr
    missing = run_cli("simulate", "scene", str(tmp_path / "none.json"))
    assert missing.returncode == 2 and "no such scene file" in missing.stderr


def test_load_scene_default_is_valid():
    scene = load_scene(workspace=scene_and_clamp()[1])
    assert sorted(scene.regions) == ["A", "B", "C", "D"]
    assert scene.regions["D"].shape == "circle"
