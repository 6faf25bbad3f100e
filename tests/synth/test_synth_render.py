"""Rendering: cameras on the cap, back-projected depth on the posed meshes, labels, depth noise."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from edgegrasp.geometry.camera import depth_to_points
from edgegrasp.labels.raycast import MeshRayCaster
from edgegrasp.synth.depth_noise import DepthNoiseConfig, add_depth_noise, stereo_shadow
from edgegrasp.synth.objects import clean_mesh, random_urdf_source
from edgegrasp.synth.render import (
    GRASPNET_REALSENSE,
    CameraCapConfig,
    SceneRenderer,
    look_at,
    sample_camera_poses,
)
from edgegrasp.synth.scene import drop_and_settle, physics_object_for
from edgegrasp.synth.sdf import surface_distance

MAX_MEDIAN_DEPTH_ERROR_M = 0.0005
"""Acceptance: back-projected (noise-free) depth lies on the posed meshes to a median of 0.5 mm."""


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("render")
    cleans, objects = {}, []
    for obj_id, index in enumerate([0, 1, 6]):
        clean = clean_mesh(random_urdf_source(index))
        visual = tmp / f"{obj_id}.obj"
        clean.mesh.export(visual)
        cleans[obj_id] = clean
        objects.append(physics_object_for(clean, obj_id, visual, tmp))
    settled = drop_and_settle(objects, seed=1)
    posed = {i: cleans[i].mesh.copy().apply_transform(p) for i, p in zip(settled.object_ids, settled.poses)}
    return objects, settled, posed


def test_objects_settle_on_the_table(scene):
    _, settled, posed = scene
    assert settled.object_ids == [0, 1, 2]
    for mesh in posed.values():
        assert -0.001 < mesh.bounds[0, 2] < 0.002  # resting on z = 0 (collision margin gap < 2 mm)


def test_camera_poses_look_at_the_table_from_the_cap():
    cfg = CameraCapConfig()
    poses = sample_camera_poses(16, np.random.default_rng(0), cfg)
    for pose in poses:
        np.testing.assert_allclose(pose[:3, :3].T @ pose[:3, :3], np.eye(3), atol=1e-9)
        assert np.linalg.det(pose[:3, :3]) == pytest.approx(1.0)
        eye, forward = pose[:3, 3], pose[:3, 2]
        dist = -eye[2] / forward[2]  # where the optical axis meets the table
        hit = eye + dist * forward
        assert np.hypot(*hit[:2]) <= cfg.target_jitter * np.sqrt(2) + 1e-9
        assert cfg.radius[0] - 1e-9 <= dist <= cfg.radius[1] + 1e-9
        elevation = np.degrees(np.arcsin(-forward[2]))
        assert cfg.elevation_deg[0] - 1e-6 <= elevation <= cfg.elevation_deg[1] + 1e-6


def test_look_at_uses_opencv_axes():
    pose = look_at(np.array([0.0, -0.5, 0.5]), np.zeros(3))
    np.testing.assert_allclose(pose[:3, 2], [0, 1 / np.sqrt(2), -1 / np.sqrt(2)])  # z forward
    np.testing.assert_allclose(pose[:3, 0], [1, 0, 0])  # x right
    assert pose[2, 1] < 0  # image "down" points down towards the table


@pytest.mark.parametrize("size", [(640, 360), (1280, 720)])
def test_back_projected_depth_lies_on_the_posed_meshes(scene, size):
    objects, settled, posed = scene
    intrinsics = GRASPNET_REALSENSE.scaled(*size)
    camera = sample_camera_poses(1, np.random.default_rng(5))[0]
    with SceneRenderer(objects, settled.poses) as renderer:
        view = renderer.render(camera, intrinsics)
    assert view.rgb.shape == (size[1], size[0], 3) and view.rgb.dtype == np.uint8
    labels_present = set(np.unique(view.label)) - {0}
    assert labels_present <= {i + 1 for i in settled.object_ids} and labels_present
    errors = []
    for obj_id, mesh in posed.items():
        mask = (view.label == obj_id + 1) & (view.depth > 0)
        pts_cam = depth_to_points(view.depth, intrinsics)[mask].astype(np.float64)
        pts = pts_cam @ camera[:3, :3].T + camera[:3, 3]  # table frame
        dist = surface_distance(mesh, pts[:: max(1, len(pts) // 2000)])
        errors.append(dist)
    errors = np.concatenate(errors)
    assert np.median(errors) < MAX_MEDIAN_DEPTH_ERROR_M
    assert np.percentile(errors, 90) < 2 * MAX_MEDIAN_DEPTH_ERROR_M
    # the table: background pixels back-project onto z = 0
    table = (view.label == 0) & (view.depth > 0)
    z = (
        depth_to_points(view.depth, intrinsics)[table].astype(np.float64) @ camera[:3, :3].T + camera[:3, 3]
    )[:, 2]
    assert np.median(np.abs(z)) < MAX_MEDIAN_DEPTH_ERROR_M


def test_depth_rays_agree_with_embree(scene):
    """Pixel-centre rays cast through the posed meshes give the rendered depth (the row fix is right)."""
    objects, settled, posed = scene
    intrinsics = GRASPNET_REALSENSE.scaled(640, 360)
    camera = sample_camera_poses(1, np.random.default_rng(9))[0]
    with SceneRenderer(objects, settled.poses) as renderer:
        view = renderer.render(camera, intrinsics)
    v, u = np.nonzero(view.label > 0)
    rays = np.stack(
        [(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy, np.ones(len(u))], 1
    )
    dirs = rays @ camera[:3, :3].T
    norm = np.linalg.norm(dirs, axis=1)
    hits = MeshRayCaster(trimesh.util.concatenate(list(posed.values()))).first_hits(
        np.repeat(camera[None, :3, 3], len(u), 0), dirs / norm[:, None]
    )
    ok = hits.hit
    assert ok.mean() > 0.95
    err = np.abs(hits.t[ok] / norm[ok] - view.depth[v[ok], u[ok]])
    assert np.median(err) < 1e-5  # TinyRenderer with the one-row fix is exact to about a micrometre


def test_stereo_shadow_falls_left_of_a_near_object():
    depth = np.full((4, 200), 1.0)
    depth[:, 100:120] = 0.5  # a near bar
    shadow = stereo_shadow(depth, fx=600.0, baseline=0.05)
    # the far surface just left of the bar is hidden from the right imager: disparity gap 600*0.05*(2-1)=30 px
    assert shadow[:, 70:100].all() and not shadow[:, :69].any() and not shadow[:, 100:].any()


def test_depth_noise_statistics():
    intr = GRASPNET_REALSENSE.scaled(640, 360)
    flat = np.full((360, 640), 0.6, np.float32)
    cfg = DepthNoiseConfig()
    noisy = add_depth_noise(flat, intr, np.random.default_rng(0), cfg)
    valid = noisy > 0
    assert 0.95 < valid.mean() < 1.0  # only speckle holes on a flat wall
    sigma_expected = cfg.disparity_sigma * 0.6**2 / (cfg.ir_focal * 0.5 * cfg.baseline)
    assert np.std(noisy[valid] - 0.6) == pytest.approx(
        np.sqrt(sigma_expected**2 + cfg.quantum**2 / 12), rel=0.3
    )
    np.testing.assert_allclose(np.round(noisy[valid] / cfg.quantum) * cfg.quantum, noisy[valid], atol=1e-6)
    off = add_depth_noise(flat, intr, np.random.default_rng(0), DepthNoiseConfig(enabled=False))
    np.testing.assert_array_equal(off, flat)
    again = add_depth_noise(flat, intr, np.random.default_rng(0), cfg)
    np.testing.assert_array_equal(noisy, again)  # seeded
