"""``edgegrasp simgrasp``: grasps executed in pybullet — clutter removal (paper Table IV) and ordered
grasping (Table V) on a dataset's scenes.

Example::

    edgegrasp simgrasp --dataset DATA --split test_novel --predictor oracle --out sim_oracle
    edgegrasp simgrasp --dataset DATA --scenes 190-192 --checkpoint run/best.pt --out sim_model
    edgegrasp simgrasp --dataset DATA --split test_novel --order random --out sim_ordered
"""

from __future__ import annotations

import argparse
from pathlib import Path

from edgegrasp.cli.predictor_args import add_predictor_arguments, predictor_from_args
from edgegrasp.cli.runtime_args import add_executor_arguments, executor_from_args
from edgegrasp.grasp.collision import COLLISION_VOXEL_SIZE
from edgegrasp.grasp.gripper import resolve_gripper
from edgegrasp.sim.episode import COLLISION_FALLBACKS
from edgegrasp.sim.predictors import PREDICTOR_NAMES
from edgegrasp.sim.runner import PREDICTOR_SETTINGS_KEY
from edgegrasp.utils.outputs import check_output_dir

HELP = "execute predicted grasps in pybullet (clutter removal / ordered grasping, SR and CR)"
DESCRIPTION = (
    "Load each scene's objects into pybullet, render the camera frame (synth's renderer and "
    "depth noise), predict, execute the best collision-free grasp with a free-floating "
    "parallel-jaw gripper (approach, close, lift 15 cm, hold, shake), remove what was lifted, "
    "repeat. Writes OUT/report.md (paper Tables IV/V layout), OUT/report.json, "
    "OUT/contact_sheet.png and one JSON per scene (rerun the command to resume)."
)

RULE_OFF = "none"
"""A rule's value that turns it off, even under ``--rules recommended`` (``--lift-above-table none``,
``--stability-model none``, …)."""
RULE_FIELDS = {"max_approach_deg": "max_approach_deg", "collision_clearance": "collision_clearance",
               "occlusion_depth": "occlusion_depth", "max_contact_angle_deg": "max_contact_angle_deg",
               "vertical_within_deg": "vertical_within_deg", "square_within_deg": "square_within_deg",
               "centre_between_fingers": "centre_max_shift",
               "centre_across_view_deg": "centre_across_view_deg",
               "lift_above_table": "table_margin", "lift_turn_within_deg": "lift_turn_within_deg",
               "stability_model": "stability_model", "open_wide": "open_extra"}
"""The rules that take a value or ``none`` (option dest → ``EpisodeConfig`` field); not given, each is its
``RECOMMENDED_RULES`` value under ``--rules recommended`` and the field's default otherwise."""
OFF_VALUE = {"collision_clearance": 0.0, "occlusion_depth": 0.0}
"""What ``none`` sets a rule to whose field is a length (0: off); every other rule's ``none`` is None."""


def _is_off(text: str) -> bool:
    """Whether an option's text turns its rule off (``none`` or ``off``, any case)."""
    return text.strip().lower() in (RULE_OFF, "off")


def float_or_off(text: str) -> float | str:
    """argparse type of a rule's value: a number, or ``none`` (:data:`RULE_OFF`)."""
    if _is_off(text):
        return RULE_OFF
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or '{RULE_OFF}', got {text!r}") from None


def path_or_off(text: str) -> Path | str:
    """argparse type of ``--stability-model``: a file, or ``none`` (:data:`RULE_OFF`)."""
    return RULE_OFF if _is_off(text) else Path(text)


SPLIT_CHOICES = ("test_seen", "test_similar", "test_novel", "test", "all", "train")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("simgrasp", help=HELP, description=DESCRIPTION)
    p.add_argument("--dataset", required=True, type=Path, help="dataset root (GraspNet layout with models/)")
    p.add_argument(
        "--split", default="test_novel", choices=SPLIT_CHOICES, help="scenes (default: test_novel)"
    )
    p.add_argument("--scenes", default=None, help="scene ids instead of the split's: '190-192,195'")
    p.add_argument("--max-scenes", type=int, default=None, help="only the first N scenes")
    p.add_argument("--camera", default="realsense", help="camera folder (default: realsense)")
    p.add_argument(
        "--predictor",
        choices=PREDICTOR_NAMES,
        default="model",
        help="model (--checkpoint), oracle (ground-truth label grasps) or random (default: model)",
    )
    p.add_argument(
        "--order",
        default=None,
        help="ordered grasping: object ids or names, comma-separated, or 'random' (default: clutter removal)",
    )
    p.add_argument("--seed", type=int, default=0, help="master seed (default 0)")
    p.add_argument(
        "--extra-attempts",
        type=int,
        default=2,
        help="clutter removal: attempts allowed beyond the number of objects (default 2)",
    )
    p.add_argument("--target-attempts", type=int, default=2, help="ordered: tries per target (default 2)")
    add_episode_rules(p)
    p.add_argument("--no-images", action="store_true", help="no attempt pictures or contact sheet")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--out", required=True, type=Path, help="output folder (resumable)")
    add_predictor_arguments(p)
    add_executor_arguments(p, "scene", workers=False)
    p.set_defaults(func=run)


def add_episode_rules(p: argparse.ArgumentParser) -> None:
    """The episode's grasp-choice rules (``EpisodeConfig``; all off by default: GSNet's choice)."""
    p.add_argument("--rules", choices=("none", "recommended"), default="none",
                   help="recommended: the rules chosen on the tuning scenes (--max-approach-deg 20 "
                        "--collision-clearance 0.005 --occlusion-depth 0.01 --lift-above-table 0.006 "
                        "--lift-turn-within-deg 20 --centre-between-fingers 0.02 --centre-across-view-deg "
                        "20, the shipped --stability-model; a rule also given keeps its value, 'none' "
                        "turns it off); none: each rule as given (default, GSNet's choice when none is)")
    p.add_argument("--max-approach-deg", type=float_or_off, default=None,
                   help="choose among the grasps within this angle of straight down while there are any "
                        "(gravity from the camera pose; default: the score order alone)")
    p.add_argument("--check-executed-opening", action="store_true",
                   help="the cloud check puts the fingers where the simulated gripper opens them (the width "
                        "plus its open margin; default: at the predicted width, GSNet's check)")
    p.add_argument("--collision-clearance", type=float_or_off, default=None, metavar="M",
                   help="safety margin of the cloud check, m: fingers thicker, taller and longer by M "
                        "(default 0)")
    p.add_argument("--collision-voxel", type=float, default=COLLISION_VOXEL_SIZE, metavar="M",
                   help=f"the cloud check's voxel, m (default {COLLISION_VOXEL_SIZE}, GSNet's)")
    p.add_argument("--occlusion-depth", type=float_or_off, default=None, metavar="M",
                   help="the cloud check counts the space up to M behind every observed point above the "
                        "table as occupied, m (default 0: the observed points alone)")
    p.add_argument("--collision-fallback", choices=COLLISION_FALLBACKS, default="first",
                   help="the grasp executed when every candidate collides in the cloud check: the "
                        "best-scoring one (first, the default) or the least occupied")
    p.add_argument("--max-contact-angle-deg", type=float_or_off, default=None, metavar="A",
                   help="examine the grasps with an observed contact within A of square to the closing "
                        "axis first, the others after them (grasp.contacts; default: off)")
    p.add_argument("--vertical-within-deg", type=float_or_off, default=None, metavar="A",
                   help="turn the grasps whose approach lies within A of straight down to approach straight "
                        "down (fingers horizontal) before the cloud check (default: off)")
    p.add_argument("--square-within-deg", type=float_or_off, default=None, metavar="A",
                   help="turn each grasp about its approach by up to A (5 degree steps) to where its "
                        "observed contact is most square, before the cloud check (default: off)")
    p.add_argument("--centre-between-fingers", type=float_or_off, default=None, metavar="M",
                   help="examine, just before each grasp, a copy moved along its closing axis (by at most M, "
                        "m) until the observed points between its fingers are centred (grasp.centring; "
                        "default: off)")
    p.add_argument("--centre-across-view-deg", type=float_or_off, default=None, metavar="A",
                   help="with --centre-between-fingers: centre only the grasps whose closing axis lies "
                        "within A of square to the camera ray (default: every grasp)")
    p.add_argument("--lift-above-table", type=float_or_off, default=None, metavar="M",
                   help="give the grasps whose fingers or palm would come closer than M (m) to the table "
                        "plane (from the camera pose) a shallower depth that clears it, before the cloud "
                        "check (grasp.table_lift; default: off)")
    p.add_argument("--lift-turn-within-deg", type=float_or_off, default=None, metavar="A",
                   help="with --lift-above-table: a grasp that no shallower depth clears and that approaches "
                        "within A of straight down is turned to approach straight down and lifted so "
                        "(flat objects; default: off)")
    p.add_argument("--open-wide", type=float_or_off, default=None, metavar="M",
                   help="execute the chosen grasp opened up to M (m) wider: the widest, in 5 mm steps, that "
                        "the cloud check passes (the fingers close until they touch; default: off)")
    add_episode_extras(p)


def add_episode_extras(p: argparse.ArgumentParser) -> None:
    """The episode options that are not grasp-choice rules: the oracle's exact candidates, the stability
    model file, execution labels."""
    p.add_argument("--oracle-candidates", type=int, default=50, metavar="K",
                   help="the oracle's best K label grasps are examined by the exact sweep (default 50, as "
                        "many as any predictor's candidates get the cloud check)")
    p.add_argument("--stability-model", type=path_or_off, default=None, metavar="JSON|none",
                   help="of the candidates the cloud check passes, execute the one this learned model "
                        "(scripts/fit_stability.py) gives the highest P(lifted), not the first by score; "
                        "'none': off even under --rules recommended, whose model fits the shipped checkpoint")
    p.add_argument("--label-candidates", type=int, default=0, metavar="K",
                   help="execution labels: at every attempt, execute up to K collision-free candidates "
                        "each from the attempt's state (the scene put back) and write their features and "
                        "outcomes to OUT/labels/ (default 0: off)")


def _scene_ids(args: argparse.Namespace) -> tuple[int, ...]:
    from edgegrasp.cli.eval import parse_scene_ids
    from edgegrasp.data.graspnet import GraspNetDataset

    if args.scenes is not None:
        ids = parse_scene_ids(args.scenes)
    else:
        dataset = GraspNetDataset(args.dataset, args.camera)
        on_disk = set(dataset.scenes_on_disk())
        ids = [i for i in dataset.scene_ids(args.split) if i in on_disk]
    if args.max_scenes is not None:
        if args.max_scenes < 1:
            raise ValueError(f"--max-scenes must be ≥ 1, got {args.max_scenes}")
        ids = ids[: args.max_scenes]
    return tuple(ids)


def _predictor(args: argparse.Namespace, gripper):
    """The grasp source ``--predictor`` names, for the simulated ``gripper`` (a ``SimGripperConfig``)."""
    from edgegrasp.data.graspnet import GraspNetDataset
    from edgegrasp.predict.predictor import run_info
    from edgegrasp.sim.predictors import ModelPredictor, OraclePredictor, RandomPredictor

    if args.predictor == "oracle":
        dataset = GraspNetDataset(args.dataset, args.camera)
        return OraclePredictor(dataset, gripper=gripper), {"name": "oracle"}
    if args.predictor == "random":
        return RandomPredictor(gripper=gripper.spec), {"name": "random"}
    predictor = predictor_from_args(args)
    info = run_info(predictor)
    return ModelPredictor(predictor), {
        "name": f"model ({info['model']})",
        "checkpoint": info["checkpoint"],
        "weights_sha256": predictor.weights_sha256()[:16],
        PREDICTOR_SETTINGS_KEY: info["predictor"],  # a resume with another decode or filter is refused
    }


def episode_config(args: argparse.Namespace):
    """The ``EpisodeConfig`` of the options. A rule of :data:`RULE_FIELDS` given a value keeps it (``none``:
    off); one not given takes its ``RECOMMENDED_RULES`` value under ``--rules recommended``, else the
    field's default (off)."""
    from edgegrasp.sim.episode import RECOMMENDED_RULES, EpisodeConfig

    fields = dict(extra_attempts=args.extra_attempts, target_attempts=args.target_attempts,
                  check_executed_opening=args.check_executed_opening,
                  collision_voxel_size=args.collision_voxel,
                  collision_fallback=args.collision_fallback, exact_candidates=args.oracle_candidates,
                  label_candidates=args.label_candidates)
    defaults = EpisodeConfig()
    for dest, name in RULE_FIELDS.items():
        value = getattr(args, dest)
        if value is None:  # not given
            recommended = args.rules == "recommended" and name in RECOMMENDED_RULES
            fields[name] = RECOMMENDED_RULES[name] if recommended else getattr(defaults, name)
        elif value == RULE_OFF:
            fields[name] = OFF_VALUE.get(dest)
        else:
            fields[name] = str(value.resolve()) if isinstance(value, Path) else value
    return EpisodeConfig(**fields)


def run(args: argparse.Namespace) -> int:
    from edgegrasp.sim.gripper import SimGripperConfig
    from edgegrasp.sim.runner import RunSettings, parse_order, run_simgrasp
    from edgegrasp.sim.world import WorldConfig

    check_output_dir(args.out, "--out")  # before the model is loaded, not after the first scene
    executor = executor_from_args(args)
    # the simulated gripper's fingers, the episode's cloud check and the model's filter: one spec
    world = WorldConfig(gripper=SimGripperConfig(spec=resolve_gripper(args.gripper)))
    order = parse_order(args.order)
    scene_ids = _scene_ids(args)
    episode = episode_config(args)
    predictor, info = _predictor(args, world.gripper)
    settings = RunSettings(
        dataset=args.dataset,
        scene_ids=scene_ids,
        out=args.out,
        predictor=info,
        order=order,
        camera=args.camera,
        seed=args.seed,
        episode=episode,
        world=world,
        images=not args.no_images,
        progress=not args.no_progress,
    )
    results, paths = run_simgrasp(settings, predictor, executor=executor)
    attempts = sum(len(r.attempts) for r in results)
    successes = sum(r.successes for r in results)
    objects = sum(r.num_objects for r in results)
    print(
        f"{len(results)} scene(s), {attempts} attempts, {successes} successes: "
        f"SR {successes / max(attempts, 1):.1%}, CR {min(1.0, successes / max(objects, 1)):.1%} (pooled)"
    )
    print(f"report: {paths['markdown']}")
    return 0
