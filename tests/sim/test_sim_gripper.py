"""The simulated gripper: its geometry follows graspnetAPI's convention (x approach, y closing, z height;
fingertips at t + depth·x), checked on hand-computed cases, and one grasp's outcomes on a box."""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.sim.gripper import (
    SimGrasp,
    SimGripper,
    SimGripperConfig,
    gripper_corners,
    open_half_width,
    tip_pose,
)

pybullet = pytest.importorskip("pybullet")

# top-down grasp: approach x = world −z, closing y = world +x, height z = x × y = world −y
TOP_DOWN = np.stack([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]], axis=1)
BOX_HALF = (0.02, 0.02, 0.03)
"""A 4 × 4 × 6 cm box standing on the table, centre at (0, 0, 0.03)."""


def test_top_down_rotation_is_proper():
    assert np.allclose(TOP_DOWN.T @ TOP_DOWN, np.eye(3)) and np.isclose(np.linalg.det(TOP_DOWN), 1.0)
    assert np.allclose(np.cross(TOP_DOWN[:, 0], TOP_DOWN[:, 1]), TOP_DOWN[:, 2])


def test_tip_pose_moves_along_the_approach_column():
    pose = tip_pose(TOP_DOWN, [0.1, 0.2, 0.3], 0.02)
    assert np.allclose(pose[:3, :3], TOP_DOWN)
    assert np.allclose(pose[:3, 3], [0.1, 0.2, 0.28])  # 2 cm down the approach (world −z)


def test_corners_hand_computed_identity():
    cfg = SimGripperConfig()
    corners = gripper_corners(np.eye(3)[None], np.zeros((1, 3)), np.array([0.04]), np.array([0.02]), cfg)[0]
    q = (0.04 + cfg.open_margin) / 2  # 0.025
    plus, minus, palm = corners[:8], corners[8:16], corners[16:]
    assert np.allclose(sorted(set(plus[:, 0].round(6))), [-0.04, 0.02])  # x ∈ (d − L, d), L = 6 cm
    assert np.allclose(sorted(set(plus[:, 1].round(6))), [q, q + 0.01])
    assert np.allclose(sorted(set(minus[:, 1].round(6))), [-q - 0.01, -q])
    assert np.allclose(sorted(set(plus[:, 2].round(6))), [-0.01, 0.01])  # height 2 cm
    assert np.allclose(sorted(set(palm[:, 0].round(6))), [-0.05, -0.04])  # palm F = 1 cm behind
    assert np.allclose(sorted(set(palm[:, 1].round(6))), [-0.06, 0.06])  # max_width/2 + F


def test_corners_follow_rotation_columns():
    cfg = SimGripperConfig()
    t = np.array([[0.0, 0.0, 0.05]])
    corners = gripper_corners(TOP_DOWN[None], t, np.array([0.04]), np.array([0.02]), cfg)[0]
    # fingertips 2 cm below the centre (approach = −z), fingers apart along world x
    assert np.isclose(corners[:16, 2].min(), 0.03)
    assert np.isclose(corners[:8, 0].min(), 0.025) and np.isclose(corners[8:16, 0].max(), -0.025)


def test_open_half_width_is_capped():
    cfg = SimGripperConfig()
    assert open_half_width(0.04, cfg) == pytest.approx(0.025)
    assert open_half_width(0.2, cfg) == pytest.approx(cfg.spec.max_width / 2)


def test_bad_config():
    with pytest.raises(InputError, match="grip_force"):
        SimGripperConfig(grip_force=0.0)
    with pytest.raises(InputError, match="success_lift_fraction"):
        SimGripperConfig(success_lift_fraction=1.5)


@pytest.fixture()
def world():
    from edgegrasp.synth.scene import add_table, connect

    client = connect()
    client.setGravity(0, 0, -9.81)
    client.setTimeStep(1 / 240)
    table = add_table(client)
    shape = client.createCollisionShape(pybullet.GEOM_BOX, halfExtents=list(BOX_HALF))
    box = client.createMultiBody(baseMass=0.1, baseCollisionShapeIndex=shape, basePosition=[0, 0, 0.03])
    client.changeDynamics(box, -1, lateralFriction=0.8)
    for _ in range(60):
        client.stepSimulation()
    gripper = SimGripper(client)
    yield client, table, box, gripper
    gripper.close()
    client.disconnect()


def test_pybullet_fingers_sit_where_the_convention_says(world):
    client, _, _, gripper = world
    cfg = gripper.config
    grasp_t, width, depth = np.array([0.0, 0.0, 0.5]), 0.04, 0.02
    gripper.set_pose(tip_pose(TOP_DOWN, grasp_t, depth), open_half_width(width, cfg))
    expected = gripper_corners(TOP_DOWN[None], grasp_t[None], np.array([width]), np.array([depth]), cfg)[0]
    for link, part in ((0, expected[:8]), (1, expected[8:16]), (-1, expected[16:])):
        lo, hi = (np.array(v) for v in client.getAABB(gripper.body, link))
        assert np.allclose(lo, part.min(axis=0), atol=2e-3), link
        assert np.allclose(hi, part.max(axis=0), atol=2e-3), link


def test_grasp_a_box(world):
    _, table, box, gripper = world
    outcome = gripper.execute(SimGrasp(TOP_DOWN, np.array([0.0, 0.0, 0.05]), 0.04, 0.02), {7: box}, table)
    assert outcome.success and outcome.held_ids == (7,), outcome


def test_lifting_the_wrong_object_is_missed(world):
    _, table, box, gripper = world
    outcome = gripper.execute(
        SimGrasp(TOP_DOWN, np.array([0.0, 0.0, 0.05]), 0.04, 0.02), {7: box}, table, target=3
    )
    assert outcome.reason == "missed" and outcome.held_ids == (7,)


def test_grasp_beside_the_box_is_empty(world):
    _, table, box, gripper = world
    outcome = gripper.execute(SimGrasp(TOP_DOWN, np.array([0.1, 0.0, 0.05]), 0.04, 0.02), {7: box}, table)
    assert outcome.reason == "empty"


def test_too_narrow_a_grasp_collides(world):
    _, table, box, gripper = world
    outcome = gripper.execute(SimGrasp(TOP_DOWN, np.array([0.0, 0.0, 0.05]), 0.02, 0.02), {7: box}, table)
    assert outcome.reason == "collided" and "object 7" in outcome.detail


def test_grasp_starting_inside_the_table_collides(world):
    _, table, box, gripper = world
    bottom_up = np.stack([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], axis=1)  # approach +z
    outcome = gripper.execute(SimGrasp(bottom_up, np.array([0.2, 0.0, 0.01]), 0.04, 0.02), {7: box}, table)
    assert outcome.reason == "collided" and "pre-grasp pose is inside the table" in outcome.detail


def test_weak_grip_slips(world):
    client, table, box, _ = world
    weak = SimGripper(client, SimGripperConfig(grip_force=0.05))
    outcome = weak.execute(SimGrasp(TOP_DOWN, np.array([0.0, 0.0, 0.05]), 0.04, 0.02), {7: box}, table)
    weak.close()
    assert outcome.reason in ("slipped", "empty"), outcome


def test_graspset_round_trip_keeps_the_convention():
    """A grasp built with the GraspSet's columns reaches the sim with the same axes."""
    array = np.zeros((1, 17))
    array[0, 1], array[0, 3] = 0.04, 0.02
    array[0, 4:13] = TOP_DOWN.reshape(9)  # row-major
    gs = GraspSet.from_array(array)
    assert np.allclose(gs.rotations[0][:, 0], [0, 0, -1])  # column 0 = approach
