"""Force closure from ray-cast contacts: hand-computed angles, box faces, offset cylinder lines."""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.eval.force_closure import (
    NO_FRICTION,
    ContactFinder,
    Contacts,
    friction_angles,
    grasp_friction,
    min_friction_coefficient,
)
from edgegrasp.eval.protocol import FRICTION_COEFFICIENTS
from helpers.eval_primitives import CYL_RADIUS, box_mesh, cylinder_mesh

BINS = (*FRICTION_COEFFICIENTS, NO_FRICTION)


def bin_index(mu: float) -> int:
    return BINS.index(mu)


def analytic_bin(offset: float) -> float:
    """Smallest μ of the list ≥ tan(asin(d / r)): the exact answer for a line offset d from the axis."""
    need = np.tan(np.arcsin(offset / CYL_RADIUS))
    return next((m for m in FRICTION_COEFFICIENTS if need <= m), NO_FRICTION)


@pytest.fixture(scope="module")
def cylinder():
    return cylinder_mesh()


def test_min_friction_coefficient_hand_computed():
    # the cone edge as min_friction_coefficient computes it (arctan of the whole array): a scalar np.arctan
    # may take another SIMD or libm path and differ by an ulp on some CPUs, and the edge case is exact
    cone = np.arctan(np.asarray(FRICTION_COEFFICIENTS, dtype=np.float64))
    a02, a12 = np.arctan(0.2), cone[FRICTION_COEFFICIENTS.index(1.2)]
    angles = np.array([0.0, a02 - 1e-9, a02 + 1e-6, a12, a12 + 1e-6, np.inf])
    np.testing.assert_array_equal(min_friction_coefficient(angles), [0.2, 0.2, 0.4, 1.2, -1.0, -1.0])


def test_friction_angles_take_the_worse_contact_and_ignore_normal_sign():
    line = np.array([1.0, 0.0, 0.0])
    tilt = np.deg2rad([10.0, 25.0])
    normals = np.stack([[np.cos(tilt[0]), np.sin(tilt[0]), 0.0], [-np.cos(tilt[1]), 0.0, np.sin(tilt[1])]])
    contacts = Contacts(
        found=np.array([True, True, False]),
        points=np.array([[-line, line], [np.zeros(3), np.zeros(3)], [-line, line]]) * 0.02,
        normals=np.array([normals, normals, normals]),
    )
    angles = friction_angles(contacts)
    assert np.isclose(angles[0], tilt[1])
    assert angles[1] == np.inf  # coincident contacts: no closure
    assert angles[2] == np.inf  # a jaw found nothing


def test_box_faces_contacts_and_normals():
    finder = ContactFinder(box_mesh())  # 5 x 8 x 10 cm, centred
    centres = np.array([[0.0, 0.01, 0.02], [0.0, 0.0, 0.0], [0.06, 0.0, 0.0], [0.0, 0.0, 0.0]])
    axes = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 1.0, 0], [1.0, 0, 0]])
    widths = np.array([0.07, 0.10, 0.07, 0.04])
    c = finder.close_fingers(centres, axes, widths)
    np.testing.assert_array_equal(c.found, [True, True, False, False])  # beside the box; jaws start inside
    np.testing.assert_allclose(c.points[0], [[-0.025, 0.01, 0.02], [0.025, 0.01, 0.02]], atol=1e-6)
    np.testing.assert_allclose(c.points[1, :, 1], [-0.04, 0.04], atol=1e-6)
    np.testing.assert_allclose(np.abs(c.normals[0] @ axes[0]), 1.0, atol=1e-9)  # flat face: exact
    mu = grasp_friction(finder, centres, axes, widths)
    np.testing.assert_array_equal(mu, [0.2, 0.2, -1.0, -1.0])


def test_jaw_must_reach_the_surface_before_the_centre():
    finder = ContactFinder(box_mesh())
    # centre 3 cm outside the +x face, w = 0.07: jaw 1 travels from x = 0.09 to 0.055 and meets nothing
    c = finder.close_fingers(np.array([[0.055, 0.0, 0.0]]), np.array([[1.0, 0, 0]]), np.array([0.07]))
    assert not c.found[0]


@pytest.mark.parametrize("offset", [0.0, 0.005, 0.010, 0.018, 0.022, 0.026])
@pytest.mark.parametrize("axis_angle", [0.0, 0.5, np.pi / 2])
def test_cylinder_offset_lines_land_in_the_analytic_bin(cylinder, offset, axis_angle):
    """Exact mesh normals: μ bin = smallest listed μ ≥ tan(asin(d / r))."""
    closing = np.array([np.cos(axis_angle), np.sin(axis_angle), 0.0])
    side = np.array([-closing[1], closing[0], 0.0])
    centre = side * offset + [0, 0, 0.03]
    mu = grasp_friction(ContactFinder(cylinder, "face"), centre[None], closing[None], np.array([0.09]))
    assert mu[0] == analytic_bin(offset)


@pytest.mark.parametrize("offset", [0.0, 0.005, 0.010, 0.018, 0.022, 0.026])
@pytest.mark.parametrize("axis_angle", [0.0, 0.5, np.pi / 2])
def test_probe_normals_within_one_bin(cylinder, offset, axis_angle):
    """dex-net-style normals (the default) err by a few degrees, as graspnetAPI's do: ≤ one bin off."""
    closing = np.array([np.cos(axis_angle), np.sin(axis_angle), 0.0])
    side = np.array([-closing[1], closing[0], 0.0])
    centre = side * offset + [0, 0, 0.03]
    mu = grasp_friction(ContactFinder(cylinder), centre[None], closing[None], np.array([0.09]))
    assert abs(bin_index(mu[0]) - bin_index(analytic_bin(offset))) <= 1


def test_probe_normals_reproduce_graspnetapi_on_a_grid_aligned_line(cylinder):
    """Measured with graspnetAPI (dex-net, SDF at extent/100) on this very mesh: a line 10 mm off the
    axis, closing along x, scores 0.6 although tan(asin(1/3)) = 0.35; the probe normal reproduces it,
    the exact face normal gives 0.4."""
    args = (np.array([[0.0, 0.010, 0.03]]), np.array([[1.0, 0.0, 0.0]]), np.array([0.09]))
    assert grasp_friction(ContactFinder(cylinder), *args)[0] == 0.6
    assert grasp_friction(ContactFinder(cylinder, "face"), *args)[0] == 0.4


def test_contact_finder_rejects_bad_input(cylinder):
    with pytest.raises(InputError):
        ContactFinder(cylinder, "smooth")
    with pytest.raises(InputError):
        ContactFinder("not a mesh")
