"""What ``predict`` and ``demo`` write for one frame, and how they print grasps.

``OUT/grasps.npy`` (N × 17 float32, graspnetAPI's ``GraspGroup`` array), ``OUT/grasps.json`` (one
record per grasp for robot code), ``OUT/overlay.png`` (grippers on the RGB image, coloured by score)
and ``OUT/scene.glb`` (coloured scene points + gripper meshes). Everything is in the camera frame, in
metres. The four files are written as a set: into a staging folder inside ``OUT`` first, and moved into
place only when all four were written, so a failure (disk full, ...) leaves the previous run's files
untouched instead of mixing new and old ones. The move itself is all or nothing too
(:func:`replace_as_a_set`): the previous files are kept aside first, and when one of them cannot be
replaced the ones already moved are put back. Other files in ``OUT`` are never touched, and no staging
folder is left after a failure.
"""

from __future__ import annotations

import io
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from edgegrasp.data.frame import RGBDFrame
from edgegrasp.errors import OutputError
from edgegrasp.grasp.export import save_json
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec
from edgegrasp.utils.atomic import write_bytes_atomic
from edgegrasp.utils.outputs import check_output_dir, output_errors
from edgegrasp.viz.overlay import draw_grasps
from edgegrasp.viz.scene3d import export_scene

GRASPS_NPY = "grasps.npy"
GRASPS_JSON = "grasps.json"
OVERLAY_PNG = "overlay.png"
SCENE_GLB = "scene.glb"
SCENE_MAX_POINTS = 150_000
"""Scene points written to the GLB at most (a random subset beyond that keeps the file ~3 MB)."""
SCENE_POINTS_SEED = 0
"""Seed of that random subset."""
OVERLAY_LINE_WIDTH = 2
"""Gripper line width in the overlay, pixels."""
OVERLAY_PNG_COMPRESS_LEVEL = 1
"""zlib level of ``overlay.png``: 0.09 s and 1.2 MB for a 1280×720 overlay, where Pillow's
``optimize=True`` took 2.2 s (under load) for 1.0 MB; the pixels are the same."""
PRINT_TOP = 10
"""Grasps listed by :func:`format_grasps` by default."""
STAGING_PREFIX = ".edgegrasp-staging-"
"""Name start of the folder inside ``OUT`` where a prediction's files are written before the swap."""


@dataclass(frozen=True)
class PredictionFiles:
    """Paths of the files written for one frame."""

    grasps_npy: Path
    grasps_json: Path
    overlay_png: Path
    scene_glb: Path

    def all(self) -> tuple[Path, ...]:
        return (self.grasps_npy, self.grasps_json, self.overlay_png, self.scene_glb)

    @classmethod
    def in_folder(cls, folder: Path) -> PredictionFiles:
        return cls(folder / GRASPS_NPY, folder / GRASPS_JSON, folder / OVERLAY_PNG, folder / SCENE_GLB)


def scene_points(frame: RGBDFrame, max_points: int = SCENE_MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """The workspace's points and colours for the 3D file: (N, 3) metres, camera frame; (N, 3) uint8."""
    points = frame.point_cloud()
    colors = frame.rgb[frame.valid_mask()]
    if len(points) > max_points:
        rng = np.random.default_rng(SCENE_POINTS_SEED)
        keep = np.sort(rng.choice(len(points), max_points, replace=False))
        points, colors = points[keep], colors[keep]
    return points, colors


def write_prediction(
    out_dir: str | Path, frame: RGBDFrame, grasps: GraspSet, info: dict | None = None,
    gripper: GripperSpec = GRASPNET_GRIPPER,
) -> PredictionFiles:
    """Write the four output files of one frame into ``out_dir`` (created if needed), as a set.

    Args:
        out_dir: output folder.
        frame: the frame the grasps were predicted on (its mask = the workspace shown in 3D).
        grasps: camera frame, metres.
        info: extra JSON fields (checkpoint, model, settings, ...).
        gripper: the gripper drawn in ``overlay.png`` and ``scene.glb`` (the predictor's).
    Raises:
        OutputError: ``out_dir`` is a file, lies under a file or is not writable, an output name is a
            folder, or a write fails; the files of a previous run are then left as they were.
    """
    out = check_output_dir(out_dir, "output folder")
    files = PredictionFiles.in_folder(out)
    in_the_way = [p for p in files.all() if p.is_dir()]
    if in_the_way:
        raise OutputError(f"cannot write {in_the_way[0]}: a folder of that name is in the way")
    created = not out.exists()
    with output_errors(out):
        out.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(dir=out, prefix=STAGING_PREFIX))
    try:
        staged = PredictionFiles.in_folder(staging)
        with output_errors(out):
            _write_files(staged, frame, grasps, info, gripper)
            replace_as_a_set(list(zip(staged.all(), files.all())), staging / "previous")
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        if created:
            shutil.rmtree(out, ignore_errors=True)
        raise
    shutil.rmtree(staging, ignore_errors=True)
    return files


def replace_as_a_set(moves: list[tuple[Path, Path]], backup_dir: Path) -> None:
    """``os.replace(new, target)`` for every pair, all or none: each existing target is first kept in
    ``backup_dir`` (a hard link, else a copy; same file system), and when one replace fails the targets
    already replaced get their previous file back (or are removed when there was none) before the error
    is raised. ``backup_dir`` is left for the caller to delete.

    Raises:
        OSError: the replace that failed (the targets are then as they were).
    """
    backup_dir.mkdir()
    backups: dict[Path, Path | None] = {}
    for _, target in moves:
        if target.is_file() or target.is_symlink():
            kept = backup_dir / target.name
            try:
                os.link(target, kept, follow_symlinks=False)
            except OSError:
                shutil.copy2(target, kept, follow_symlinks=False)
            backups[target] = kept
        else:
            backups[target] = None
    done: list[Path] = []
    try:
        for source, target in moves:
            os.replace(source, target)
            done.append(target)
    except BaseException:
        for target in reversed(done):
            kept = backups[target]
            try:
                if kept is None:
                    target.unlink(missing_ok=True)
                else:
                    os.replace(kept, target)
            except OSError:  # pragma: no cover - the file system changed under us: keep the first error
                pass
        raise


def overlay_png(frame: RGBDFrame, grasps: GraspSet, gripper: GripperSpec = GRASPNET_GRIPPER) -> bytes:
    """The PNG bytes of ``grasps`` (camera frame) drawn on the frame's colour image, as ``overlay.png``."""
    image = draw_grasps(frame.rgb, grasps, frame.intrinsics, gripper, line_width=OVERLAY_LINE_WIDTH)
    buffer = io.BytesIO()
    image.save(buffer, format="PNG", compress_level=OVERLAY_PNG_COMPRESS_LEVEL)
    return buffer.getvalue()


def _write_files(files: PredictionFiles, frame: RGBDFrame, grasps: GraspSet, info: dict | None,
                 gripper: GripperSpec = GRASPNET_GRIPPER) -> None:
    grasps.save_npy(files.grasps_npy)
    k = frame.intrinsics
    extra = {
        "image_size": [k.width, k.height],
        "intrinsics": {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy},
        **(info or {}),
    }
    save_json(grasps, files.grasps_json, frame="camera", extra=extra)
    write_bytes_atomic(files.overlay_png, overlay_png(frame, grasps, gripper))
    points, colors = scene_points(frame)
    export_scene(files.scene_glb, points, grasps, point_colors=colors, gripper=gripper)


def format_grasps(grasps: GraspSet, top: int = PRINT_TOP, by_score: bool = True) -> str:
    """A text table of the best ``top`` grasps (by score, or the first ``top`` as given with ``by_score``
    False: a selection's order): score, width, depth (cm), centre (m) and approach axis."""
    if len(grasps) == 0:
        return "no grasps"
    best = (grasps.sort_by_score() if by_score else grasps)[:top]
    lines = [f"{'#':>3} {'score':>7} {'width cm':>9} {'depth cm':>9}   {'centre x, y, z (m)':<24} approach"]
    for i in range(len(best)):
        t, a = best.translations[i], best.approaches[i]
        lines.append(
            f"{i + 1:>3} {best.scores[i]:7.3f} {100 * best.widths[i]:9.2f} {100 * best.depths[i]:9.2f}   "
            f"{t[0]:+.3f}, {t[1]:+.3f}, {t[2]:+.3f}     {a[0]:+.2f}, {a[1]:+.2f}, {a[2]:+.2f}"
        )
    if len(grasps) > top:
        lines.append(f"... and {len(grasps) - top} more")
    return "\n".join(lines)
