"""dex-net's jaw contact search on an SDF grid, on an analytic box SDF."""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.data.sdf_file import SdfGrid
from edgegrasp.eval.force_closure import ContactFinder, grasp_friction
from edgegrasp.eval.sdf_contacts import SURFACE_BAND_VOXELS, SdfField, _zero_crossings, sdf_line_contacts
from helpers.eval_primitives import box_mesh

HALF = np.array([0.025, 0.04, 0.05])  # the 5 x 8 x 10 cm box
VOXEL = 0.001


def box_sdf(noise: float = 1e-5, seed: int = 0) -> SdfGrid:
    """Exact signed distance of the box on a grid with 10 voxels of padding (+ optional noise)."""
    axes = [np.arange(-h - 0.01, h + 0.01 + VOXEL / 2, VOXEL) for h in HALF]
    p = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    q = np.abs(p) - HALF
    values = np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)
    values = values + np.random.default_rng(seed).normal(0.0, noise, values.shape)
    return SdfGrid(values, np.array([a[0] for a in axes]), VOXEL)


def test_zero_crossings_hand_made():
    h = np.array([0.5])
    # y = (t - 0.5)(t + 2) sampled at 0, 0.5, 1: a root at t = 0.5
    f = lambda t: (t - 0.5) * (t + 2.0)  # noqa: E731
    np.testing.assert_allclose(_zero_crossings(f(np.array([0.0])), f(h), f(2 * h), h), [0.5])
    # a graze: y = (t - 0.8)^2 + 0.1 has no real root; the vertex 0.8 is within one grid unit
    g = lambda t: (t - 0.8) ** 2 + 0.1  # noqa: E731
    np.testing.assert_allclose(_zero_crossings(g(np.array([0.0])), g(h), g(2 * h), h), [0.8])
    # exactly linear values: dex-net finds no crossing (its quadratic term is 0)
    assert np.isnan(_zero_crossings(np.array([1.0]), np.array([0.5]), np.array([0.0]), h))[0]
    # a root beyond the ±1 grid-unit window
    k = lambda t: (t - 3.0) * (t + 5.0)  # noqa: E731
    assert np.isnan(_zero_crossings(k(np.array([0.0])), k(h), k(2 * h), h))[0]


def test_head_on_contacts_land_on_the_faces():
    field = SdfField(box_sdf())
    starts = np.array([[-0.06, 0.0, 0.0], [0.06, 0.01, 0.02]])
    dirs = np.array([[1.0, 0, 0], [-1.0, 0, 0]])
    found, pts = sdf_line_contacts(field, starts, dirs, np.array([0.06, 0.06]))
    assert found.all()
    np.testing.assert_allclose(pts[:, 0], [-0.025, 0.025], atol=0.2 * VOXEL)


def test_a_graze_within_the_band_is_a_contact_a_miss_is_not():
    field = SdfField(box_sdf())
    band = SURFACE_BAND_VOXELS * VOXEL
    # along y, just outside the +x face: 0.4 voxel away (inside the band) and 2 voxels away (outside)
    starts = np.array([[0.025 + 0.4 * VOXEL, -0.07, 0.0], [0.025 + 2 * VOXEL, -0.07, 0.0]])
    dirs = np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
    found, pts = sdf_line_contacts(field, starts, dirs, np.array([0.07, 0.07]))
    np.testing.assert_array_equal(found, [True, False])
    assert abs(abs(field.signed(pts[:1])[0]) - 0.4 * VOXEL) < band


def test_exactly_linear_sdf_gives_no_contact():
    """dex-net's flat-SDF quirk: a face crossed along a grid axis with an exactly linear SDF has no
    quadratic term, so no contact; the 10 µm noise that real and synthetic SDFs carry restores it."""
    start, direction, reach = np.array([[-0.06, 0.0, 0.0]]), np.array([[1.0, 0, 0]]), np.array([0.06])
    found, _ = sdf_line_contacts(SdfField(box_sdf(noise=0.0)), start, direction, reach)
    assert not found[0]
    found, _ = sdf_line_contacts(SdfField(box_sdf(noise=1e-5)), start, direction, reach)
    assert found[0]


@pytest.mark.parametrize("method", ["probe", "face"])
def test_contact_finder_with_an_sdf(method):
    finder = ContactFinder(box_mesh(), method, sdf=box_sdf())
    centres = np.array([[0.0, 0.01, 0.02], [0.0, 0.0, 0.0]])
    axes = np.array([[1.0, 0, 0], [0, 1.0, 0]])
    mu = grasp_friction(finder, centres, axes, np.array([0.07, 0.1]))
    np.testing.assert_array_equal(mu, [0.2, 0.2])
    assert finder.voxel == pytest.approx(VOXEL)
