"""The episode's cloud check with the executed opening and a safety clearance (EpisodeConfig
``check_executed_opening``, ``collision_clearance``, ``collision_voxel_size``, ``collision_fallback``): the
boxes by hand, points just outside the predicted fingers, the grasp taken when all collide, old runs
resuming without the settings."""

from __future__ import annotations

import json

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER
from edgegrasp.sim.episode import EpisodeConfig, checked_widths, choose_grasp
from edgegrasp.sim.runner import SETTINGS_FILE, _check_settings
from helpers.clouds import ObservedCloud
from helpers.sim_settings import check_old_run_resumes

OPEN_MARGIN = 0.01
"""The simulated gripper's default extra opening, m (``SimGripperConfig.open_margin``)."""


def _two_grasps() -> GraspSet:
    """Grasp 0 at the origin (identity rotation: approach x, closing y, height z), width 5 cm, depth 2 cm;
    grasp 1 (lower score) half a metre away from everything."""
    t = np.array([[0.0, 0.0, 0.0], [0.5, 0.5, 0.5]])
    return GraspSet(np.array([0.9, 0.5]), np.full(2, 0.05), np.full(2, 0.02), np.full(2, 0.02),
                    np.tile(np.eye(3), (2, 1, 1)), t, np.full(2, -1, np.int64))


def test_checked_widths_by_hand():
    g = _two_grasps()
    assert checked_widths(g, EpisodeConfig(), GRASPNET_GRIPPER, OPEN_MARGIN) is g  # GSNet's check
    cfg = EpisodeConfig(check_executed_opening=True)
    checked = checked_widths(g, cfg, GRASPNET_GRIPPER, OPEN_MARGIN)
    np.testing.assert_allclose(checked.widths, [0.06, 0.06])
    np.testing.assert_allclose(checked.translations, g.translations)  # the grasp does not move
    np.testing.assert_allclose(checked.depths, g.depths)
    wide = GraspSet.from_array(np.concatenate([g.to_array()[:, :1], np.full((2, 1), 0.097),
                                               g.to_array()[:, 2:]], axis=1))
    np.testing.assert_allclose(checked_widths(wide, cfg, GRASPNET_GRIPPER, OPEN_MARGIN).widths, 0.1)  # capped


# two points 3 mm outside grasp 0's predicted finger (|y| = w/2 + F + 3 mm = 0.038), in two voxels
# along it (x ∈ (d − L, d) = (−0.04, 0.02)): 2 of the gripper's ~108 voxels, over GSNet's 1 %
NEAR_FINGER = np.array([[0.0, 0.038, 0.0], [-0.02, 0.038, 0.0]])


@pytest.mark.parametrize(
    ("config", "chosen"),
    [
        (EpisodeConfig(), 0.9),  # GSNet's check: the point lies outside the fingers
        (EpisodeConfig(collision_voxel_size=0.005), 0.9),
        (EpisodeConfig(check_executed_opening=True), 0.5),  # opened to 6 cm: finger y ∈ (0.030, 0.040)
        (EpisodeConfig(collision_clearance=0.005), 0.5),  # points counted up to y = 0.040
        (EpisodeConfig(collision_clearance=0.002), 0.9),  # y < 0.037: still clear
    ],
)
def test_a_point_just_outside_the_fingers(config, chosen):
    cloud = ObservedCloud(NEAR_FINGER)
    choice = choose_grasp(_two_grasps(), cloud, config, gripper=GRASPNET_GRIPPER, open_margin=OPEN_MARGIN)
    assert choice.grasp.scores[0] == chosen and choice.collision_free


def test_when_every_candidate_collides_the_fallback_decides():
    # inside grasp 0's finger (y ∈ (0.025, 0.035)): 4 voxels along it; inside grasp 1's: 2
    finger0 = np.array([[x, 0.03, 0.0] for x in (-0.035, -0.02, -0.005, 0.01)])
    finger1 = np.array([[0.5 + x, 0.53, 0.5] for x in (-0.02, 0.01)])
    cloud = ObservedCloud(np.concatenate([finger0, finger1]))
    grasps = _two_grasps()
    first = choose_grasp(grasps, cloud, EpisodeConfig(), gripper=GRASPNET_GRIPPER)
    least = choose_grasp(grasps, cloud, EpisodeConfig(collision_fallback="least_occupied"),
                         gripper=GRASPNET_GRIPPER)
    assert (first.grasp.scores[0], first.collision_free) == (0.9, False)  # the best-scoring one
    assert (least.grasp.scores[0], least.collision_free) == (0.5, False)  # the one with fewer points
    with pytest.raises(InputError, match="collision_fallback"):
        EpisodeConfig(collision_fallback="random")


def test_bad_clearance_and_voxel_are_named():
    for bad in (-0.001, 5.0, float("nan")):
        with pytest.raises(InputError, match="collision_clearance"):
            EpisodeConfig(collision_clearance=bad)
    for bad in (0.0, 10.0):
        with pytest.raises(InputError, match="collision_voxel_size"):
            EpisodeConfig(collision_voxel_size=bad)


def test_a_run_recorded_before_the_settings_resumes_and_another_value_is_refused(tmp_path):
    new = ("check_executed_opening", "collision_clearance", "collision_voxel_size", "collision_fallback",
           "occlusion_depth", "max_contact_angle_deg", "vertical_within_deg")
    check_old_run_resumes(tmp_path, new, collision_clearance=0.005)


def test_the_space_behind_observed_points_counts_with_an_occlusion_depth():
    # grasp 0 half a metre in front of the camera; two points 3 % nearer the camera than two points of
    # its +y finger (so 1.5 cm in front of it along their rays, outside its slab): free as observed;
    # with 2 cm of occluded space behind them, the shell's 15 mm layer lies in the finger
    g = _two_grasps()
    g = GraspSet(g.scores, g.widths, g.heights, g.depths, g.rotations, g.translations + [0.0, 0.0, 0.5],
                 g.object_ids)
    finger = np.array([[-0.02, 0.03, 0.5], [0.01, 0.03, 0.5]])
    cloud = ObservedCloud(0.97 * finger)
    assert choose_grasp(g, cloud, EpisodeConfig(), gripper=GRASPNET_GRIPPER).grasp.scores[0] == 0.9
    hidden = EpisodeConfig(occlusion_depth=0.02)
    assert choose_grasp(g, cloud, hidden, gripper=GRASPNET_GRIPPER).grasp.scores[0] == 0.5
    # the same points on the table (world z = 0): the table hides nothing the gripper can reach
    on_table = np.eye(4)
    on_table[2, 3] = -0.97 * 0.5
    table = ObservedCloud(0.97 * finger, on_table)
    assert choose_grasp(g, table, hidden, gripper=GRASPNET_GRIPPER).grasp.scores[0] == 0.9
    with pytest.raises(InputError, match="occlusion_depth"):
        EpisodeConfig(occlusion_depth=-0.01)


def test_the_model_s_settings_are_compared_on_resume(tmp_path, caplog):
    """A run records its predictor's settings: another decode is refused; a record from before a setting
    existed resumes with its old value; a record from before settings were recorded resumes, logged."""
    from edgegrasp.predict.config import SETTINGS_ADDED, PredictorConfig, grasp_settings
    from edgegrasp.sim.runner import PREDICTOR_SETTINGS_KEY

    def record(**config):
        settings = grasp_settings(PredictorConfig(**config))
        return json.loads(json.dumps({"predictor": {"name": "model", PREDICTOR_SETTINGS_KEY: settings},
                                      "seed": 0}, default=str))

    now = record()
    older = json.loads(json.dumps(now))
    for name in SETTINGS_ADDED:
        del older["predictor"][PREDICTOR_SETTINGS_KEY][name]
    (tmp_path / SETTINGS_FILE).write_text(json.dumps(older))
    _check_settings(tmp_path, now)  # resumes: the added settings had their old values
    # seeds on the target (added with another value than before) matter to ordered grasping only
    ordered, older_ordered = ({**r, "order": "random"} for r in (now, older))
    (tmp_path / SETTINGS_FILE).write_text(json.dumps(older_ordered))
    with pytest.raises(InputError, match="other settings \\(predictor\\)"):
        _check_settings(tmp_path, ordered)
    (tmp_path / SETTINGS_FILE).write_text(json.dumps(older))
    with pytest.raises(InputError, match="other settings \\(predictor\\)"):
        _check_settings(tmp_path, record(depth_preference=0.3))
    with pytest.raises(InputError, match="other settings \\(predictor\\)"):
        _check_settings(tmp_path, record(collision_clearance=0.005))
    oldest = {"predictor": {"name": "model"}, "seed": 0}
    (tmp_path / SETTINGS_FILE).write_text(json.dumps(oldest))
    with caplog.at_level("WARNING", logger="edgegrasp.sim.runner"):
        _check_settings(tmp_path, record(depth_preference=0.3))
    assert "before simgrasp recorded the predictor's settings" in caplog.text


def test_the_oracle_s_exact_check_examines_exact_candidates():
    # 80 grasps in score order; the exact sweep passes only the 61st: beyond the default 50 the episode
    # falls back to the cloud check (an empty cloud here: the best one), with 100 it finds it
    n = 80
    scores = np.linspace(1.0, 0.2, n)
    grasps = GraspSet(scores, np.full(n, 0.05), np.full(n, 0.02), np.full(n, 0.02),
                      np.tile(np.eye(3), (n, 1, 1)), np.tile([0.0, 0.0, 0.5], (n, 1)),
                      np.full(n, -1, np.int64))
    cloud = ObservedCloud(np.zeros((0, 3)))

    def exact(g):
        return bool(g.scores[0] == scores[60])

    default = choose_grasp(grasps, cloud, EpisodeConfig(), exact_check=exact, gripper=GRASPNET_GRIPPER)
    assert default.grasp.scores[0] == scores[0] and not default.collision_free
    deeper = choose_grasp(grasps, cloud, EpisodeConfig(exact_candidates=100), exact_check=exact,
                          gripper=GRASPNET_GRIPPER)
    assert deeper.grasp.scores[0] == scores[60] and deeper.collision_free
    with pytest.raises(InputError, match="exact_candidates"):
        EpisodeConfig(exact_candidates=0)
