"""One frame given as files (an RGB-D frame, or an organized point cloud) → its grasps and the four output
files of :mod:`edgegrasp.predict.outputs`, with the provenance of the run and of its inputs in
``grasps.json``: what ``edgegrasp predict`` does without ``--watch``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from edgegrasp.data.frame import RGBDFrame
from edgegrasp.data.meta import resolve_depth_scale
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.predict.config import DEFAULT_DEPTH_SCALE, WorkspaceBox
from edgegrasp.predict.outputs import PredictionFiles, write_prediction
from edgegrasp.predict.predictor import GraspPredictor, run_info
from edgegrasp.predict.robot_rules import RobotRules, rules_applied


@dataclass(frozen=True)
class SingleFrameResult:
    """What :func:`predict_single_frame` made.

    Attributes:
        frame: the validated frame (depth in metres, its mask the workspace).
        grasps: its grasps, camera frame, metres, sorted by descending score (in the rules' order with
            ``rules``).
        files: the four files written.
        robot_rules: with ``rules``, what they saw (``RankedGrasps.summary``, as in ``grasps.json``).
    """

    frame: RGBDFrame
    grasps: GraspSet
    files: PredictionFiles
    robot_rules: dict | None = None


def predict_single_frame(
    predictor: GraspPredictor,
    out_dir: str | Path,
    rgb: Path | None,
    depth: Path | None,
    intrinsics: Path | None,
    mask: Path | None = None,
    workspace: WorkspaceBox | None = None,
    depth_scale: float | None = None,
    cloud: Path | None = None,
    target: Path | None = None,
    rules: RobotRules | None = None,
) -> SingleFrameResult:
    """Predict one frame and write its four files into ``out_dir``.

    Args:
        predictor: the loaded predictor.
        out_dir: output folder (created if needed; a previous run's four files are replaced as a set).
        rgb: colour image file (with ``cloud``: its colours, or None for a grey image).
        depth: depth image file aligned to the colour image, ``depth_scale`` units per metre (None with
            ``cloud``).
        intrinsics: ``meta.mat`` / ``K.json`` / ``camK.npy`` (with ``cloud``: None = recovered from its grid).
        mask: optional workspace mask image (nonzero = inside).
        workspace: optional workspace box, camera frame, metres.
        depth_scale: raw depth units per metre (None: the ``factor_depth`` of a ``meta.mat``, else 1000).
        cloud: an organized (H, W, 3) point cloud ``.npy``, metres, camera frame, instead of ``depth``.
        target: optional mask image of the object(s) to grasp (nonzero = wanted; ``FrameInputs.target``).
        rules: the grasp-selection rules (``predict.robot_rules``): the grasps are then in the order the
            rules choose them, and ``grasps.json`` records what they saw (``robot_rules``); None: by score.
    Raises:
        InputError / DatasetError: every error of :meth:`GraspPredictor.make_frame` /
            :meth:`GraspPredictor.make_cloud_frame`.
        OutputError: the files cannot be written (those of a previous run stay as they were).
    """
    frame, inputs = _read_frame(predictor, rgb, depth, intrinsics, mask, workspace, depth_scale, cloud,
                                target)
    grasps = predictor.predict_frame(frame)
    info = {**run_info(predictor), **inputs, "target": None if target is None else str(target)}
    if rules is not None:
        grasps, info["robot_rules"] = rules_applied(grasps, frame, rules, predictor.config)
    files = write_prediction(out_dir, frame, grasps, info, gripper=predictor.config.gripper)
    return SingleFrameResult(frame, grasps, files, info.get("robot_rules"))


def _read_frame(predictor: GraspPredictor, rgb, depth, intrinsics, mask, workspace, depth_scale, cloud,
                target) -> tuple[RGBDFrame, dict]:
    """The validated frame of :func:`predict_single_frame`'s files and the record of where it came from."""
    if cloud is not None:
        frame = predictor.make_cloud_frame(cloud, rgb, mask=mask, intrinsics=intrinsics, workspace=workspace,
                                           target=target)
        inputs = {"cloud": str(cloud), "rgb": None if rgb is None else str(rgb),
                  "intrinsics_file": None if intrinsics is None else str(intrinsics),
                  "intrinsics": None if intrinsics is not None else vars(frame.intrinsics)}
    else:
        frame = predictor.make_frame(rgb, depth, intrinsics, mask=mask, workspace=workspace,
                                     depth_scale=depth_scale, target=target)
        inputs = {"rgb": str(rgb), "depth": str(depth), "intrinsics_file": str(intrinsics),
                  "depth_scale": resolve_depth_scale(depth_scale, intrinsics, DEFAULT_DEPTH_SCALE)}
    return frame, inputs


__all__ = ["SingleFrameResult", "predict_single_frame"]
