"""Fixtures in the dataset and in the simulator: saved by ``synth``, read back, replayed as static boxes
that objects rest against, the camera sees and the gripper's sweep hits."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace

import numpy as np
import pytest

from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.errors import DatasetError
from edgegrasp.geometry.rotations import invert_transform
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.sim.world import SimWorld, WorldConfig, load_scene_spec
from edgegrasp.synth.appearance import AppearanceConfig
from edgegrasp.synth.fixtures import (
    FIXTURES_FILE,
    SceneFixtures,
    bin_walls,
    fixtures_from_dict,
    fixtures_to_dict,
    read_scene_fixtures,
    sample_fixtures,
    write_scene_fixtures,
)

pytest.importorskip("pybullet")

DOWN_ALONG_Y = np.stack([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]], axis=1)
"""A top-down grasp's axes (columns: approach = −z, closing = +y, height = +x): right-handed; on the
+x bin wall (thin in x, long in y) both fingers land inside the wall."""


def _scene(root) -> int:
    return GraspNetDataset(root).scene_ids("test_seen")[0]


def _random_look_with_bins() -> AppearanceConfig:
    cfg = AppearanceConfig(mode="random")
    return replace(cfg, fixtures=replace(cfg.fixtures, bin_probability=1.0, wall_probability=1.0))


def test_fixtures_round_trip_through_json():
    """Geometry, kinds and flat colours survive to_dict → JSON → from_dict exactly (looks are dropped)."""
    for seed in range(4):
        fx = sample_fixtures(np.random.default_rng(seed), _random_look_with_bins())
        assert fx.is_bin and len(fx.boxes) >= 5  # 4 bin walls and a wall at least
        back = fixtures_from_dict(json.loads(json.dumps(fixtures_to_dict(fx))))
        assert (back.is_bin, back.table_half_extent, back.floor_depth) == (
            fx.is_bin,
            fx.table_half_extent,
            fx.floor_depth,
        )
        assert [b.kind for b in back.boxes] == [b.kind for b in fx.boxes]
        for a, b in zip(fx.boxes, back.boxes):
            assert a.half_extents == b.half_extents and a.rgba == b.rgba and b.look is None
            np.testing.assert_array_equal(a.pose, b.pose)


def test_malformed_fixtures_are_named(tmp_path):
    walls = tuple(bin_walls(0.1, 0.1, 0.05, 0.01, (0, 0, 0, 1)))
    good = fixtures_to_dict(SceneFixtures(walls, True, 1.0, None))
    bad_pose = json.loads(json.dumps(good))
    bad_pose["boxes"][2]["pose"] = [[1, 0, 0], [0, 1, 0]]
    bad_size = json.loads(json.dumps(good))
    bad_size["boxes"][0]["half_extents"] = [0.1, -0.01, 0.02]
    for data, match in (
        (bad_pose, "box 2: pose"),
        (bad_size, "box 0: half_extents"),
        ({**good, "format": 99}, "format 99"),
        ({k: v for k, v in good.items() if k != "boxes"}, "boxes"),
    ):
        with pytest.raises(ValueError, match=match):
            fixtures_from_dict(data)
    (tmp_path / FIXTURES_FILE).write_text("{not json")
    with pytest.raises(DatasetError, match="unreadable"):
        read_scene_fixtures(tmp_path)
    assert read_scene_fixtures(tmp_path / "absent") is None  # a dataset made before fixtures were saved


def test_synth_saves_every_scene_s_fixtures(sim_dataset):
    """The plain tiny dataset: every scene folder holds its (empty) fixtures; the simulator reads them."""
    data = GraspNetDataset(sim_dataset)
    scenes = data.scenes_on_disk()
    assert scenes
    for scene_id in scenes:
        fx = read_scene_fixtures(data.layout.scene_dir(scene_id))
        assert fx is not None and fx.boxes == () and not fx.is_bin
    spec = load_scene_spec(data, _scene(sim_dataset))
    assert spec.fixtures is not None and spec.fixtures.boxes == ()


def _bin_around_objects(root, scene_id: int) -> tuple[SceneFixtures, float]:
    """Bin walls 3 cm outside the objects' footprint (world = table frame), written into the scene."""
    data = GraspNetDataset(root)
    spec = load_scene_spec(data, scene_id)
    xy = np.array([p[:3, 3][:2] for p in spec.poses.values()])
    half = float(np.abs(xy).max()) + 0.08
    height = 0.12
    fx = SceneFixtures(tuple(bin_walls(half, half, height, 0.02, (0.2, 0.3, 0.8, 1.0))), True, 1.0, None)
    write_scene_fixtures(data.layout.scene_dir(scene_id), fx)
    return fx, height


def test_saved_bin_is_replayed_seen_and_hit(sim_dataset, tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(sim_dataset, root)
    scene_id = _scene(root)
    fx, height = _bin_around_objects(root, scene_id)
    spec = load_scene_spec(GraspNetDataset(root), scene_id)
    assert spec.fixtures is not None and [b.kind for b in spec.fixtures.boxes] == ["bin_wall"] * 4
    with SimWorld(spec, WorldConfig(), tmp_path / "cache") as world:
        assert len(world.fixture_bodies) == 4
        assert set(world.object_ids) == set(spec.object_ids)  # the objects stay inside the bin
        obs = world.observe(np.random.default_rng(0))
        # the camera sees the first wall's top: its pixel reads the wall's depth, label 0 (background)
        wall = fx.boxes[0]
        top = wall.pose[:3, 3] + np.array([0.0, 0.0, wall.half_extents[2]])
        cam = invert_transform(obs.camera_pose) @ np.append(top, 1.0)
        k = obs.intrinsics
        u, v = int(round(k.fx * cam[0] / cam[2] + k.cx)), int(round(k.fy * cam[1] / cam[2] + k.cy))
        assert 0 <= v < obs.depth.shape[0] and 0 <= u < obs.depth.shape[1]
        patch = obs.depth[max(v - 2, 0) : v + 3, max(u - 2, 0) : u + 3]
        assert np.any(np.abs(patch[patch > 0] - cam[2]) < 0.02), "the wall top is not where the camera looks"
        assert obs.label[v, u] == 0
        # a top-down grasp straight onto the wall's top: the sweep names the fixture
        array = np.zeros((1, 17))
        array[0, :4] = (1.0, 0.04, 0.02, 0.02)
        array[0, 4:13] = DOWN_ALONG_Y.reshape(9)
        array[0, 13:16] = top - 0.005 * DOWN_ALONG_Y[:, 0]  # the centre 5 mm into the wall
        grasp = GraspSet.from_array(array).transformed(invert_transform(obs.camera_pose))
        assert not world.sweep_is_free(grasp)
        outcome, _ = world.execute(grasp)
        assert outcome.reason == "collided" and "fixture bin_wall 0" in outcome.detail
        # the same grasp 30 cm above the table, clear of everything: free
        array[0, 13:16] = (0.0, 0.0, height + 0.3)
        assert world.sweep_is_free(GraspSet.from_array(array).transformed(invert_transform(obs.camera_pose)))
