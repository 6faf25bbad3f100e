"""The EdgeGrasp network (paper section IV), its baselines and ablations.

Public names: :func:`create_model` / :func:`build_model` (registry name or config → network),
:func:`model_config` / :func:`load_model_config`, :func:`list_models`, :class:`EdgeGraspConfig`,
:class:`ModelInputs`, :func:`prepare_frame`, :func:`collate_inputs`, :func:`decode_grasps`,
:func:`save_checkpoint`, :func:`load_checkpoint`.
"""

from edgegrasp.models.build import build_model, create_model
from edgegrasp.models.checkpoint import load_checkpoint, save_checkpoint
from edgegrasp.models.config import EdgeGraspConfig
from edgegrasp.models.decode import decode_grasps
from edgegrasp.models.edgegrasp import EdgeGrasp, GraspOutputs, SeedOutputs
from edgegrasp.models.inputs import ModelInputs, collate_inputs, prepare_frame
from edgegrasp.models.registry import list_models, load_model_config, model_config

__all__ = [
    "EdgeGrasp",
    "EdgeGraspConfig",
    "GraspOutputs",
    "ModelInputs",
    "SeedOutputs",
    "build_model",
    "collate_inputs",
    "create_model",
    "decode_grasps",
    "list_models",
    "load_checkpoint",
    "load_model_config",
    "model_config",
    "prepare_frame",
    "save_checkpoint",
]
