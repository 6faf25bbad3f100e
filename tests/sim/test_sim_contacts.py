"""Grasp selection by the observed contacts (EpisodeConfig.max_contact_angle_deg) and the attempt's
contact fields."""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.grasp.contacts import ContactMeasure
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.sim.episode import EpisodeConfig, candidates, observed_contact_fields
from helpers.clouds import ObservedCloud


def _sphere_and_two_grasps():
    """A 3 cm sphere 0.5 m in front of the camera (its visible half); grasp 0 (score 0.9) closes high on
    it (contacts ≈ 19.5° off square), grasp 1 (0.5) at its equator (≈ 6°, the PCA's rim)."""
    u = np.random.default_rng(0).normal(size=(20000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    points = np.array([0.0, 0.0, 0.5]) + 0.03 * u[u[:, 2] < 0.2]
    rotation = np.stack([[0.0, 0, 1], [1.0, 0, 0], [0.0, 1, 0]], axis=1)  # approach +z, closing +x
    centres = np.array([[0, 0, 0.47], [0, 0, 0.5]])
    g = GraspSet(np.array([0.9, 0.5]), np.full(2, 0.08), np.full(2, 0.02), np.full(2, 0.02),
                 np.tile(rotation, (2, 1, 1)), centres, np.full(2, -1, np.int64))
    return ObservedCloud(points), g


def test_square_contacts_come_first():
    cloud, g = _sphere_and_two_grasps()
    assert candidates(g, cloud, EpisodeConfig()).scores.tolist() == [0.9, 0.5]  # off: score order
    # the square grasp first, then the other (the cloud check takes the first free one)
    assert candidates(g, cloud, EpisodeConfig(max_contact_angle_deg=12)).scores.tolist() == [0.5, 0.9]
    assert candidates(g, cloud, EpisodeConfig(max_contact_angle_deg=2)).scores.tolist() == [0.9, 0.5]  # none
    # the squarer side decides: only grasp 1's −x half of the sphere observed still keeps grasp 1 alone
    half = ObservedCloud(cloud.points[cloud.points[:, 0] < 0])
    assert candidates(g, half, EpisodeConfig(max_contact_angle_deg=12)).scores.tolist() == [0.5, 0.9]
    far = ObservedCloud(cloud.points + 5.0)  # contacts not observed at all: the grasps are kept
    assert candidates(g, far, EpisodeConfig(max_contact_angle_deg=12)).scores.tolist() == [0.9, 0.5]
    with pytest.raises(InputError, match="max_contact_angle_deg"):
        EpisodeConfig(max_contact_angle_deg=0)


def test_contact_fields_of_an_attempt():
    def fields(a, b, clusters=1):
        return observed_contact_fields(ContactMeasure(np.array([[a, b]]), np.array([clusters])))

    assert fields(20.0, 10.0) == {"contact_angle_min_deg": 10.0, "contact_angle_max_deg": 20.0,
                                  "clusters_between_fingers": 1}
    assert fields(np.nan, 10.0, 2) == {"contact_angle_min_deg": 10.0, "contact_angle_max_deg": None,
                                       "clusters_between_fingers": 2}
    assert fields(np.nan, np.nan, 0) == {"contact_angle_min_deg": None, "contact_angle_max_deg": None,
                                         "clusters_between_fingers": 0}


def test_a_grasp_closing_on_two_objects_is_not_square():
    cloud, g = _sphere_and_two_grasps()
    g = GraspSet(g.scores, np.full(2, 0.1), g.heights, g.depths, g.rotations, g.translations, g.object_ids)
    assert candidates(g, cloud, EpisodeConfig(max_contact_angle_deg=12)).scores.tolist() == [0.5, 0.9]
    # a second object, 1.5 cm from the sphere (beyond the 8 mm linking radius), inside the 10 cm opening
    blob = np.random.default_rng(2).normal(size=(400, 3)) * 0.001 + np.array([0.046, 0.0, 0.5])
    two = ObservedCloud(np.concatenate([cloud.points, blob]))
    # grasp 1 now closes on both: it loses its place; grasp 0 (high, 19.5°) is not square either
    assert candidates(g, two, EpisodeConfig(max_contact_angle_deg=12)).scores.tolist() == [0.9, 0.5]
