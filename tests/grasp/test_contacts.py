"""Observed contact angles (grasp.contacts): normals by hand, a sphere grasped at and above its equator,
a box face square to the closing axis with its far side unseen, nothing observed, bad input; a grasp
turned square to the observed face."""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.grasp.contacts import ObservedContacts, estimate_normals, squared_to_contacts
from edgegrasp.grasp.grasp_set import GraspSet

SPHERE_CENTRE = np.array([0.0, 0.0, 0.5])
SPHERE_RADIUS = 0.03


def _grasp(centre, approach, closing, width=0.08) -> GraspSet:
    x, y = np.asarray(approach, float), np.asarray(closing, float)
    rotation = np.stack([x, y, np.cross(x, y)], axis=1)
    return GraspSet(np.ones(1), np.full(1, width), np.full(1, 0.02), np.full(1, 0.02), rotation[None],
                    np.asarray(centre, float)[None], np.full(1, -1, np.int64))


def _sphere(n=20000) -> np.ndarray:
    """Points of the sphere's half towards the camera (at the origin, looking along +z) and a band past it."""
    u = np.random.default_rng(0).normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return SPHERE_CENTRE + SPHERE_RADIUS * u[u[:, 2] < 0.2]


def test_normals_of_a_plane_face_the_camera():
    g = np.stack(np.meshgrid(np.linspace(-0.05, 0.05, 30), np.linspace(-0.05, 0.05, 30)), -1).reshape(-1, 2)
    plane = np.column_stack([g, np.full(len(g), 0.6)])  # z = 0.6 m in front of the camera
    normals = estimate_normals(plane)
    np.testing.assert_allclose(normals, np.tile([0.0, 0.0, -1.0], (len(plane), 1)), atol=1e-9)
    assert estimate_normals(plane[:2]).tolist() == [[0.0] * 3] * 2  # too few points: no normal
    some = np.arange(len(plane)) % 3 == 0  # only these estimated, from all the points' neighbours
    partial = estimate_normals(plane, at=some)
    np.testing.assert_allclose(partial[some], normals[some], atol=1e-12)
    assert not partial[~some].any()


def test_sphere_at_and_above_its_equator():
    contacts = ObservedContacts(_sphere())
    top = SPHERE_CENTRE[2] - SPHERE_RADIUS  # 0.47 m, the point nearest the camera
    # approach along the view ray (+z), closing along x; fingers span x ∈ (d − L, d) = (−4, +2) cm
    at_equator = contacts.angles(_grasp([0, 0, SPHERE_CENTRE[2]], [0, 0, 1], [1, 0, 0]))
    assert (at_equator < 10).all()  # the widest ring lies between the fingers: square contacts
    # centre at the top: the fingers end 2 cm below it, where the surface leans asin(1/3) = 19.5° away
    high = contacts.angles(_grasp([0, 0, top], [0, 0, 1], [1, 0, 0]))
    np.testing.assert_allclose(high, np.degrees(np.arcsin(0.01 / SPHERE_RADIUS)), atol=4.0)


def test_a_box_face_square_to_the_closing_axis_and_the_unseen_side():
    rng = np.random.default_rng(1)
    # a 4 cm box centred 20 cm to the camera's right: of its two faces across x only x = 0.18 m faces the
    # camera (its outward normal −x); the one at x = 0.22 m is hidden
    yz = rng.uniform([-0.02, 0.48], [0.02, 0.52], (3000, 2))
    face = np.column_stack([np.full(3000, 0.18), yz])
    contacts = ObservedContacts(face)
    # approach along +y (parallel to the face), closing along x, centred in the box
    angles = contacts.angles(_grasp([0.2, -0.01, 0.5], [0, 1, 0], [1, 0, 0]))
    assert np.isnan(angles[0, 0]) and angles[0, 1] < 3  # +x side: nothing seen; −x side: square
    assert np.isnan(contacts.angles(_grasp([1.0, 1.0, 1.0], [0, 0, 1], [1, 0, 0]))).all()  # far away
    nothing = ObservedContacts(np.zeros((0, 3)))
    assert np.isnan(nothing.angles(_grasp([0, 0, 0.5], [0, 0, 1], [1, 0, 0]))).all()


def test_bad_clouds_are_named():
    with pytest.raises(InputError, match="scene points"):
        ObservedContacts(np.zeros((5, 2)))
    with pytest.raises(InputError, match="NaN"):
        ObservedContacts(np.array([[0.0, 0.0, np.nan]]))


def test_a_grasp_turned_10_degrees_off_a_face_is_squared_back():
    """The box face of the test above, a grasp whose closing axis is turned 10° about its approach (+y):
    ``squared_to_contacts`` turns it back (a multiple of its 5° steps), the centre kept; a grasp with
    nothing observed between its fingers is left as it is."""
    rng = np.random.default_rng(1)
    yz = rng.uniform([-0.02, 0.48], [0.02, 0.52], (3000, 2))
    contacts = ObservedContacts(np.column_stack([np.full(3000, 0.18), yz]))
    a = np.radians(10.0)
    off = _grasp([0.2, -0.01, 0.5], [0, 1, 0], [np.cos(a), 0, np.sin(a)])
    assert contacts.angles(off)[0, 1] > 8
    far = _grasp([1.0, 1.0, 1.0], [0, 0, 1], [np.cos(a), np.sin(a), 0])
    both = GraspSet.concatenate([off, far])
    out = squared_to_contacts(both, contacts, within_deg=15.0)
    np.testing.assert_allclose(out.translations, both.translations)
    np.testing.assert_allclose(out.rotations[:, :, 0], both.rotations[:, :, 0], atol=1e-12)  # same approach
    squared = squared_to_contacts(off, contacts, within_deg=15.0)
    np.testing.assert_allclose(squared.rotations[0][:, 1], [1.0, 0.0, 0.0], atol=1e-9)
    assert contacts.angles(squared)[0, 1] < 3
    np.testing.assert_allclose(squared_to_contacts(far, contacts, 15.0).rotations, far.rotations)
    # within 5°, the best it can do is 5° off
    np.testing.assert_allclose(abs(squared_to_contacts(off, contacts, 5.0).rotations[0][2, 1]),
                               np.sin(np.radians(5.0)), atol=1e-9)
