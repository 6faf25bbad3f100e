"""grasp_views (graspnetAPI generate_views) and views_to_rotation (batch_viewpoint_params_to_matrix)."""

from __future__ import annotations

import os
import subprocess

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.geometry.views import GOLDEN_PHI, grasp_views, views_to_rotation

N_VIEWS = 300


def test_grasp_views_count_and_unit_norm():
    views = grasp_views(N_VIEWS)
    assert views.shape == (N_VIEWS, 3)
    np.testing.assert_allclose(np.linalg.norm(views, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(grasp_views(10, radius=2.5), axis=1), 2.5, atol=1e-12)


def test_grasp_views_closed_form():
    # z_i = (2i+1)/N - 1, x_i = sqrt(1 - z_i^2) cos(2 pi i phi), y_i = sqrt(1 - z_i^2) sin(2 pi i phi)
    i = np.arange(N_VIEWS)
    z = (2 * i + 1) / N_VIEWS - 1
    r_xy, angle = np.sqrt(1 - z**2), 2 * np.pi * i * GOLDEN_PHI
    expected = np.stack([r_xy * np.cos(angle), r_xy * np.sin(angle), z], axis=1)
    np.testing.assert_allclose(grasp_views(N_VIEWS), expected, atol=1e-12)
    assert GOLDEN_PHI == pytest.approx(0.6180339887498949)


def test_grasp_views_hand_computed():
    views = grasp_views(N_VIEWS)
    # view 0: z = 1/300 - 1 = -299/300; |xy| = sqrt(1 - (299/300)^2) = sqrt(599)/300; angle 0 -> y = 0
    np.testing.assert_allclose(views[0], [np.sqrt(599) / 300, 0.0, -299 / 300], atol=1e-12)
    np.testing.assert_allclose(views[0], [0.0815815883, 0.0, -0.9966666667], atol=1e-9)
    # view 150: z = 301/300 - 1 = 1/300; |xy| = sqrt(89999)/300;
    # angle = 2 pi 150 phi = 300 phi pi = 185.4101966... pi = 184 pi + 1.4101966 pi,
    # i.e. (300 phi - 184) pi = 4.4302634 rad modulo 2 pi
    # (third quadrant: both x and y negative).
    reduced = (300 * GOLDEN_PHI - 184) * np.pi
    r_xy = np.sqrt(89999) / 300
    expected = [r_xy * np.cos(reduced), r_xy * np.sin(reduced), 1 / 300]
    np.testing.assert_allclose(views[150], expected, atol=1e-10)
    np.testing.assert_allclose(views[150], [-0.2783963178, -0.9604605037, 0.0033333333], atol=1e-9)


def test_grasp_views_rejects_non_positive_count():
    with pytest.raises(InputError, match="n must be positive"):
        grasp_views(0)


def test_views_to_rotation_hand_computed():
    # approach +x, angle 0: x = (1,0,0), y = (-a_y, a_x, 0) = (0,1,0), z = x × y = (0,0,1) -> identity
    np.testing.assert_allclose(views_to_rotation(np.array([1.0, 0, 0]), 0.0), np.eye(3), atol=1e-15)
    # approach (0,0,1) is vertical: (-a_y, a_x, 0) = 0, so y = (0,1,0); z = (0,0,1) × (0,1,0) = (-1,0,0)
    r = views_to_rotation(np.array([0.0, 0, 1]), 0.0)
    np.testing.assert_allclose(r, [[0, 0, -1], [0, 1, 0], [1, 0, 0]], atol=1e-15)
    np.testing.assert_allclose(r[:, 1], [0, 1, 0])
    # approach (0,1,0), angle pi/2: view frame x = (0,1,0), y = (-1,0,0), z = x × y = (0,0,1);
    # Rx(pi/2) columns (1,0,0), (0,0,1), (0,-1,0) -> R columns x, z, -y = (0,1,0), (0,0,1), (1,0,0)
    r = views_to_rotation(np.array([0.0, 1, 0]), np.pi / 2)
    np.testing.assert_allclose(r, [[0, 0, 1], [1, 0, 0], [0, 1, 0]], atol=1e-15)


def test_views_to_rotation_scale_invariant():
    a = np.array([0.3, -0.2, 0.9])
    np.testing.assert_allclose(views_to_rotation(a, 0.4), views_to_rotation(7.0 * a, 0.4), atol=1e-14)


def test_views_to_rotation_random_orthonormal():
    rng = np.random.default_rng(0)
    approach = rng.normal(size=(500, 3))
    angle = rng.uniform(-np.pi, np.pi, size=500)
    r = views_to_rotation(approach, angle)
    assert r.shape == (500, 3, 3)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", r, r), np.tile(np.eye(3), (500, 1, 1)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)
    unit = approach / np.linalg.norm(approach, axis=1, keepdims=True)
    np.testing.assert_allclose(r[:, :, 0], unit, atol=1e-12)
    # angle 0 gives a horizontal closing axis (z component 0)
    np.testing.assert_allclose(views_to_rotation(approach, 0.0)[:, 2, 1], 0.0, atol=1e-12)


def test_views_to_rotation_broadcasting():
    views = grasp_views(7)
    angles = np.arange(4) * np.pi / 12
    r = views_to_rotation(-views[:, None, :], angles[None, :])  # (7, 1, 3) with (1, 4)
    assert r.shape == (7, 4, 3, 3)
    for v in range(7):
        for a in range(4):
            np.testing.assert_allclose(r[v, a], views_to_rotation(-views[v], angles[a]), atol=1e-14)
    assert views_to_rotation(-views, 0.3).shape == (7, 3, 3)


def test_views_to_rotation_errors():
    with pytest.raises(InputError, match="shape"):
        views_to_rotation(np.zeros((4, 2)), 0.0)
    with pytest.raises(InputError, match="zero length"):
        views_to_rotation(np.zeros(3), 0.0)


ORACLE_SCRIPT = """
import sys
import numpy as np
from graspnetAPI.utils.rotation import batch_viewpoint_params_to_matrix
from graspnetAPI.utils.utils import generate_views
views = generate_views(300)
angles = np.tile(np.arange(12) * np.pi / 12, 300)
rotations = batch_viewpoint_params_to_matrix(-np.repeat(views, 12, 0), angles)
np.savez(sys.argv[1], views=views, rotations=rotations)
"""


@pytest.mark.oracle
def test_matches_graspnetapi(tmp_path):
    python = os.environ.get("EDGEGRASP_ORACLE_PYTHON")
    if not python:
        pytest.skip("EDGEGRASP_ORACLE_PYTHON is not set (graspnetAPI side environment)")
    out = tmp_path / "oracle.npz"
    subprocess.run([python, "-c", ORACLE_SCRIPT, str(out)], check=True, capture_output=True, timeout=300)
    oracle = np.load(out)
    views = grasp_views(N_VIEWS)
    # graspnetAPI computes in float32 (np.arange(N, dtype=float32)); its angle 2 pi i phi reaches ~1161 rad,
    # so its views differ from the float64 formula by up to ~5e-5
    np.testing.assert_allclose(views, oracle["views"], atol=1e-4)
    angles = np.tile(np.arange(12) * np.pi / 12, N_VIEWS)
    rotations = views_to_rotation(-np.repeat(views, 12, axis=0), angles)
    np.testing.assert_allclose(rotations, oracle["rotations"], atol=1e-4)
