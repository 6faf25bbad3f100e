"""``edgegrasp predict --watch DIR``: keep the model loaded and answer frames as they arrive in a folder.

A robot's camera loop drops one **frame folder** per frame into ``DIR``::

    DIR/frame_000123/color.png          colour image (color.jpg also read)
    DIR/frame_000123/depth.png          depth aligned to colour (16-bit PNG, or depth.npy)
    DIR/frame_000123/meta.mat           optional: its intrinsics (or K.json / camK.npy); else --intrinsics
    DIR/frame_000123/workspace_mask.png optional: its workspace mask; else --mask (if given)
    DIR/frame_000123/target_mask.png    optional: the object to grasp (only grasps on it are written)
    DIR/frame_000123/READY              empty marker, written LAST: the frame is complete

A frame folder is taken once its ``READY`` marker exists, so files still being written are never read
(write the images, then create ``READY``; or fill a hidden ``.frame_000123`` folder and rename it into
place with the marker already inside: folders whose names start with ``.`` are ignored). Each frame is
predicted once; its outputs are the four files of ``edgegrasp predict``, written as a set into
``OUT/<frame name>/`` (a frame whose ``OUT/<name>/grasps.npy`` exists is skipped, so a restarted
watcher does not redo frames). A frame with bad input, or whose outputs cannot be written (``OUT/<name>``
is a file, ...), gets ``OUT/<name>/error.txt`` where that can be written and the watcher goes on (a
restarted watcher tries such a frame again; when it succeeds, the old ``error.txt`` is removed).
Ctrl-C stops it at once: a frame being written then gets no outputs at all, never part of them (they
are staged and moved into place as a set).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from edgegrasp.errors import EdgeGraspError, InputError, OutputError
from edgegrasp.predict.config import WorkspaceBox
from edgegrasp.predict.robot_rules import rules_applied

if TYPE_CHECKING:
    from edgegrasp.predict.predictor import GraspPredictor

log = logging.getLogger(__name__)

READY_MARKER = "READY"
"""File whose presence in a frame folder says that all its files are written."""
COLOR_NAMES = ("color.png", "color.jpg", "color.jpeg")
"""Colour image names in a frame folder, first found wins."""
DEPTH_NAMES = ("depth.png", "depth.npy")
"""Depth image names in a frame folder, first found wins."""
INTRINSICS_NAMES = ("meta.mat", "K.json", "camK.npy")
"""Per-frame intrinsics names (before ``--intrinsics``), first found wins."""
MASK_NAME = "workspace_mask.png"
"""Per-frame workspace mask name (before ``--mask``)."""
TARGET_NAME = "target_mask.png"
"""Per-frame target mask name (``FrameInputs.target``: the object whose grasps are wanted)."""
ERROR_FILE = "error.txt"
"""Written into ``OUT/<frame>/`` instead of the outputs when the frame's input is bad."""
DONE_FILE = "grasps.npy"
"""A frame whose output folder holds this file counts as done."""
DEFAULT_POLL_S = 0.05
"""Seconds between two looks at the watched folder (a listing of a few entries costs microseconds)."""


@dataclass(frozen=True)
class FrameFolder:
    """The files of one complete frame in the watched folder.

    Attributes:
        name: the frame folder's name (also the name of its output folder).
        rgb: colour image path.
        depth: depth image path (raw units, ``depth_scale`` per metre).
        intrinsics: intrinsics path (the frame's own, else the watcher's default).
        mask: workspace mask path, or None for none.
        target: target mask path (the frame's ``target_mask.png``), or None: any object.
    """

    name: str
    rgb: Path
    depth: Path
    intrinsics: Path
    mask: Path | None
    target: Path | None = None


@dataclass(frozen=True)
class WatchDefaults:
    """What every frame gets unless its folder has its own file.

    Attributes:
        intrinsics: intrinsics file for frames without one (None = each frame must bring its own).
        mask: workspace mask for frames without one (None = no mask).
        workspace: optional workspace box (camera frame, metres) for every frame.
        depth_scale: raw depth units per metre (None = the meta.mat's ``factor_depth``, else 1000).
    """

    intrinsics: Path | None = None
    mask: Path | None = None
    workspace: WorkspaceBox | None = None
    depth_scale: float | None = None


@dataclass(frozen=True)
class FrameResult:
    """What the watcher did with one frame.

    Attributes:
        frame: the frame's name.
        out_dir: its output folder.
        num_grasps: grasps written (0 on error).
        latency_s: seconds from seeing the ``READY`` marker to the outputs being in place.
        predict_s: of which reading, validation and prediction (``GraspPredictor.predict``).
        error: the message when the frame's input was bad or its outputs could not be written, else
            None.
        error_file: where the error was written (``OUT/<name>/error.txt``), None when it could not be
            (``OUT/<name>`` is a file, read-only, ...) or there was no error.
    """

    frame: str
    out_dir: Path
    num_grasps: int
    latency_s: float
    predict_s: float
    error: str | None = None
    error_file: Path | None = None


def _first(folder: Path, names: tuple[str, ...]) -> Path | None:
    return next((folder / n for n in names if (folder / n).is_file()), None)


def frame_folder(folder: Path, defaults: WatchDefaults) -> FrameFolder:
    """The files of the complete frame ``folder``.

    Raises:
        InputError: no colour or depth image, or no intrinsics (neither the frame's nor a default).
    """
    rgb, depth = _first(folder, COLOR_NAMES), _first(folder, DEPTH_NAMES)
    intrinsics = _first(folder, INTRINSICS_NAMES) or defaults.intrinsics
    missing = [
        what
        for what, path in (
            ("colour image (" + " / ".join(COLOR_NAMES) + ")", rgb),
            ("depth image (" + " / ".join(DEPTH_NAMES) + ")", depth),
            ("intrinsics (" + " / ".join(INTRINSICS_NAMES) + " or --intrinsics)", intrinsics),
        )
        if path is None
    ]
    if missing:
        raise InputError(f"frame folder {folder}: no {', no '.join(missing)}")
    mask = folder / MASK_NAME if (folder / MASK_NAME).is_file() else defaults.mask
    target = folder / TARGET_NAME if (folder / TARGET_NAME).is_file() else None
    return FrameFolder(folder.name, rgb, depth, intrinsics, mask, target)  # type: ignore[arg-type]


def ready_frames(watch_dir: Path) -> list[Path]:
    """Frame folders of ``watch_dir`` whose ``READY`` marker exists, sorted by name (hidden ones left out)."""
    try:
        entries = sorted(watch_dir.iterdir())
    except FileNotFoundError as exc:
        raise InputError(f"--watch {watch_dir}: the folder does not exist (any more)") from exc
    return [p for p in entries if not p.name.startswith(".") and p.is_dir() and (p / READY_MARKER).is_file()]


def predict_folder_frame(
    predictor: GraspPredictor,
    folder: Path,
    out_root: Path,
    defaults: WatchDefaults,
    info: dict,
    seen_at: float,
    rules=None,
) -> FrameResult:
    """Predict one complete frame folder and write its outputs into ``out_root/<name>/``.

    Bad input (a named ``EdgeGraspError``) and outputs that cannot be written (``OUT/<name>`` is a file,
    read-only, disk full: an ``OutputError``) are written to ``out_root/<name>/error.txt`` where that is
    possible and returned in the result instead of being raised, so that one broken frame does not
    stop a camera loop. A frame that succeeds removes the ``error.txt`` of an earlier failed try.
    ``rules``: a ``predict.robot_rules.RobotRules``, the grasps then in its order (``robot_rules`` in
    grasps.json).
    """
    from edgegrasp.predict.outputs import write_prediction

    out_dir = out_root / folder.name
    t0 = time.perf_counter()
    try:
        files = frame_folder(folder, defaults)
        frame = predictor.make_frame(
            files.rgb,
            files.depth,
            files.intrinsics,
            mask=files.mask,
            workspace=defaults.workspace,
            depth_scale=defaults.depth_scale,
            target=files.target,
        )
        grasps = predictor.predict_frame(frame)
        seen = None
        if rules is not None:
            grasps, seen = rules_applied(grasps, frame, rules, predictor.config)
    except (EdgeGraspError, OSError) as exc:  # OSError: an input file unreadable (permissions, ...)
        return _failed(folder.name, out_dir, exc, seen_at, t0)
    predict_s = time.perf_counter() - t0
    frame_info = {
        **info,
        "rgb": str(files.rgb),
        "depth": str(files.depth),
        "intrinsics_file": str(files.intrinsics),
        "target": None if files.target is None else str(files.target),
    }
    if seen is not None:
        frame_info["robot_rules"] = seen
    try:
        write_prediction(out_dir, frame, grasps, frame_info, gripper=predictor.config.gripper)
    except OutputError as exc:
        return _failed(folder.name, out_dir, exc, seen_at, t0)
    try:
        (out_dir / ERROR_FILE).unlink(missing_ok=True)  # the error of an earlier try is no longer true
    except OSError as exc:
        log.warning("frame %s: the old %s could not be removed (%s)", folder.name, out_dir / ERROR_FILE, exc)
    return FrameResult(folder.name, out_dir, len(grasps), time.perf_counter() - seen_at, predict_s)


def _failed(name: str, out_dir: Path, exc: BaseException, seen_at: float, t0: float) -> FrameResult:
    """The result of a frame that failed, with its error written to ``out_dir/error.txt`` if possible."""
    from edgegrasp.utils.atomic import write_text_atomic
    from edgegrasp.utils.outputs import check_output_dir

    error_file: Path | None = out_dir / ERROR_FILE
    try:
        check_output_dir(out_dir, f"the output folder of frame {name}")
        write_text_atomic(error_file, f"{type(exc).__name__}: {exc}\n")
    except (OSError, OutputError) as why:
        log.warning("frame %s: its error could not be written to %s (%s)", name, error_file, why)
        error_file = None
    now = time.perf_counter()
    return FrameResult(name, out_dir, 0, now - seen_at, now - t0, str(exc), error_file)


def watch_folder(
    predictor: GraspPredictor,
    watch_dir: Path,
    out_root: Path,
    defaults: WatchDefaults = WatchDefaults(),
    info: dict | None = None,
    stop: threading.Event | None = None,
    max_frames: int | None = None,
    poll_s: float = DEFAULT_POLL_S,
    on_result: Callable[[FrameResult], None] | None = None,
    rules=None,
) -> list[FrameResult]:
    """Answer the frames that appear in ``watch_dir`` until ``stop`` is set, ``max_frames`` were done, or
    Ctrl-C (the KeyboardInterrupt reaches the caller; a frame cut short has no outputs).

    Args:
        predictor: the loaded predictor (its model stays loaded for every frame).
        watch_dir: the folder the frames arrive in (module docstring: what a frame folder holds).
        out_root: outputs go to ``out_root/<frame name>/``.
        defaults: intrinsics / mask / box / depth scale for frames without their own.
        info: provenance written into each ``grasps.json`` (``run_info``).
        stop: set it (from another thread) to stop after the current poll or frame.
        max_frames: stop after this many frames (None = run until stopped).
        poll_s: seconds between looks at ``watch_dir``.
        on_result: called with each frame's result as soon as its outputs are written.
        rules: ``RobotRules`` for every frame (``predict --watch --rules recommended``), or None.
    Returns:
        the results of the frames processed, in order.
    Raises:
        InputError: ``watch_dir`` is not a folder, or ``max_frames`` / ``poll_s`` are not positive.
    """
    if not watch_dir.is_dir():
        raise InputError(f"--watch {watch_dir}: not a folder")
    if max_frames is not None and max_frames < 1:
        raise InputError(f"--max-frames must be ≥ 1, got {max_frames}")
    if not poll_s > 0:
        raise InputError(f"--poll must be > 0 s, got {poll_s}")
    import edgegrasp.predict.outputs  # noqa: F401  (its trimesh / Pillow imports: before the first frame)

    stop = stop or threading.Event()
    done: set[str] = set()
    results: list[FrameResult] = []
    while not stop.is_set():
        for folder in ready_frames(watch_dir):
            if folder.name in done:
                continue
            done.add(folder.name)
            if (out_root / folder.name / DONE_FILE).is_file():
                log.info("frame %s: outputs exist in %s, skipped", folder.name, out_root / folder.name)
                continue
            result = predict_folder_frame(
                predictor, folder, out_root, defaults, info or {}, time.perf_counter(), rules
            )
            results.append(result)
            if on_result is not None:
                on_result(result)
            if (max_frames is not None and len(results) >= max_frames) or stop.is_set():
                return results
        stop.wait(poll_s)
    return results


def format_result(result: FrameResult) -> str:
    """One line per frame for the terminal."""
    if result.error is not None:
        where = f"wrote {result.error_file}" if result.error_file else "no error.txt written"
        return f"{result.frame}: error ({result.error}); {where}"
    return (
        f"{result.frame}: {result.num_grasps} grasps, latency {result.latency_s:.2f} s "
        f"(read + predict {result.predict_s:.2f} s, write {result.latency_s - result.predict_s:.2f} s) "
        f"-> {result.out_dir}"
    )
