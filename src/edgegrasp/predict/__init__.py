"""Prediction: one RGB-D frame (files or arrays) → grasps (camera frame, metres) → files.

One module per concept:

- :mod:`~edgegrasp.predict.predictor`: :class:`GraspPredictor`, the model loaded once and run on frames,
  and ``run_info`` (the provenance written next to outputs);
- :mod:`~edgegrasp.predict.config`: :class:`PredictorConfig` (its settings, no torch), :class:`WorkspaceBox`;
- :mod:`~edgegrasp.predict.inputs`: the frame's files or arrays → checked arrays and intrinsics
  (:class:`FrameInputs`: the arguments of ``predict`` / ``make_frame``);
- :mod:`~edgegrasp.predict.checkpoint`: which checkpoint (the shipped default) and which device;
- :mod:`~edgegrasp.predict.postprocess`: decoded grasps → gripper fit, collision filter, NMS, top-k;
- :mod:`~edgegrasp.predict.outputs`: the four files of one frame (``grasps.npy`` / ``.json``,
  ``overlay.png``, ``scene.glb``) and the printed table;
- :mod:`~edgegrasp.predict.single_frame`: one frame's files → its grasps and four files
  (``edgegrasp predict``);
- :mod:`~edgegrasp.predict.dump`: every frame of a dataset split in graspnetAPI's dump layout;
- :mod:`~edgegrasp.predict.demo`: the shipped checkpoint on the bundled sample frame, with its AP;
- :mod:`~edgegrasp.predict.watch`: a camera loop, every frame folder arriving in a folder.

The names below are loaded on first access, so that ``edgegrasp.predict.config`` (which the command line
reads for its defaults) stays free of torch.
"""

from __future__ import annotations

import importlib

_LAZY = {
    "GraspPredictor": "edgegrasp.predict.predictor",
    "PredictionError": "edgegrasp.predict.predictor",
    "PredictionTimings": "edgegrasp.predict.predictor",
    "run_info": "edgegrasp.predict.predictor",
    "PredictorConfig": "edgegrasp.predict.config",
    "WorkspaceBox": "edgegrasp.predict.config",
    "EmptyWorkspaceError": "edgegrasp.predict.config",
    "FrameInputs": "edgegrasp.predict.inputs",
    "CheckpointNotShippedError": "edgegrasp.predict.checkpoint",
    "default_checkpoint_path": "edgegrasp.predict.checkpoint",
    "resolve_checkpoint": "edgegrasp.predict.checkpoint",
    "resolve_device": "edgegrasp.predict.checkpoint",
    "postprocess_grasps": "edgegrasp.predict.postprocess",
    "PredictionFiles": "edgegrasp.predict.outputs",
    "write_prediction": "edgegrasp.predict.outputs",
    "format_grasps": "edgegrasp.predict.outputs",
    "SingleFrameResult": "edgegrasp.predict.single_frame",
    "predict_single_frame": "edgegrasp.predict.single_frame",
    "dump_split": "edgegrasp.predict.dump",
    "run_demo": "edgegrasp.predict.demo",
    "watch_folder": "edgegrasp.predict.watch",
}
"""Public name → the module that defines it (imported on first access)."""


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'edgegrasp.predict' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])


__all__ = sorted(_LAZY)
