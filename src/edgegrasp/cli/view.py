"""``edgegrasp view DIR``: one self-contained HTML page of a ``predict`` / ``--watch`` / ``demo`` output.

Example::

    edgegrasp view out/            # writes out/viewer.html: open it in any browser, offline

The page shows the coloured scene cloud of ``DIR/scene.glb`` and the grasps of ``DIR/grasps.json`` as
grippers (the gripper recorded there), coloured by score, with a slider for how many and a click for a
grasp's 17 numbers (:mod:`edgegrasp.viz.html_viewer`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from edgegrasp.errors import DatasetError, InputError

HELP = "one self-contained HTML 3-D page of a predict output (scene cloud, grasps, scores)"
DESCRIPTION = (
    "Write DIR/viewer.html from DIR/grasps.json and DIR/scene.glb (as edgegrasp predict, "
    "predict --watch and demo write them): the scene's coloured points and the grasps as grippers, "
    "coloured by score, a slider for how many, a click for a grasp's 17 numbers. The page needs no "
    "network (three.js is inside it)."
)

VIEWER_HTML = "viewer.html"


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("view", help=HELP, description=DESCRIPTION)
    p.add_argument("dir", type=Path, help="a predict output folder (grasps.json, scene.glb)")
    p.add_argument("--out", type=Path, default=None, help=f"the page (default: DIR/{VIEWER_HTML})")
    p.add_argument("--title", default=None, help="the page's title (default: the folder's name)")
    p.set_defaults(func=run)


def scene_cloud(path: Path):
    """(M, 3) float64 points and (M, 3) uint8 colours of a ``scene.glb`` written by ``export_scene``.

    Raises:
        DatasetError: no such file, or not a glTF file with a point cloud.
    """
    import numpy as np
    import trimesh

    if not path.is_file():
        raise DatasetError(f"{path}: not found (edgegrasp predict writes it beside grasps.json)")
    try:
        scene = trimesh.load(path, force="scene")
    except Exception as exc:  # trimesh raises many kinds on a damaged file: one named error here
        raise DatasetError(f"{path}: cannot be read as a glTF scene ({type(exc).__name__}: {exc})") from exc
    for node in scene.graph.nodes_geometry:
        transform, name = scene.graph[node]
        geometry = scene.geometry[name]
        if isinstance(geometry, trimesh.PointCloud):
            points = trimesh.transform_points(np.asarray(geometry.vertices, np.float64), transform)
            colors = np.asarray(geometry.colors)[:, :3].astype(np.uint8) if len(geometry.colors) else None
            return points, colors
    return np.zeros((0, 3)), None


def recorded_gripper(record: dict, path: Path):
    """The gripper a ``grasps.json`` was made for (its ``predictor.gripper``), else GraspNet's."""
    from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec

    spec = (record.get("predictor") or {}).get("gripper") if isinstance(record, dict) else None
    if spec is None:
        return GRASPNET_GRIPPER
    return GripperSpec.from_dict(spec, source=f"{path} predictor.gripper")


def recorded_intrinsics(record: dict):
    """The camera's intrinsics recorded in a ``grasps.json``, or None."""
    from edgegrasp.geometry.camera import CameraIntrinsics

    k, size = record.get("intrinsics"), record.get("image_size")
    try:
        return CameraIntrinsics(float(k["fx"]), float(k["fy"]), float(k["cx"]), float(k["cy"]),
                                int(size[0]), int(size[1]))
    except (TypeError, KeyError, IndexError, ValueError):
        return None


def run(args: argparse.Namespace) -> int:
    from edgegrasp.grasp.export import load_json
    from edgegrasp.utils.jsonfile import read_json
    from edgegrasp.utils.outputs import check_output_dir
    from edgegrasp.viz.html_viewer import write_viewer

    folder = args.dir
    if not folder.is_dir():
        raise InputError(f"{folder}: not a folder (give a predict output folder)")
    out = args.out or folder / VIEWER_HTML
    check_output_dir(out.parent, "--out folder")
    if out.is_dir():
        raise InputError(f"--out {out}: a folder of that name is in the way")
    grasps_json = folder / "grasps.json"
    grasps = load_json(grasps_json)
    record = read_json(grasps_json, "a grasps.json written by edgegrasp predict")
    points, colors = scene_cloud(folder / "scene.glb")
    title = args.title or folder.resolve().name
    write_viewer(out, points, colors, grasps, recorded_gripper(record, grasps_json), title,
                 recorded_intrinsics(record))
    print(f"wrote {out} ({len(grasps)} grasps, {len(points)} points): open it in a browser")
    return 0
