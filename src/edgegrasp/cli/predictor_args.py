"""Command-line options shared by ``predict``, ``serve``, ``dump``, ``demo`` and ``simgrasp``: checkpoint,
device, gripper, filters.

torch and the model are imported only when a command runs, so that ``edgegrasp --help`` stays fast.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING

from edgegrasp.grasp.collision import COLLISION_THRESH
from edgegrasp.grasp.gripper import SHIPPED_GRIPPERS
from edgegrasp.grasp.nms import NMS_ROTATION_THRESH, NMS_TRANSLATION_THRESH
from edgegrasp.predict.config import (
    DEFAULT_DEPTH_PREFERENCE,
    DEFAULT_TOP_K,
    EMPTY_SCENE_FRACTION,
    EMPTY_SCENE_HEIGHT,
    PAPER_DEPTH_PREFERENCE,
    TARGET_NMS_ROTATION_THRESH,
    TARGET_NMS_TRANSLATION_THRESH,
    PredictorConfig,
)

if TYPE_CHECKING:
    from edgegrasp.predict.predictor import GraspPredictor

ALL_GRASPS = 0
"""``--top-k 0`` keeps every grasp."""


def add_predictor_arguments(parser: argparse.ArgumentParser, top_k: int = DEFAULT_TOP_K,
                            collision_thresh: float = COLLISION_THRESH) -> None:
    """``--checkpoint``, ``--device``, ``--gripper``, ``--top-k``, ``--collision-thresh``, ``--no-nms``,
    ``--no-empty-check``, ``--depth-preference``, ``--filter-clearance``, ``--lift-above-plane``,
    ``--no-target-seeds``, ``--threads``, ``--serial-numpy``."""
    parser.add_argument("--checkpoint", type=Path, default=None,
                        help="model checkpoint (default: the shipped edgegrasp_small.pt)")
    parser.add_argument("--device", default="cpu", help="cpu, cuda, cuda:N or auto (default: cpu)")
    parser.add_argument("--gripper", default="graspnet", metavar="NAME|FILE",
                        help=f"your gripper: a shipped spec ({', '.join(SHIPPED_GRIPPERS)}) or a YAML file "
                             "of the six GripperSpec fields, metres; grasps wider than its opening are "
                             "dropped and the collision filter uses its fingers (default: graspnet, "
                             "GraspNet's box gripper, 0.10 m)")
    parser.add_argument("--top-k", type=int, default=top_k,
                        help=f"grasps kept per frame after NMS, {ALL_GRASPS} = all (default: {top_k})")
    parser.add_argument("--collision-thresh", type=float, default=collision_thresh,
                        help="drop grasps whose gripper overlaps the scene cloud by more than this fraction "
                             f"of its voxels; negative = no collision filter (default: {collision_thresh:g})")
    parser.add_argument("--no-nms", action="store_true", help="skip grasp NMS (3 cm, 30 degrees)")
    _add_nms_options(parser, "", "", NMS_TRANSLATION_THRESH, NMS_ROTATION_THRESH, ", GraspNet's")
    parser.add_argument("--no-empty-check", action="store_true",
                        help="predict even when the workspace looks like an empty table (fewer than "
                             f"{100 * EMPTY_SCENE_FRACTION:g} %% of its pixels more than "
                             f"{100 * EMPTY_SCENE_HEIGHT:g} cm off its dominant plane, local median); "
                             "default: no grasps")
    parser.add_argument("--depth-preference", type=float, default=None, metavar="R",
                        help="per seed, take the deepest approach depth whose score is at least R x the "
                             f"seed's best (deeper fingers hold better); {PAPER_DEPTH_PREFERENCE:g} = the "
                             "best bin, as the paper (default: the checkpoint's recommended R, else "
                             f"{DEFAULT_DEPTH_PREFERENCE:g})")
    parser.add_argument("--filter-clearance", type=float, default=0.0, metavar="M",
                        help="the collision filter also counts scene points up to M metres outside the "
                             "gripper's boxes (default: 0, GSNet's boxes)")
    parser.add_argument("--lift-above-plane", type=float, default=None, metavar="M",
                        help="give grasps whose fingers would come closer than M metres to the workspace's "
                             "dominant plane (the table) the shallower depth that clears it, before the "
                             "collision filter (flat objects; default: off)")
    _add_nms_options(parser, "target-", "with a target mask: ", TARGET_NMS_TRANSLATION_THRESH,
                     TARGET_NMS_ROTATION_THRESH, ", half GraspNet's: its 3 cm cells leave a handful of "
                     "grasps on one object")
    parser.add_argument("--no-target-seeds", action="store_true",
                        help="with a target mask: sample the network's seeds over the whole workspace and "
                             "keep the grasps on the target afterwards (default: every seed on the target, "
                             "the whole workspace still seen)")
    parser.add_argument("--threads", type=int, default=None,
                        help="torch CPU threads (default: torch's; 1 is often faster on a busy machine)")
    parser.add_argument("--serial-numpy", action="store_true",
                        help="keep a frame's numpy work in one thread (default: the colour image, the "
                             "network image and the collision filter's voxel grid are made in a second "
                             "thread, beside the depth image, the point sampling and the network, and the "
                             "filter's KD-tree queries use --threads; the grasps are the same)")


def _add_nms_options(parser: argparse.ArgumentParser, prefix: str, when: str, translation: float,
                     rotation: float, why: str) -> None:
    """``--{prefix}nms-translation M`` and ``--{prefix}nms-rotation-deg A`` (not given: None, the
    ``PredictorConfig`` default ``translation`` m / ``rotation`` rad, shown in the help)."""
    parser.add_argument(f"--{prefix}nms-translation", type=float, default=None, metavar="M",
                        help=f"{when}NMS distance between grasp centres, m (default {translation:g}{why})")
    parser.add_argument(f"--{prefix}nms-rotation-deg", type=float, default=None, metavar="A",
                        help=f"{when}NMS angle between grasp rotations, degrees (default "
                             f"{math.degrees(rotation):g}{why})")


def predictor_option_names() -> tuple[str, ...]:
    """The ``argparse`` names (dests) of :func:`add_predictor_arguments`' options, in their order."""
    parser = argparse.ArgumentParser(add_help=False)
    add_predictor_arguments(parser)
    return tuple(vars(parser.parse_args([])))


def predictor_config(args: argparse.Namespace) -> PredictorConfig:
    """The ``PredictorConfig`` that the shared options describe."""
    if args.top_k < 0:
        raise ValueError(f"--top-k must be ≥ 0 (0 = all), got {args.top_k}")
    return PredictorConfig(
        top_k=None if args.top_k == ALL_GRASPS else args.top_k,
        nms=not args.no_nms,
        collision_thresh=None if args.collision_thresh < 0 else args.collision_thresh,
        empty_scene_fraction=None if args.no_empty_check else EMPTY_SCENE_FRACTION,
        depth_preference=args.depth_preference,
        collision_clearance=args.filter_clearance,
        lift_above_plane=args.lift_above_plane,
        seeds_on_target=not args.no_target_seeds,
        **_nms_given(args, ""),
        **_nms_given(args, "target_"),
        parallel_numpy=not args.serial_numpy,
    ).with_gripper(getattr(args, "gripper", "graspnet"))


def _nms_given(args: argparse.Namespace, prefix: str) -> dict:
    """The ``{prefix}nms_*_thresh`` settings given on the command line (radians from the degrees); those not
    given keep ``PredictorConfig``'s defaults exactly (no degree round trip)."""
    given = {}
    if getattr(args, f"{prefix}nms_translation") is not None:
        given[f"{prefix}nms_translation_thresh"] = getattr(args, f"{prefix}nms_translation")
    if getattr(args, f"{prefix}nms_rotation_deg") is not None:
        given[f"{prefix}nms_rotation_thresh"] = math.radians(getattr(args, f"{prefix}nms_rotation_deg"))
    return given


def predictor_from_args(args: argparse.Namespace) -> GraspPredictor:
    """Load the checkpoint that the options name, with their settings (and set ``--threads``)."""
    import torch

    from edgegrasp.predict.predictor import GraspPredictor

    if args.threads is not None:
        if args.threads < 1:
            raise ValueError(f"--threads must be ≥ 1, got {args.threads}")
        torch.set_num_threads(args.threads)
    return GraspPredictor.from_checkpoint(args.checkpoint, device=args.device, config=predictor_config(args))
