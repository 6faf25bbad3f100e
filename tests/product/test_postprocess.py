"""postprocess_grasps on hand-made grasps: collision filter, NMS, top-k, order; PredictorConfig checks."""

from __future__ import annotations

import json

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.geometry.camera import CameraIntrinsics
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.predict.config import PredictorConfig
from edgegrasp.predict.inputs import check_intrinsics
from edgegrasp.predict.postprocess import postprocess_grasps

WIDTH_M, DEPTH_M, HEIGHT_M = 0.05, 0.02, 0.02


def grasps_at(centres, scores) -> GraspSet:
    """Top-down grasps (approach +z, camera frame) at the given centres."""
    n = len(scores)
    down = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]).T  # columns: approach z, closing x
    return GraspSet(scores=np.asarray(scores, float), widths=np.full(n, WIDTH_M),
                    heights=np.full(n, HEIGHT_M), depths=np.full(n, DEPTH_M),
                    rotations=np.repeat(down[None], n, axis=0),
                    translations=np.asarray(centres, float), object_ids=np.full(n, -1.0))


def test_nms_keeps_the_best_of_close_grasps_and_sorts():
    g = grasps_at([[0, 0, 0.5], [0.01, 0, 0.5], [0.2, 0, 0.5]], [0.5, 0.9, 0.7])
    out = postprocess_grasps(g, np.zeros((0, 3)), PredictorConfig(collision_thresh=None))
    np.testing.assert_allclose(out.scores, [0.9, 0.7])  # 0.5 lies 1 cm from 0.9 with the same rotation
    np.testing.assert_allclose(out.translations[:, 0], [0.01, 0.2])


def test_top_k_and_no_nms():
    g = grasps_at([[0, 0, 0.5], [0.01, 0, 0.5], [0.2, 0, 0.5]], [0.5, 0.9, 0.7])
    out = postprocess_grasps(g, np.zeros((0, 3)), PredictorConfig(collision_thresh=None, nms=False, top_k=2))
    np.testing.assert_allclose(out.scores, [0.9, 0.7])
    every = PredictorConfig(collision_thresh=None, top_k=None)
    assert len(postprocess_grasps(g, np.zeros((0, 3)), every)) == 2


def test_collision_filter_drops_a_grasp_whose_finger_is_inside_the_scene():
    g = grasps_at([[0, 0, 0.5], [0.3, 0, 0.5]], [0.9, 0.8])
    # a 2 cm cube of points (5 mm spacing) where the first grasp's +x finger is (x ≈ 0.025–0.035 m)
    axis = np.arange(-0.01, 0.0101, 0.005)
    cube = np.stack(np.meshgrid(axis + 0.03, axis, axis + 0.5), -1).reshape(-1, 3)
    out = postprocess_grasps(g, cube, PredictorConfig())
    np.testing.assert_allclose(out.scores, [0.8])
    off = postprocess_grasps(g, cube, PredictorConfig(collision_thresh=None))
    assert len(off) == 2


def small_cube(centre, half=0.005, step=0.0025) -> np.ndarray:
    axis = np.arange(-half, half + 1e-9, step)
    return np.stack(np.meshgrid(*(axis + c for c in centre)), -1).reshape(-1, 3)


def test_filter_clearance_counts_points_just_outside_the_fingers():
    from edgegrasp.grasp.gripper import GRASPNET_GRIPPER

    g = grasps_at([[0, 0, 0.5]], [0.9])
    outside = WIDTH_M / 2 + GRASPNET_GRIPPER.finger_width + 0.004  # 4 mm beyond the +x finger's outer face
    wall = small_cube([outside + 0.005, 0.0, 0.5])  # a 1 cm block whose near face is 4 mm off the finger
    assert len(postprocess_grasps(g, wall, PredictorConfig())) == 1
    assert len(postprocess_grasps(g, wall, PredictorConfig(collision_clearance=0.01))) == 0
    with pytest.raises(InputError, match="collision_clearance"):
        PredictorConfig(collision_clearance=-0.001)


def test_config_rejects_bad_values():
    with pytest.raises(InputError, match="top_k"):
        PredictorConfig(top_k=-1)
    with pytest.raises(InputError, match="collision_thresh"):
        PredictorConfig(collision_thresh=-0.1)
    with pytest.raises(InputError, match="nms_translation_thresh"):
        PredictorConfig(nms_translation_thresh=0.0)


def test_principal_point_check_by_hand():
    k = CameraIntrinsics(100.0, 100.0, 49.5, 29.5, 100, 60)
    check_intrinsics(k, (60, 100), tolerance=0.25)  # centred: fine
    off = CameraIntrinsics(100.0, 100.0, 49.5 + 26.0, 29.5, 100, 60)  # 26 px = 0.26 of the width off
    with pytest.raises(InputError, match="principal point"):
        check_intrinsics(off, (60, 100), tolerance=0.25)
    check_intrinsics(off, (60, 100), tolerance=None)


def test_top_level_names():
    import edgegrasp
    import edgegrasp.predict
    import edgegrasp.predict.config as config_module
    import edgegrasp.predict.predictor as predictor_module

    assert edgegrasp.GraspPredictor is predictor_module.GraspPredictor
    assert edgegrasp.PredictorConfig is config_module.PredictorConfig
    assert edgegrasp.predict.GraspPredictor is predictor_module.GraspPredictor
    assert edgegrasp.predict.PredictorConfig is config_module.PredictorConfig
    for name in edgegrasp.predict.__all__:  # every re-exported name resolves in the module it names
        assert getattr(edgegrasp.predict, name).__module__.startswith("edgegrasp.predict.")
    with pytest.raises(AttributeError):
        edgegrasp.NoSuchThing  # noqa: B018


def test_a_dump_recorded_before_a_setting_compares_with_its_old_value():
    from edgegrasp.predict.config import SETTINGS_ADDED, grasp_settings
    from edgegrasp.predict.dump import provenance_differences

    now = {"predictor": json.loads(json.dumps(grasp_settings(PredictorConfig()), default=str))}
    older = {"predictor": {k: v for k, v in now["predictor"].items() if k not in SETTINGS_ADDED}}
    assert set(SETTINGS_ADDED) <= set(now["predictor"]) and len(older["predictor"]) < len(now["predictor"])
    # seeds on the target: a record made before it spread them over the workspace, but a dump has no
    # target, so it is not compared
    assert SETTINGS_ADDED["seeds_on_target"] is False and now["predictor"]["seeds_on_target"] is True
    assert provenance_differences(older, now) == []
    changed = {"predictor": {**now["predictor"], "collision_clearance": 0.005}}
    assert provenance_differences(older, changed) == ["collision_clearance: 0.0 → 0.005"]


def test_lift_above_plane_keeps_every_lifted_grasp_clear_of_the_table(model_under_test):
    """``PredictorConfig.lift_above_plane``: on a hand-made frame (a table at 0.60 m, a 1 cm slab on it),
    every grasp returned either clears the fitted table plane by the margin or kept its decoded depth;
    the setting is recorded with the dump settings."""
    from edgegrasp.grasp.table_lift import lowest_box_height
    from edgegrasp.predict.config import grasp_settings

    k = CameraIntrinsics(fx=300.0, fy=300.0, cx=159.5, cy=119.5, width=320, height=240)
    depth = np.full((240, 320), 600, np.uint16)
    depth[100:140, 130:190] = 590  # a domino-like slab, 1 cm high, 8 × 13 cm at 0.6 m
    rgb = np.full((240, 320, 3), 120, np.uint8)
    rgb[100:140, 130:190] = (200, 40, 30)
    margin = 0.006
    plain = model_under_test.predictor(collision_thresh=None)
    lifted = model_under_test.predictor(collision_thresh=None, lift_above_plane=margin)
    assert grasp_settings(lifted.config)["lift_above_plane"] == margin
    before, after = plain.predict(rgb, depth, k), lifted.predict(rgb, depth, k)
    assert len(before) == len(after) > 0  # no filter: the same grasps, some with a shallower depth
    table = (np.array([0.0, 0.0, -1.0]), 0.6)  # height above the table = 0.6 − z (camera frame)
    moved = after.depths != before.depths
    heights = lowest_box_height(after[moved], *table, lifted.config.gripper)
    np.testing.assert_allclose(heights, margin, atol=2e-4)  # the fitted plane: within 0.2 mm of the true one
    assert (after.depths[moved] < before.depths[moved]).all()
    np.testing.assert_array_equal(after.translations, before.translations)


def test_nms_and_target_seed_options_reach_the_predictor_config():
    """``--nms-translation`` / ``--nms-rotation-deg`` / ``--no-target-seeds``; not given, the config is the
    default one exactly (GraspNet's 3 cm and 30°, no degree round trip)."""
    import math

    from edgegrasp.cli.main import build_parser
    from edgegrasp.cli.predictor_args import predictor_config

    parser = build_parser(("predict",))
    base = ["predict", "--out", "/o"]
    assert predictor_config(parser.parse_args(base)) == PredictorConfig()
    argv = [*base, "--nms-translation", "0.015", "--nms-rotation-deg", "15", "--no-target-seeds"]
    finer = predictor_config(parser.parse_args(argv))
    assert finer.nms_translation_thresh == 0.015 and finer.nms_rotation_thresh == pytest.approx(math.pi / 12)
    assert finer.seeds_on_target is False
    with pytest.raises(InputError, match="nms_translation_thresh"):
        predictor_config(parser.parse_args([*base, "--nms-translation", "0"]))
