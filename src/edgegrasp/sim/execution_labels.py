"""Execution labels: the predictor's candidates, each executed in pybullet from the same state.

The grasp labels of ``synth`` score a grasp by a friction cone on the mesh; what the simulated gripper
then lifts is another question (docs/simgrasp.md: the model's top grasps on unseen shapes slip where the
labels say they hold). A labelling run answers it candidate by candidate: at every attempt of a
clutter-removal (or ordered) episode, up to ``EpisodeConfig.label_candidates`` of the candidates that the
cloud check passes — in score order, the ones the episode chooses among — are each executed from the
attempt's state with :meth:`SimWorld.try_grasp` (the scene put back after each), and recorded with the
one-view features of ``grasp.stability``; then the attempt goes on exactly as without labelling (the
episode's own choice is executed and the scene moves on), so the labelled states are the states a
clutter-removal run passes through. (pybullet's restore is exact up to its solver's warm start: the
scene after a labelled attempt may differ from an unlabelled run's by a fraction of a millimetre.)

Per scene, ``OUT/labels/scene_XXXX.npz`` (written atomically beside the scene's JSON):
``features`` (K, F) float64 in :data:`~edgegrasp.grasp.stability.STABILITY_FEATURES` order,
``feature_names`` (F,), ``reasons`` (K,) str (``success``, ``slipped``, ...), ``attempt`` (K,) and
``position`` (K,) int (the attempt's index; the candidate's index in score order), ``grasps`` (K, 17)
graspnetAPI rows, camera frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.stability import STABILITY_FEATURES, stability_features
from edgegrasp.sim.episode import Attempt, Episode, candidates, cloud_check, observed_contacts
from edgegrasp.utils.atomic import write_bytes_atomic

LABELS_DIR = "labels"
"""Under a simgrasp output folder: one ``scene_XXXX.npz`` of execution labels per scene."""


@dataclass
class ExecutionLabels:
    """Labelled candidates of one scene (module docstring for the fields)."""

    features: list[np.ndarray] = field(default_factory=list)
    reasons: list[str] = field(default_factory=list)
    attempt: list[int] = field(default_factory=list)
    position: list[int] = field(default_factory=list)
    grasps: list[np.ndarray] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.reasons)

    def save(self, path: Path) -> None:
        import io

        buffer = io.BytesIO()
        np.savez_compressed(
            buffer,
            features=np.array(self.features, np.float64).reshape(-1, len(STABILITY_FEATURES)),
            feature_names=np.array(STABILITY_FEATURES),
            reasons=np.array(self.reasons, dtype="U16"),
            attempt=np.array(self.attempt, np.int64),
            position=np.array(self.position, np.int64),
            grasps=np.array(self.grasps, np.float64).reshape(-1, 17),
        )
        write_bytes_atomic(path, buffer.getvalue())


def labels_file(out: Path, scene_id: int) -> Path:
    return Path(out) / LABELS_DIR / f"scene_{scene_id:04d}.npz"


class LabellingEpisode(Episode):
    """An :class:`Episode` that labels each attempt's collision-free candidates before making it.

    ``self.labels`` collects the scene's :class:`ExecutionLabels`.
    """

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.labels = ExecutionLabels()

    def _attempt(self, target: int | None) -> Attempt:
        index = len(self.state.attempts)
        rng = np.random.default_rng([self.seed, index])  # the attempt below renders and predicts alike
        observation = self.world.observe(rng, target)
        grasps = self.predictor.predict(observation, rng)
        failed = GraspSet.from_array(np.array(self.state.failed).reshape(-1, 17))
        gripper = self.world.config.gripper
        top = candidates(grasps, observation, self.config, failed=failed, gripper=gripper.spec,
                         open_margin=gripper.open_margin)
        check = cloud_check(top, observation, self.config, gripper.spec, gripper.open_margin)
        if check is not None and len(top):
            measure = observed_contacts(observation, gripper.spec).measure(top)
            features = stability_features(top, measure, observation.camera_pose, check.global_iou)
            rows = top.to_array(np.float64)
            for k in np.flatnonzero(~check.collision)[: self.config.label_candidates]:
                outcome = self.world.try_grasp(top[int(k) : int(k) + 1], target)
                self.labels.features.append(features[k])
                self.labels.reasons.append(outcome.reason)
                self.labels.attempt.append(index)
                self.labels.position.append(int(k))
                self.labels.grasps.append(rows[k])
        return super()._attempt(target)

