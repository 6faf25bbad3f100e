"""Grasps lifted clear of the table (``sim.gripper.depths_clear_of_table``, the oracle's rule, and the
episode's ``EpisodeConfig.table_margin``): the new depth by hand for a straight-down and a tilted grasp,
the grasps no depth can lift, the cloud check passing a lifted grasp that it refused before, bad margins,
old runs resuming without the setting."""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER
from edgegrasp.grasp.table_lift import LIFT_MIN_DEPTH
from edgegrasp.sim.episode import EpisodeConfig, choose_grasp, lifted_clear_of_table
from edgegrasp.sim.gripper import SimGripperConfig, depths_clear_of_table
from helpers.clouds import ObservedCloud
from helpers.sim_settings import check_old_run_resumes

CAMERA_HEIGHT = 0.5
"""The test camera looks straight down from this height above the table, m."""
LOOKING_DOWN = np.diag([1.0, -1.0, -1.0, 1.0])
LOOKING_DOWN[2, 3] = CAMERA_HEIGHT
"""Camera → world: camera z (the view direction) is world −z, camera y is world −y."""
OPEN_MARGIN = SimGripperConfig().open_margin  # 1 cm: the fingers open this much wider than the grasp
F, L, W = GRASPNET_GRIPPER.finger_width, GRASPNET_GRIPPER.finger_length, GRASPNET_GRIPPER.max_width


def _grasp(height: float, depth: float, tilt_deg: float = 0.0, width: float = 0.05) -> GraspSet:
    """One grasp whose centre lies ``height`` m above the table under the camera; approach straight down
    (camera +z), closing along camera x, height axis along camera y (horizontal), the approach then tilted
    by ``tilt_deg`` towards the closing axis (a turn about the height axis, which stays horizontal)."""
    a = np.radians(tilt_deg)
    approach = np.array([np.sin(a), 0.0, np.cos(a)])
    closing = np.array([np.cos(a), 0.0, -np.sin(a)])
    rotation = np.stack([approach, closing, np.cross(approach, closing)], axis=1)
    t = np.array([[0.0, 0.0, CAMERA_HEIGHT - height]])
    return GraspSet(np.array([0.9]), np.array([width]), np.array([0.02]), np.array([depth]), rotation[None],
                    t, np.array([-1], np.int64))


def test_a_straight_down_grasp_is_lifted_to_the_clearance_by_hand():
    # centre 1 cm up, tips 2 cm further: 1 cm into the table; 3 mm clearance → tips at 3 mm, depth 7 mm
    config = SimGripperConfig()
    got = depths_clear_of_table(_grasp(0.01, 0.02), LOOKING_DOWN, config, 0.003)
    np.testing.assert_allclose(got, [0.007], atol=1e-12)
    # already 5 mm clear: unchanged
    assert depths_clear_of_table(_grasp(0.025, 0.02), LOOKING_DOWN, config, 0.003)[0] == 0.02


def test_a_tilted_grasp_is_lifted_by_its_lowest_finger_corner():
    # tilted 30°: the lower finger's outer tip corner lies (q + F) sin 30° below the tip centre, with the
    # half opening q = (w + open margin) / 2; the tips rise cos 30° per metre less depth
    tilt, centre, clearance = 30.0, 0.05, 0.003
    q = (0.05 + OPEN_MARGIN) / 2
    drop = (q + F) * np.sin(np.radians(tilt))
    expected = (centre - drop - clearance) / np.cos(np.radians(tilt))
    got = depths_clear_of_table(_grasp(centre, 0.04, tilt), LOOKING_DOWN, SimGripperConfig(), clearance)
    np.testing.assert_allclose(got, [expected], atol=1e-12)
    assert expected < 0.04  # it did need the lift: 0.05 − 0.04 cos 30° − drop < 3 mm


def test_no_depth_lifts_a_horizontal_grasp():
    # approach horizontal (tilt 90°, cos = 6e-17: down by a hair), its lower finger 4 cm below a centre
    # 2 cm up: a depth far below any real one; pointing up (tilt 120°): −inf
    got = depths_clear_of_table(_grasp(0.02, 0.02, 90.0), LOOKING_DOWN, SimGripperConfig(), 0.003)
    assert got[0] < -1.0
    up = depths_clear_of_table(_grasp(0.02, 0.02, 120.0), LOOKING_DOWN, SimGripperConfig(), 0.003)
    assert up[0] == -np.inf


def test_the_episode_lifts_only_where_the_new_depth_is_deep_enough():
    grasps = GraspSet.concatenate([_grasp(0.01, 0.02), _grasp(0.004, 0.02), _grasp(0.05, 0.02),
                                   _grasp(0.02, 0.02, 120.0)])
    lifted = lifted_clear_of_table(grasps, LOOKING_DOWN, 0.003, GRASPNET_GRIPPER, OPEN_MARGIN)
    # 0.007 by hand; 1 mm (below LIFT_MIN_DEPTH) is left as it was; the one already clear is unchanged;
    # one approaching from below (−inf) as well
    assert 0.001 < LIFT_MIN_DEPTH < 0.007
    np.testing.assert_allclose(lifted.depths, [0.007, 0.02, 0.02, 0.02], atol=1e-12)
    np.testing.assert_array_equal(lifted.translations, grasps.translations)  # the centre stays
    np.testing.assert_array_equal(lifted.rotations, grasps.rotations)


def _table_under_camera() -> ObservedCloud:
    """Table points (world z = 0) on a 5 mm grid, 12 cm around the point under the camera, camera frame."""
    xs = np.arange(-0.06, 0.0601, 0.005)
    x, y = np.meshgrid(xs, xs)
    world = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    camera = (world - LOOKING_DOWN[:3, 3]) @ LOOKING_DOWN[:3, :3]  # R^T (p - t), row-wise
    return ObservedCloud(camera, LOOKING_DOWN)


def test_the_cloud_check_passes_the_lifted_grasp_it_refused():
    cloud, grasp = _table_under_camera(), _grasp(0.01, 0.02)  # fingertips 1 cm into the table
    refused = choose_grasp(grasp, cloud, EpisodeConfig(), gripper=GRASPNET_GRIPPER, open_margin=OPEN_MARGIN)
    assert not refused.collision_free and refused.grasp.depths[0] == 0.02  # the fallback, as it was
    config = EpisodeConfig(table_margin=0.006)
    lifted = choose_grasp(grasp, cloud, config, gripper=GRASPNET_GRIPPER, open_margin=OPEN_MARGIN)
    assert lifted.collision_free
    np.testing.assert_allclose(lifted.grasp.depths, [0.004], atol=1e-12)  # tips 6 mm above the table


@pytest.mark.parametrize("bad", [-0.001, float("nan"), 0.5])
def test_a_bad_table_margin_is_named(bad):
    with pytest.raises(InputError, match="table_margin"):
        EpisodeConfig(table_margin=bad)


@pytest.mark.parametrize(("field", "value"), [("table_margin", 0.006), ("lift_turn_within_deg", 20.0),
                                              ("exact_candidates", 500)])
def test_a_run_recorded_before_the_setting_resumes_and_another_value_is_refused(tmp_path, field, value):
    check_old_run_resumes(tmp_path, (field,), **{field: value})


def test_a_tilted_grasp_on_a_flat_object_is_turned_straight_down_and_lifted():
    # centre 12 mm up (a domino's top), tilted 15°: the lower finger corner, (q + F) sin 15° ≈ 9 mm below
    # the tips, leaves no depth ≥ LIFT_MIN_DEPTH; turned straight down, the tips may stop 6 mm up: 6 mm
    tilted = _grasp(0.012, 0.02, 15.0)
    as_is = lifted_clear_of_table(tilted, LOOKING_DOWN, 0.006, GRASPNET_GRIPPER, OPEN_MARGIN)
    assert as_is.depths[0] == 0.02 and np.array_equal(as_is.rotations, tilted.rotations)
    args = (LOOKING_DOWN, 0.006, GRASPNET_GRIPPER, OPEN_MARGIN)
    turned = lifted_clear_of_table(tilted, *args, turn_within_deg=20)
    np.testing.assert_allclose(turned.depths, [0.006], atol=1e-12)
    np.testing.assert_allclose(turned.rotations[0][:, 0], [0.0, 0.0, 1.0], atol=1e-12)  # straight down
    np.testing.assert_allclose(turned.rotations[0][:, 1], [1.0, 0.0, 0.0], atol=1e-12)  # closing kept level
    np.testing.assert_array_equal(turned.translations, tilted.translations)
    # beyond the angle: left as it is
    far = lifted_clear_of_table(tilted, *args, turn_within_deg=10)
    assert far.depths[0] == 0.02
    with pytest.raises(InputError, match="lift_turn_within_deg"):
        EpisodeConfig(table_margin=0.006, lift_turn_within_deg=-5.0)


def test_rules_recommended_sets_the_chosen_rules_and_an_explicit_flag_wins():
    from edgegrasp.cli.main import build_parser
    from edgegrasp.cli.simgrasp import episode_config
    from edgegrasp.grasp.stability import STABILITY_FEATURES
    from edgegrasp.sim.episode import RECOMMENDED_RULES, load_stability_model

    parser = build_parser(("simgrasp",))
    base = ["simgrasp", "--dataset", "/d", "--out", "/o"]
    assert episode_config(parser.parse_args(base)) == EpisodeConfig()  # GSNet's choice: every rule off
    chosen = episode_config(parser.parse_args([*base, "--rules", "recommended"]))
    assert {k: getattr(chosen, k) for k in RECOMMENDED_RULES} == RECOMMENDED_RULES
    assert (chosen.table_margin, chosen.lift_turn_within_deg, chosen.max_approach_deg) == (0.006, 20.0, 20.0)
    assert (chosen.centre_max_shift, chosen.centre_across_view_deg) == (0.02, 20.0)
    mine = episode_config(parser.parse_args([*base, "--rules", "recommended", "--max-approach-deg", "30"]))
    assert mine.max_approach_deg == 30.0 and mine.collision_clearance == 0.005
    # the shipped stability model: installed, loadable, today's features; 'none' turns it off
    assert load_stability_model(chosen.stability_model).features == STABILITY_FEATURES
    off = episode_config(parser.parse_args([*base, "--rules", "recommended", "--stability-model", "none"]))
    assert off.stability_model is None and off.centre_max_shift == 0.02
    assert episode_config(parser.parse_args([*base, "--stability-model", "NONE"])) == EpisodeConfig()


def test_any_rule_can_be_turned_off_under_recommended_and_an_explicit_zero_stays_zero():
    from edgegrasp.cli.main import build_parser
    from edgegrasp.cli.simgrasp import episode_config

    parser = build_parser(("simgrasp",))
    base = ["simgrasp", "--dataset", "/d", "--out", "/o", "--rules", "recommended"]
    no_lift = episode_config(parser.parse_args([*base, "--lift-above-table", "none"]))
    assert no_lift.table_margin is None and no_lift.centre_max_shift == 0.02
    assert no_lift.max_approach_deg == 20.0
    no_centre = episode_config(parser.parse_args([*base, "--centre-between-fingers", "OFF"]))
    assert no_centre.centre_max_shift is None and no_centre.table_margin == 0.006
    # a length rule's 'none' is 0, and an explicit 0 is no longer replaced by the recommended value
    for text in ("none", "0"):
        argv = [*base, "--collision-clearance", text, "--occlusion-depth", text]
        bare = episode_config(parser.parse_args(argv))
        assert (bare.collision_clearance, bare.occlusion_depth) == (0.0, 0.0)
    with pytest.raises(SystemExit):  # argparse names the option and the bad value
        parser.parse_args([*base, "--max-approach-deg", "steep"])


def test_the_oracle_s_label_grasps_are_not_lifted_again():
    """The oracle fits its label grasps to the table itself (``fits_table``): the episode's table lift is
    left out of its choice; a model's choice keeps it."""
    from edgegrasp.sim.episode import RECOMMENDED_RULES, choice_config
    from edgegrasp.sim.predictors import ModelPredictor, OraclePredictor, RandomPredictor

    rules = EpisodeConfig(table_margin=RECOMMENDED_RULES["table_margin"], lift_turn_within_deg=20.0,
                          max_approach_deg=20.0)
    oracle = choice_config(OraclePredictor(dataset=None), rules)
    assert oracle.table_margin is None and oracle.lift_turn_within_deg is None
    assert oracle.max_approach_deg == 20.0  # every other rule stays
    assert choice_config(ModelPredictor(predictor=None), rules) == rules
    assert choice_config(RandomPredictor(), rules) == rules
