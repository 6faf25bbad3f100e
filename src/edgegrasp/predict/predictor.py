"""``GraspPredictor``: one RGB-D frame from a camera → a ``GraspSet`` (camera frame, metres).

The middle of the three API layers (module → predictor → CLI, code anchors rule 6). It owns everything
around the network:

1. **inputs** (:meth:`GraspPredictor.make_frame`, with the loaders of :mod:`edgegrasp.predict.inputs`):
   files or arrays → a validated ``RGBDFrame``; every bad input is a named
   :class:`~edgegrasp.errors.InputError` / ``DatasetError`` (missing or unreadable file, RGB and depth of
   different sizes, depth in the wrong unit, NaN or negative depth, intrinsics of another image size or
   principal point, an empty workspace);
2. **pre-processing**: the model's own :func:`edgegrasp.models.inputs.prepare_frame` (the same sampling
   of N points and image normalisation as in training);
3. **forward** under ``torch.inference_mode`` on the CPU or a CUDA device;
4. **post-processing** (:func:`edgegrasp.predict.postprocess.postprocess_grasps`): decode → collision
   filter against the masked scene cloud (``ModelFreeCollisionDetector``, GSNet's test-time setting: voxel
   1 cm, threshold 0.01) → grasp NMS (3 cm, 30°) → top-k, sorted by score.

A frame where the model finds no graspable point gives an empty ``GraspSet`` and a logged warning; so
does an empty table (a workspace that is one plane, ``PredictorConfig.empty_scene_fraction``), which is
recognised before the network runs.

With ``PredictorConfig.parallel_numpy`` (the default) the numpy stages that do not wait for each other
overlap in a second thread (colour ∥ depth decoding, network image ∥ empty-table check and point
sampling, the collision filter's voxel grid ∥ the network): the same grasps, sooner on two or more cores.

Example::

    predictor = GraspPredictor.from_checkpoint()            # the shipped edgegrasp_small.pt
    grasps = predictor.predict("color.png", "depth.png", "meta.mat", mask="workspace_mask.png")
    grasps_base = grasps.transformed(T_base_cam)            # hand-eye calibration, see docs/frames.md
"""

from __future__ import annotations

import hashlib
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from edgegrasp.data.frame import RGBDFrame
from edgegrasp.data.images import read_rgb
from edgegrasp.data.meta import resolve_depth_scale
from edgegrasp.errors import DatasetError, EdgeGraspError, InputError
from edgegrasp.geometry.camera import CameraIntrinsics, check_depth_scale, depth_to_metres
from edgegrasp.geometry.support_plane import MIN_PLANE_POINTS, fit_dominant_plane, off_plane_share_image
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import shipped_gripper_name
from edgegrasp.grasp.table_lift import lift_clear_of_plane
from edgegrasp.models.checkpoint import load_checkpoint
from edgegrasp.models.decode import decode_grasps
from edgegrasp.models.edgegrasp import EdgeGrasp
from edgegrasp.models.inputs import PreparedFrame, collate_inputs, network_image, prepare_frame
from edgegrasp.predict.checkpoint import resolve_checkpoint, resolve_device
from edgegrasp.predict.config import (
    DEFAULT_DEPTH_SCALE,
    PREDICTOR_DEFAULTS_KEY,
    EmptyWorkspaceError,
    PredictorConfig,
    WorkspaceBox,
    check_recommended,
    for_frame,
    grasp_settings,
    resolve_recommended,
)
from edgegrasp.predict.inputs import (
    FrameInputs,
    check_intrinsics,
    field_values,
    load_depth_raw,
    load_intrinsics,
    load_mask,
    load_rgb,
    takes_frame_inputs,
)
from edgegrasp.predict.postprocess import frame_collision_detector, postprocess_grasps
from edgegrasp.runtime.allocator import keep_freed_memory
from edgegrasp.utils.background import BackgroundCall
from edgegrasp.utils.npy import read_npy

log = logging.getLogger(__name__)


class PredictionError(EdgeGraspError):
    """The network failed on a frame that passed validation (e.g. out of GPU memory)."""


@dataclass(frozen=True)
class PredictionTimings:
    """Wall-clock seconds of the stages of the last :meth:`GraspPredictor.predict_frames` call."""

    prepare_s: float = 0.0
    """The empty-table check, the point sampling and the network inputs (with the network images made
    beside them)."""
    forward_s: float = 0.0
    """The network and the grasp decoding (with the collision filter's voxel grid built beside them)."""
    postprocess_s: float = 0.0
    """Fitting to the gripper, the collision filter, NMS and top-k, every frame."""

    @property
    def total_s(self) -> float:
        """The three stages together."""
        return self.prepare_s + self.forward_s + self.postprocess_s


class GraspPredictor:
    """Grasps for camera frames with one loaded model.

    Args:
        model: an :class:`EdgeGrasp` network (any variant / size); it is put on ``device`` and made ready
            for inference by :meth:`EdgeGrasp.prepare_for_inference` (eval mode, and the model's own choice
            of memory layout: the same grasps, sooner on the CPU).
        device: ``"cpu"``, ``"cuda"``, ``"cuda:N"`` or ``"auto"``.
        config: post-processing settings; those left at None that a checkpoint may recommend
            (``depth_preference``) take ``recommended``'s value, else the package default.
        recommended: the settings the checkpoint recommends (its ``predictor_defaults``; {} for none).
    """

    def __init__(self, model: EdgeGrasp, device: str | torch.device = "cpu",
                 config: PredictorConfig | None = None, recommended: dict | None = None) -> None:
        if not isinstance(model, EdgeGrasp):
            raise InputError("GraspPredictor: expected an edgegrasp EdgeGrasp model, got "
                             f"{type(model).__name__}")
        self.device = resolve_device(device)
        if self.device.type == "cpu":
            keep_freed_memory()  # the same grasps, ~25 % sooner: no fresh page faults per call
        self.model = model.to(self.device).prepare_for_inference()
        self.recommended = check_recommended(recommended, "GraspPredictor")
        self.config = resolve_recommended(config or PredictorConfig(), self.recommended)
        self.checkpoint_path: Path | None = None
        self.last_timings = PredictionTimings()

    @classmethod
    def from_checkpoint(cls, path: str | Path | None = None, device: str | torch.device = "cpu",
                        config: PredictorConfig | None = None) -> GraspPredictor:
        """Load a checkpoint written by ``edgegrasp train`` (None = the shipped ``edgegrasp_small.pt``).

        Raises:
            CheckpointNotShippedError: no path given and the default checkpoint is not installed.
            FileNotFoundError: the file does not exist.
            InputError: the file is not an edgegrasp checkpoint.
        """
        ckpt = resolve_checkpoint(path)
        dev = resolve_device(device)
        try:
            model, payload = load_checkpoint(ckpt, map_location=dev)
        except (EdgeGraspError, FileNotFoundError):
            raise
        except Exception as exc:  # torch.load / pickle / state-dict errors: name the file, not torch
            first = str(exc).splitlines()[0] if str(exc) else ""
            raise InputError(f"{ckpt}: cannot be loaded as an edgegrasp checkpoint "
                             f"({type(exc).__name__}: {first})") from exc
        recommended = check_recommended(payload.get(PREDICTOR_DEFAULTS_KEY), str(ckpt))
        predictor = cls(model, dev, config, recommended)
        predictor.checkpoint_path = ckpt
        return predictor

    def weights_sha256(self) -> str:
        """SHA-256 of the model's weights and buffers (names, dtypes, shapes and bytes, on the CPU).

        The same network gives the same hash wherever its checkpoint lies; a retrained one another.
        """
        digest = hashlib.sha256()
        for name, tensor in self.model.state_dict().items():
            t = tensor.detach().cpu().contiguous()
            digest.update(f"{name}:{t.dtype}:{tuple(t.shape)};".encode())
            digest.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
        return digest.hexdigest()

    def with_config(self, **changes) -> GraspPredictor:
        """A predictor sharing this model with some settings changed (``top_k=10``, ...).

        ``gripper`` may be a :class:`GripperSpec`, a shipped name (``"franka_hand"``) or a spec file: see
        :meth:`PredictorConfig.with_gripper` (the collision filter's approach box follows it unless
        ``collision_approach_dist`` is given too).
        """
        config = self.config
        if "gripper" in changes:
            config = config.with_gripper(changes.pop("gripper"))
        other = GraspPredictor(self.model, self.device, replace(config, **changes), self.recommended)
        other.checkpoint_path = self.checkpoint_path
        return other

    # ------------------------------------------------------------------ inputs
    @takes_frame_inputs
    def make_frame(self, inputs: FrameInputs) -> RGBDFrame:
        """Validate the inputs of :meth:`predict` and build the frame (depth in metres, mask combined).

        Takes the arguments of :class:`FrameInputs`: ``(rgb, depth, intrinsics, mask=None,
        workspace=None, depth_scale=None, target=None)``.

        Raises:
            DatasetError: a file is missing or unreadable (the message names it).
            InputError: sizes disagree, depth in the wrong unit, NaN / negative depth, intrinsics of
                another image, a ``depth_scale`` that contradicts the meta file's ``factor_depth``
                (:class:`EmptyWorkspaceError` when the workspace leaves no depth pixel).
        """
        rgb, depth, intrinsics, mask, workspace, depth_scale, target = field_values(inputs)
        if depth_scale is not None:
            depth_scale = check_depth_scale(depth_scale)  # "1000": a named error, not numpy's TypeError
        colour_job = BackgroundCall(load_rgb, rgb, inline=not self.config.parallel_numpy)
        try:
            raw, depth_name = load_depth_raw(depth)
        finally:  # the colour image's error first where both fail, as when they were read in turn
            colour = colour_job.result()
        if raw.ndim != 2:
            raise InputError(f"{depth_name}: expected a single-channel (H, W) depth image, "
                             f"got shape {raw.shape}")
        if raw.shape != colour.shape[:2]:
            raise InputError(
                f"rgb is {colour.shape[1]}x{colour.shape[0]} (W x H) but {depth_name} is "
                f"{raw.shape[1]}x{raw.shape[0]}; align the depth to the colour image first"
            )
        shape = (int(raw.shape[0]), int(raw.shape[1]))
        k = load_intrinsics(intrinsics, width=shape[1], height=shape[0])
        check_intrinsics(k, shape, self.config.principal_point_tolerance, f"depth image {depth_name}")
        scale = resolve_depth_scale(depth_scale, intrinsics, DEFAULT_DEPTH_SCALE)
        if depth_scale is None and scale != DEFAULT_DEPTH_SCALE:
            log.info("depth scale %g units per metre: factor_depth of %s", scale, intrinsics)
        depth_m = depth_to_metres(raw, scale, name=depth_name, warn=True)
        if not (depth_m > 0).any():
            raise EmptyWorkspaceError(f"{depth_name}: no pixel has a depth reading (all zero)")
        workspace_mask = load_mask(mask, shape)
        if workspace is not None:
            box = workspace.mask(depth_m, k)
            workspace_mask = box if workspace_mask is None else workspace_mask & box
        frame = RGBDFrame(rgb=colour, depth=depth_m, intrinsics=k, mask=workspace_mask,
                          target=load_mask(target, shape, "target mask"))
        if not frame.valid_mask().any():
            raise EmptyWorkspaceError(
                "the workspace (mask and/or box) contains no pixel with a depth reading; nothing to grasp"
            )
        check_target(frame)
        return frame

    def make_cloud_frame(self, points: np.ndarray | str | Path, colors: np.ndarray | str | Path | None = None,
                         mask: np.ndarray | str | Path | None = None,
                         intrinsics: CameraIntrinsics | np.ndarray | str | Path | None = None,
                         workspace: WorkspaceBox | None = None,
                         target: np.ndarray | str | Path | None = None) -> RGBDFrame:
        """Validate an organized point cloud and build the frame :meth:`predict_cloud` answers.

        Args:
            points: (H, W, 3) points, metres, camera frame (x right, y down, z forward), or its ``.npy``;
                NaN or z ≤ 0 = no reading (as ROS ``PointCloud2`` and the RealSense SDK mark them).
            colors: optional (H, W, 3) colours (uint8, or floats in [0, 1]) or a colour image file; without
                them the network sees a grey image (and its grasps are worse: a warning is logged).
            mask: optional (H, W) workspace mask (nonzero = inside), or its image file.
            intrinsics: the camera's (as for :meth:`predict`); None = recovered from the cloud's grid
                (:func:`~edgegrasp.geometry.cloud.intrinsics_from_cloud`).
            workspace: optional box the grasped points must lie in.
            target: optional (H, W) mask of the object(s) to grasp (as for :meth:`predict`).
        Raises:
            InputError: not an (H, W, 3) cloud, infinite values, colours or mask of another shape, points
                that are not a camera-frame grid (under the given or the recovered intrinsics), and every
                error of :meth:`make_frame` (depth in millimetres, an empty workspace, ...).
        """
        from edgegrasp.geometry.cloud import (
            check_cloud,
            check_cloud_grid,
            cloud_colours,
            cloud_depth,
            intrinsics_from_cloud,
        )

        if isinstance(points, (str, Path)):
            path = Path(points)
            if not path.is_file():
                raise DatasetError(f"cloud file not found: {path}")
            points = read_npy(path, DatasetError, "an (H, W, 3) organized point cloud")
        p = check_cloud(points)
        shape = (int(p.shape[0]), int(p.shape[1]))
        if intrinsics is None:
            k = intrinsics_from_cloud(p)
        else:
            k = load_intrinsics(intrinsics, width=shape[1], height=shape[0])
            check_intrinsics(k, shape, self.config.principal_point_tolerance, "cloud")
            check_cloud_grid(p, k)
        if colors is None:
            log.warning("cloud without colours: the network sees a grey image, and its grasps are worse than "
                        "with the camera's colour image")
            rgb = np.full((*shape, 3), 128, np.uint8)
        elif isinstance(colors, (str, Path)):
            rgb = read_rgb(colors)
        else:
            rgb = cloud_colours(colors, shape)
        return self.make_frame(rgb, cloud_depth(p), k, mask=mask, workspace=workspace, depth_scale=1.0,
                               target=target)

    def predict_cloud(self, points: np.ndarray | str | Path, colors: np.ndarray | str | Path | None = None,
                      mask: np.ndarray | str | Path | None = None,
                      intrinsics: CameraIntrinsics | np.ndarray | str | Path | None = None,
                      workspace: WorkspaceBox | None = None,
                      target: np.ndarray | str | Path | None = None) -> GraspSet:
        """Grasps for an organized point cloud (arguments of :meth:`make_cloud_frame`), camera frame,
        metres, sorted by descending score: the grasps :meth:`predict` gives for the depth image the cloud
        was made from."""
        return self.predict_frame(self.make_cloud_frame(points, colors, mask, intrinsics, workspace, target))

    # ------------------------------------------------------------------ prediction
    @takes_frame_inputs
    def predict(self, inputs: FrameInputs) -> GraspSet:
        """Grasps for one frame, camera frame, metres, sorted by descending score.

        Takes the arguments of :class:`FrameInputs` (documented there): ``(rgb, depth, intrinsics,
        mask=None, workspace=None, depth_scale=None, target=None)``; they are validated by
        :meth:`make_frame`.

        Returns:
            GraspSet (empty, with a logged warning, when the model finds no graspable point).
        """
        return self.predict_frame(self.make_frame(*field_values(inputs)))

    def predict_frame(self, frame: RGBDFrame) -> GraspSet:
        """Grasps for one validated frame (its ``mask`` is the workspace; its ``target``, if any, the pixels
        whose grasps are returned)."""
        return self.predict_frames([frame])[0]

    def predict_frames(self, frames: Sequence[RGBDFrame]) -> list[GraspSet]:
        """Grasps for several frames in one batched forward pass (one ``GraspSet`` per frame).

        A frame whose workspace is an empty table (``PredictorConfig.empty_scene_fraction``) gets an empty
        set and a logged warning, without running the network.
        """
        if not frames:
            return []
        for i, frame in enumerate(frames):
            if not isinstance(frame, RGBDFrame):
                raise InputError(f"predict_frames: item {i} is a {type(frame).__name__}, not an RGBDFrame")
            # no second warning for a frame from make_frame, which warned already
            check_intrinsics(frame.intrinsics, frame.shape, self.config.principal_point_tolerance,
                             f"frame {i}", warn=False)
            if not frame.valid_mask().any():
                raise EmptyWorkspaceError(f"frame {i}: no pixel with a depth reading inside the workspace")
            check_target(frame, f"frame {i}: ")
        t0 = time.perf_counter()
        # the network image needs only the frame: made beside the empty-table check and the point sampling
        images = ([BackgroundCall(network_image, f, self.model.cfg.input) for f in frames]
                  if self.config.parallel_numpy else [None] * len(frames))
        try:
            occupied = [i for i, frame in enumerate(frames) if not self._is_empty_table(frame, i)]
            results = dict.fromkeys(range(len(frames)), GraspSet.empty())
            check_s = time.perf_counter() - t0
            if occupied:
                results.update(zip(occupied, self._predict_occupied(
                    [frames[i] for i in occupied], occupied, [images[i] for i in occupied])))
            else:
                self.last_timings = PredictionTimings()
        finally:
            for job in images:  # no thread outlives the call (the empty tables' images are not used)
                if job is not None:
                    job.wait()
        self.last_timings = replace(self.last_timings, prepare_s=self.last_timings.prepare_s + check_s)
        return [results[i] for i in range(len(frames))]

    def _predict_occupied(self, frames: Sequence[RGBDFrame], indices: Sequence[int],
                          images: Sequence[BackgroundCall[np.ndarray] | None]) -> list[GraspSet]:
        """The network and post-processing for validated frames (``indices``: their places, for messages;
        ``images``: their network images, being made in a second thread, or None: made here)."""
        t0 = time.perf_counter()
        # a fresh generator per frame: a frame's grasps do not depend on its place in the batch
        prepared = [prepare_frame(f, self.model.cfg.input, np.random.default_rng(self.config.sampling_seed),
                                  image=None if job is None else job.result())
                    for f, job in zip(frames, images)]
        inputs = collate_inputs(prepared).to(self.device)
        seed_mask = self._target_seed_mask(frames, prepared)
        # the collision filter's voxel grid needs only the frame: built beside the network
        detectors = ([BackgroundCall(frame_collision_detector, f, self.config) for f in frames]
                     if self.config.parallel_numpy else [])
        t1 = time.perf_counter()
        try:
            with torch.inference_mode():
                seeds, outputs = self.model(inputs, seed_mask=seed_mask)
                decoded = decode_grasps(seeds, outputs, self.model.cfg.heads, self.config.depth_preference)
        except RuntimeError as exc:  # out of memory, device errors: a named error instead of torch's
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise PredictionError(
                f"the model failed on {len(frames)} frame(s) of {frames[0].shape[1]}x{frames[0].shape[0]} px "
                f"with {self.model.cfg.input.num_points} points each on {self.device}: {first}"
            ) from exc
        finally:
            for job in detectors:  # no thread outlives the call, errors or not
                job.wait()
        scenes = [job.result() for job in detectors] or [None] * len(frames)
        t2 = time.perf_counter()
        results = []
        for i, frame, grasps, scene in zip(indices, frames, decoded, scenes):
            if frame.target is not None and len(grasps):  # before top-k: the best grasps *on the target*
                grasps = grasps[frame.on_target(grasps.translations)]
                if len(grasps) == 0:
                    log.warning("frame %d: no graspable point of the model lies on the target (%d pixels); "
                                "returning no grasps", i, int(frame.target_mask().sum()))
                    results.append(GraspSet.empty())
                    continue
            if len(grasps) == 0:
                log.warning("frame %d: the model found no graspable point in the workspace (%d points); "
                            "returning no grasps", i, int(frame.valid_mask().sum()))
                results.append(GraspSet.empty())
                continue
            if self.config.lift_above_plane is not None:
                grasps = self._lifted_above_plane(grasps, frame)
            config = for_frame(self.config, frame.target is not None)
            if config.parallel_numpy:
                out = postprocess_grasps(grasps, scene, config, workers=torch.get_num_threads())
            else:  # the filter is built here, from the cloud, only for frames with grasps
                out = postprocess_grasps(grasps, frame.point_cloud(), config)
            if len(out) == 0:
                log.warning("frame %d: all %d predicted grasps collide with the scene; returning no grasps",
                            i, len(grasps))
            results.append(out)
        self.last_timings = PredictionTimings(t1 - t0, t2 - t1, time.perf_counter() - t2)
        return results

    def _target_seed_mask(self, frames: Sequence[RGBDFrame],
                          prepared: Sequence[PreparedFrame]) -> torch.Tensor | None:
        """(B, N) bool on the device: the network points on each frame's target (every point of a frame
        without one), for ``PredictorConfig.seeds_on_target``; None when it is off or no frame has a target.
        A frame whose target holds none of its sampled points keeps them all (its grasps are then
        filtered to the target as without the setting)."""
        if not self.config.seeds_on_target or all(f.target is None for f in frames):
            return None
        rows = []
        for frame, inputs in zip(frames, prepared):
            on = np.ones(len(inputs.points), bool)
            if frame.target is not None:
                pixels = inputs.source_pixels
                on = frame.target_mask()[pixels[:, 0], pixels[:, 1]]
                on = on if on.any() else np.ones(len(on), bool)
            rows.append(on)
        return torch.from_numpy(np.stack(rows)).to(self.device)

    def _lifted_above_plane(self, grasps: GraspSet, frame: RGBDFrame) -> GraspSet:
        """``PredictorConfig.lift_above_plane``: the grasps lifted clear of the workspace cloud's dominant
        plane (RANSAC, seeded with ``sampling_seed``; ``grasp.table_lift``); as they are with < 3 points."""
        points = frame.point_cloud()
        if len(points) < MIN_PLANE_POINTS:
            return grasps
        plane = fit_dominant_plane(points, seed=self.config.sampling_seed)  # its normal faces the camera
        return lift_clear_of_plane(grasps, plane.normal, plane.offset, self.config.gripper,
                                   self.config.lift_above_plane)

    def _is_empty_table(self, frame: RGBDFrame, index: int) -> bool:
        """Whether the frame's workspace is one plane with (almost) nothing on it (logged when so)."""
        cfg = self.config
        if cfg.empty_scene_fraction is None:
            return False
        valid, k = frame.valid_mask(), frame.intrinsics
        share = off_plane_share_image(frame.depth, valid, k.fx, k.fy, k.cx, k.cy, cfg.empty_scene_height,
                                      seed=cfg.sampling_seed)
        if share >= cfg.empty_scene_fraction:
            return False
        log.warning(
            "frame %d: no object in the workspace: %.3f %% of its %d points stand more than %.1f cm off its "
            "dominant plane (local median; an object needs %.2f %%); returning no grasps (PredictorConfig("
            "empty_scene_fraction=None) or --no-empty-check turns this off)",
            index, 100 * share, int(valid.sum()), 100 * cfg.empty_scene_height,
            100 * cfg.empty_scene_fraction,
        )
        return True

    def __repr__(self) -> str:
        cfg = self.model.cfg
        return (f"GraspPredictor({cfg.variant}_{cfg.size} on {self.device}, "
                f"checkpoint={self.checkpoint_path}, top_k={self.config.top_k})")


def check_target(frame: RGBDFrame, where: str = "") -> None:
    """Raise :class:`EmptyWorkspaceError` when the frame has a target with no valid pixel in the workspace
    (``where``: the message's prefix)."""
    if frame.target is not None and not frame.target_mask().any():
        raise EmptyWorkspaceError(f"{where}the target mask has no pixel with a depth reading inside the "
                                  "workspace; nothing of the target to grasp")


def run_info(predictor: GraspPredictor) -> dict:
    """Provenance written next to outputs: checkpoint, model, device and every setting that decides the
    grasps (``predict.config.grasp_settings``, as a dump records them)."""
    return {
        "checkpoint": str(predictor.checkpoint_path) if predictor.checkpoint_path else None,
        "model": f"{predictor.model.cfg.variant}_{predictor.model.cfg.size}",
        "device": str(predictor.device),
        "gripper": shipped_gripper_name(predictor.config.gripper),
        "predictor": grasp_settings(predictor.config),
    }


__all__ = [
    "GraspPredictor",
    "PredictionError",
    "PredictionTimings",
    "run_info",
]
