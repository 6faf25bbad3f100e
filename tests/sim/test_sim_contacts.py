"""Grasp selection by the observed contacts (EpisodeConfig.max_contact_angle_deg) and the attempt's
contact fields."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.sim.episode import EpisodeConfig, candidates, observed_contact_fields


@dataclass
class _Cloud:
    points: np.ndarray
    camera_pose: np.ndarray = field(default_factory=lambda: np.eye(4))

    def scene_points(self) -> np.ndarray:
        return self.points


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
    return _Cloud(points), g


def test_square_contacts_come_first():
    cloud, g = _sphere_and_two_grasps()
    assert candidates(g, cloud, EpisodeConfig()).scores.tolist() == [0.9, 0.5]  # off: score order
    # the square grasp first, then the other (the cloud check takes the first free one)
    assert candidates(g, cloud, EpisodeConfig(max_contact_angle_deg=12)).scores.tolist() == [0.5, 0.9]
    assert candidates(g, cloud, EpisodeConfig(max_contact_angle_deg=2)).scores.tolist() == [0.9, 0.5]  # none
    # the squarer side decides: only grasp 1's −x half of the sphere observed still keeps grasp 1 alone
    half = _Cloud(cloud.points[cloud.points[:, 0] < 0])
    assert candidates(g, half, EpisodeConfig(max_contact_angle_deg=12)).scores.tolist() == [0.5, 0.9]
    far = _Cloud(cloud.points + 5.0)  # contacts not observed at all: the grasps are kept
    assert candidates(g, far, EpisodeConfig(max_contact_angle_deg=12)).scores.tolist() == [0.9, 0.5]
    with pytest.raises(InputError, match="max_contact_angle_deg"):
        EpisodeConfig(max_contact_angle_deg=0)


def test_contact_fields_of_an_attempt():
    assert observed_contact_fields(np.array([[20.0, 10.0]])) == {"contact_angle_min_deg": 10.0,
                                                                 "contact_angle_max_deg": 20.0}
    assert observed_contact_fields(np.array([[np.nan, 10.0]])) == {"contact_angle_min_deg": 10.0,
                                                                   "contact_angle_max_deg": None}
    assert observed_contact_fields(np.array([[np.nan, np.nan]])) == {"contact_angle_min_deg": None,
                                                                     "contact_angle_max_deg": None}
