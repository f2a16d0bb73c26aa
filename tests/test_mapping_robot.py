"""VP6242 kinematics (URDF + ikpy), gripper-down IK, workspace and projection."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from pipeline.robot import default_robot, default_robot_keyposes
from pipeline.robot.kinematics import URDF_PATH
from pipeline.robot.workspace import RobotWorkspace, default_workspace
from study.errors import UserError

# DESIGN.md: origin z (or x for joint4), axis, limits
DESIGN = {"joint1": ((0, 0, 0.155), "0 0 1", (-2.792526803, 2.792526803)),
          "joint2": ((0, 0, 0.125), "0 1 0", (-2.094395102, 2.094395102)),
          "joint3": ((0, 0, 0.210), "0 1 0", (0.331612558, 2.792526803)),
          "joint4": ((-0.075, 0, 0), "0 0 1", (-2.792526803, 2.792526803)),
          "joint5": ((0, 0, 0.210), "0 1 0", (-2.094395102, 2.094395102)),
          "joint6": ((0, 0, 0.07), "0 0 1", (-6.283185307, 6.283185307))}


def test_urdf_holds_the_design_numbers_and_the_tool_offset():
    root = ET.parse(URDF_PATH).getroot()
    joints = {j.get("name"): j for j in root.iter("joint")}
    for name, (xyz, axis, (lo, hi)) in DESIGN.items():
        j = joints[name]
        np.testing.assert_allclose([float(v) for v in j.find("origin").get("xyz").split()], xyz)
        assert j.find("origin").get("rpy") == "0 0 0"
        assert j.find("axis").get("xyz") == axis
        assert (float(j.find("limit").get("lower")), float(j.find("limit").get("upper"))) \
            == (lo, hi)
    tool = joints["gripper_2f85"].find("origin").get("xyz")
    assert tool == "0 0 0.150"
    robot = default_robot()
    np.testing.assert_allclose(robot.limits, [v[2] for v in DESIGN.values()])
    # zero pose: everything stacked up the z axis, joint 4 offset along -x
    np.testing.assert_allclose(robot.fk(np.zeros(6))[:3, 3], [-0.075, 0, 0.92], atol=1e-12)


def test_fk_ik_round_trip_gripper_down():
    robot = default_robot()
    rng = np.random.default_rng(0)
    P = robot.sample_down_workspace(300, rng)
    Q, ok = robot.down_ik(P)
    assert ok.all()
    for q, p in zip(Q[:60], P[:60], strict=True):
        T = robot.fk(q)
        np.testing.assert_allclose(T[:3, 3], p, atol=1e-9)
        np.testing.assert_allclose(T[:3, 2], [0, 0, -1], atol=1e-9)  # tool axis down
    assert robot.within_limits(Q).all()


def test_ikpy_inverse_kinematics_round_trip():
    robot = default_robot()
    rng = np.random.default_rng(1)
    for p in robot.sample_down_workspace(5, rng):
        q = robot.ik(p)
        assert q is not None
        np.testing.assert_allclose(robot.fk(q)[:3, 3], p, atol=1e-4)


def test_all_author_robot_keyposes_are_reachable_gripper_down():
    robot = default_robot()
    Y = default_robot_keyposes()
    Q, ok = robot.down_ik(Y)
    assert ok.all()
    np.testing.assert_allclose(robot.fk_positions(Q), Y, atol=1e-9)
    for y in Y[[0, 4, 9, 13]]:  # ikpy agrees (the inner ring is nearest the elbow limit)
        assert robot.ik(y) is not None


def test_out_of_reach_points_are_unreachable():
    robot = default_robot()
    far = np.array([[1.0, 0, 0.2], [0.0, 0.0, 1.2], [0.05, 0, -0.6]])
    assert not robot.reachable_down(far).any()


def test_workspace_contains_its_inside_and_projection_lands_on_the_boundary():
    W = default_workspace()
    Y = default_robot_keyposes()
    centre = np.array([[0.25, 0.0, 0.15], [0.2, 0.05, 0.05]])
    assert W.contains(centre).all()
    rng = np.random.default_rng(2)
    P = Y.mean(0) + rng.normal(0, 0.15, (300, 3))
    Q, moved = W.project(P)
    inside = W.contains(P)
    np.testing.assert_array_equal(moved, ~inside)
    np.testing.assert_array_equal(Q[inside], P[inside])
    assert W.contains(Q).all()
    # nearest to within about a grid step: no interior grid node is much closer
    d_grid = np.linalg.norm(P[moved][:, None] - W.grid_points[None, ::7], axis=2).min(1)
    d_proj = np.linalg.norm(Q[moved] - P[moved], axis=1)
    assert np.all(d_proj <= d_grid + 2 * W.spacing)
    # and it is on the boundary: a small step further out leaves the workspace
    step = Q[moved] + 1e-3 * (P[moved] - Q[moved]) / d_proj[:, None]
    assert not W.contains(step).any()


def test_loft_workspace_is_almost_entirely_reachable_and_inside_the_hull():
    W = default_workspace()
    H = RobotWorkspace(default_robot_keyposes(), "hull")
    assert H.contains(W.grid_points).mean() > 0.999
    assert 0.9 * H.volume_m3 < W.volume_m3 < H.volume_m3


def test_workspace_bad_layouts_are_user_errors():
    Y = default_robot_keyposes()
    with pytest.raises(UserError, match="unknown workspace shape"):
        RobotWorkspace(Y, "sphere")
    bad = Y.copy()
    bad[[1, 3]] = bad[[3, 1]]
    with pytest.raises(UserError, match="crosses itself"):
        RobotWorkspace(bad, "loft")
    tilted = Y.copy()
    tilted[2, 2] = 0.05
    with pytest.raises(UserError, match="not at one height"):
        RobotWorkspace(tilted, "loft")
