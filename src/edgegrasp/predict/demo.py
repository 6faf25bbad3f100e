"""The demo: the shipped checkpoint on the bundled sample frame, scored with the GraspNet AP.

The sample (``edgegrasp/assets/demo_sample/``) is a one-scene, one-frame dataset in the
GraspNet-1Billion layout made by ``edgegrasp synth`` (``scripts/make_demo_sample.py``): RGB, depth,
label and meta of the frame, its objects' models (dense surface points for the metric's collision
checks + the mesh for force closure), and subsampled grasp / collision labels. Everything runs offline.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.errors import DatasetError
from edgegrasp.eval.ap import FrameEvaluation, evaluate_frame
from edgegrasp.eval.protocol import GRASPNET_PROTOCOL
from edgegrasp.eval.runner import EvalSettings, FrameGroundTruth
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.predict.outputs import PredictionFiles, write_prediction
from edgegrasp.predict.predictor import GraspPredictor
from edgegrasp.utils.package_files import package_path

DEMO_SAMPLE_PARTS = ("assets", "demo_sample")
"""Location of the sample dataset inside the installed package."""
DEMO_CAMERA = "realsense"
"""Camera folder of the sample."""


@dataclass(frozen=True)
class DemoResult:
    """Outcome of :func:`run_demo`.

    Attributes:
        scene_id, ann_id: the sample frame.
        grasps: predicted grasps, camera frame, metres, sorted by score.
        evaluation: the GraspNet per-frame evaluation of those grasps against the sample's ground truth.
        files: the pictures and grasp files written.
        predict_s: wall time of the prediction, s.
        eval_s: wall time of the evaluation, s.
    """

    scene_id: int
    ann_id: int
    grasps: GraspSet
    evaluation: FrameEvaluation
    files: PredictionFiles
    predict_s: float
    eval_s: float

    @property
    def ap(self) -> float:
        """GraspNet AP of the frame, percent."""
        return self.evaluation.ap


def demo_sample_root() -> Path:
    """The bundled sample dataset's folder.

    Raises:
        DatasetError: the sample is not installed (a source checkout without ``make_demo_sample.py`` run).
    """
    root = package_path(*DEMO_SAMPLE_PARTS)
    if not (root / "scenes").is_dir():
        raise DatasetError(f"the demo sample is not installed at {root}; build it with "
                           "`python scripts/make_demo_sample.py` from a source checkout")
    return root


def run_demo(predictor: GraspPredictor, out_dir: str | Path, sample_root: str | Path | None = None,
             info: dict | None = None) -> DemoResult:
    """Predict on the sample frame, evaluate the grasps (GraspNet AP) and write the pictures.

    Args:
        predictor: model and settings.
        out_dir: where ``grasps.npy``, ``grasps.json``, ``overlay.png`` and ``scene.glb`` go.
        sample_root: another one-frame dataset (default: the bundled sample).
        info: extra fields for ``grasps.json``.
    """
    dataset = GraspNetDataset(sample_root or demo_sample_root(), camera=DEMO_CAMERA)
    scenes = dataset.scenes_on_disk()
    if not scenes or not dataset.ann_ids(scenes[0]):
        raise DatasetError(f"{dataset.root}: the demo sample holds no frame")
    scene_id, ann_id = scenes[0], dataset.ann_ids(scenes[0])[0]
    t0 = time.perf_counter()
    frame = dataset.frame(scene_id, ann_id)
    frame = frame.with_mask(dataset.workspace_mask(scene_id, ann_id, frame))
    grasps = predictor.predict_frame(frame)
    t1 = time.perf_counter()
    ground_truth = FrameGroundTruth(dataset, EvalSettings(protocol=GRASPNET_PROTOCOL)).scene(scene_id, ann_id)
    evaluation = evaluate_frame(grasps, ground_truth, GRASPNET_PROTOCOL)
    t2 = time.perf_counter()
    files = write_prediction(out_dir, frame, grasps, {**(info or {}), "sample": str(dataset.root),
                                                      "scene": scene_id, "ann": ann_id, "AP": evaluation.ap},
                             gripper=predictor.config.gripper)
    return DemoResult(scene_id, ann_id, grasps, evaluation, files, t1 - t0, t2 - t1)
