"""Grasp sources for the simulator, one interface: an :class:`~edgegrasp.sim.world.Observation` in, a
``GraspSet`` (camera frame, metres) out, **best first** (the episode tries them in that order).

- :class:`OraclePredictor` (upper bound): the dataset's label grasps of the objects (of the target in
  ordered grasping) at their current ground-truth poses, best friction coefficient μ first; among equal μ
  the grasp whose approach points most downwards comes first. It keeps grasps that the gripper can open
  ``open_margin`` wider than and whose opened gripper stays clear of the table, and (``privileged``) the
  episode checks its candidates with the simulator's exact sweep instead of the observed cloud.
- :class:`RandomPredictor` (lower bound): grasp centres on random observed points (in the mask), uniform
  random approach directions, in-plane angles, widths and depths.
- :class:`ModelPredictor`: a :class:`~edgegrasp.predict.predictor.GraspPredictor` on the rendered frame,
  with the workspace mask and, in ordered grasping, the target's mask as the frame's ``target`` (any
  detector's mask can stand in there): the network and its collision filter see the whole workspace.
"""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import Protocol

import numpy as np

from edgegrasp.data.grasp_labels import DEFAULT_FRICTION_THRESHOLD, LABEL_GRASP_HEIGHT, label_grasps
from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.errors import InputError
from edgegrasp.geometry.views import views_to_rotation
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec
from edgegrasp.sim.gripper import SimGripperConfig, depths_clear_of_table
from edgegrasp.sim.world import Observation

log = logging.getLogger(__name__)

PREDICTOR_NAMES = ("model", "oracle", "random")
"""``--predictor`` choices."""
ORACLE_PER_OBJECT = 5000
"""Label grasps kept per object by the oracle (its best ones)."""
RANDOM_GRASPS = 200
"""Grasps drawn by the random predictor per frame."""
RANDOM_DEPTHS = (0.01, 0.02, 0.03, 0.04)
"""Depths the random predictor draws from, m (GraspNet's four)."""
WORLD_DOWN = np.array([0.0, 0.0, -1.0])
"""Gravity direction in the world (table) frame."""
TABLE_CLEARANCE = 0.003
"""The oracle keeps label grasps whose opened gripper stays this far above the table top, m (the labels'
own scene-collision masks hold for the scene as generated, not after objects moved or left)."""
MIN_DEPTH = 0.005
"""Shallowest depth the oracle gives a grasp to keep it clear of the table, m."""


class Predictor(Protocol):
    """Anything with a ``name`` and ``predict(observation, rng) -> GraspSet`` (camera frame, best first)."""

    name: str

    def predict(self, observation: Observation, rng: np.random.Generator) -> GraspSet: ...


class OraclePredictor:
    """Ground-truth label grasps at the objects' current poses (``grasp_label/NNN_labels.npz``).

    Args:
        dataset: the dataset whose labels to read.
        fric_coef_thresh: largest μ kept (graspnetAPI's 0.4).
        per_object: best grasps kept per object.
        gripper: the simulated gripper (its boxes for the table-clearance test).
        table_clearance: see :data:`TABLE_CLEARANCE`, m.
        min_depth: the shallowest depth a grasp is made to keep clear of the table, m.
    """

    name = "oracle"
    privileged = True
    """The episode checks its candidates with the simulator's exact gripper sweep (ground truth)."""
    fits_table = True
    """Its grasps are already made clear of the table by its own rule (:meth:`fit_above_table`, exact poses,
    ``table_clearance``): the episode's table lift (``EpisodeConfig.table_margin``, a fix for a model's
    depth bins) is not applied on top of it (measured 2026-12-25: lifting the label grasps again to 6 mm
    made them slip, 93.2 % → 88.7 % SR on 34 novel scenes, docs/simgrasp.md)."""

    def __init__(
        self,
        dataset: GraspNetDataset,
        fric_coef_thresh: float = DEFAULT_FRICTION_THRESHOLD,
        per_object: int = ORACLE_PER_OBJECT,
        gripper: SimGripperConfig | None = None,
        table_clearance: float = TABLE_CLEARANCE,
        min_depth: float = MIN_DEPTH,
    ) -> None:
        self.dataset = dataset
        self.fric_coef_thresh = fric_coef_thresh
        self.per_object = per_object
        self.gripper = gripper or SimGripperConfig()
        self.table_clearance = table_clearance
        self.min_depth = min_depth

    def fit_above_table(self, grasps: GraspSet, camera_pose: np.ndarray) -> GraspSet:
        """The grasps (camera frame) whose opened gripper stays ``table_clearance`` above the table, a grasp
        whose fingertips reach too low made shallower (smaller depth, down to ``min_depth``) when that lifts
        them clear (flat objects: the tips then stop just above the table; ``depths_clear_of_table``)."""
        depths = depths_clear_of_table(grasps, camera_pose, self.gripper, self.table_clearance)
        keep = depths >= self.min_depth
        return replace(grasps[keep], depths=depths[keep])  # −inf depths never reach a GraspSet

    def object_grasps(self, obj_id: int, pose: np.ndarray, camera_pose: np.ndarray) -> GraspSet:
        """One object's best label grasps (camera frame), μ ascending then most-downward approach first."""
        grasps = label_grasps(self.dataset.grasp_labels(obj_id), None, pose, obj_id, self.fric_coef_thresh)
        if len(grasps) == 0:
            return grasps
        room = self.gripper.spec.max_width - self.gripper.open_margin  # the fingers must open wider
        grasps = self.fit_above_table(grasps[grasps.widths <= room], camera_pose)
        if len(grasps) == 0:
            return grasps
        down_cam = camera_pose[:3, :3].T @ WORLD_DOWN
        downward = grasps.rotations[:, :, 0] @ down_cam
        order = np.lexsort((-downward, -np.round(grasps.scores, 6)))
        return grasps[order[: self.per_object]]

    def predict(self, observation: Observation, rng: np.random.Generator) -> GraspSet:
        down_cam = observation.camera_pose[:3, :3].T @ WORLD_DOWN
        ids = [observation.target] if observation.target is not None else sorted(observation.object_poses)
        sets = [
            self.object_grasps(i, observation.object_poses[i], observation.camera_pose)
            for i in ids
            if i in observation.object_poses
        ]
        grasps = GraspSet.concatenate(sets)
        if len(grasps) == 0:
            return grasps
        downward = grasps.rotations[:, :, 0] @ down_cam
        return grasps[np.lexsort((-downward, -np.round(grasps.scores, 6)))]


class RandomPredictor:
    """Random grasps on observed points of the frame's mask.

    Args:
        num_grasps: grasps per frame.
        gripper: ``max_width`` bounds the random widths.
    """

    name = "random"

    def __init__(self, num_grasps: int = RANDOM_GRASPS, gripper: GripperSpec = GRASPNET_GRIPPER) -> None:
        if num_grasps <= 0:
            raise InputError(f"RandomPredictor: num_grasps must be > 0, got {num_grasps}")
        self.num_grasps = num_grasps
        self.gripper = gripper

    def predict(self, observation: Observation, rng: np.random.Generator) -> GraspSet:
        points = observation.frame().target_cloud().astype(np.float64)
        if len(points) == 0:
            return GraspSet.empty()
        n = self.num_grasps
        centres = points[rng.integers(0, len(points), n)]
        approach = rng.normal(size=(n, 3))
        approach /= np.linalg.norm(approach, axis=1, keepdims=True)
        rotations = views_to_rotation(approach, rng.uniform(0, np.pi, n))
        scores = rng.uniform(size=n)
        grasps = GraspSet(
            scores=scores,
            widths=rng.uniform(0, self.gripper.max_width, n),
            heights=np.full(n, LABEL_GRASP_HEIGHT),
            depths=rng.choice(RANDOM_DEPTHS, n),
            rotations=rotations,
            translations=centres,
            object_ids=np.full(n, -1),
        )
        return grasps.sort_by_score()


class ModelPredictor:
    """A trained network through :class:`~edgegrasp.predict.predictor.GraspPredictor`.

    Args:
        predictor: the loaded predictor (its config: top-k, NMS, collision filter).
    """

    name = "model"

    def __init__(self, predictor) -> None:
        self.predictor = predictor

    def predict(self, observation: Observation, rng: np.random.Generator) -> GraspSet:
        from edgegrasp.predict.config import EmptyWorkspaceError

        try:
            return self.predictor.predict_frame(observation.frame()).sort_by_score()
        except EmptyWorkspaceError as exc:
            log.warning("no grasp predicted: %s", exc)
            return GraspSet.empty()
