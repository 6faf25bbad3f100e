"""Contact sheet of a GraspNet-layout dataset: per view RGB, depth, label mask, and label grasps drawn.

Reads the dataset back through ``GraspNetDataset`` (so the sheet also shows what a reader sees) and
draws a random sample of each frame's ground-truth grasps (``load_grasps``: μ ≤ 0.4, collision-free).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib import colormaps
from PIL import Image, ImageDraw

from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.errors import DatasetError
from edgegrasp.utils.atomic import write_bytes_atomic
from edgegrasp.viz.overlay import draw_grasps

TILE_WIDTH = 320
"""Width of one tile of the sheet, px."""
DEPTH_COLORMAP = "turbo"
LABEL_COLORMAP = "tab20"
CAPTION_HEIGHT = 14
"""Caption strip above each row, px."""


def depth_image(depth_m: np.ndarray) -> np.ndarray:
    """(H, W) metres → (H, W, 3) uint8 colour-mapped over the valid range; invalid pixels black."""
    valid = depth_m > 0
    out = np.zeros(depth_m.shape + (3,), np.uint8)
    if valid.any():
        lo, hi = np.percentile(depth_m[valid], [1, 99])
        t = np.clip((depth_m - lo) / max(hi - lo, 1e-6), 0, 1)
        out[valid] = (colormaps[DEPTH_COLORMAP](t[valid])[:, :3] * 255).astype(np.uint8)
    return out


def label_image(label: np.ndarray) -> np.ndarray:
    """(H, W) int labels → (H, W, 3) uint8, background black, one colour per object id."""
    cmap = colormaps[LABEL_COLORMAP]
    out = (cmap((label % 20) / 19.0)[..., :3] * 255).astype(np.uint8)
    out[label == 0] = 0
    return out


def _tile(image: np.ndarray | Image.Image) -> Image.Image:
    img = image if isinstance(image, Image.Image) else Image.fromarray(np.asarray(image, np.uint8))
    h = int(round(img.height * TILE_WIDTH / img.width))
    return img.convert("RGB").resize((TILE_WIDTH, h), Image.BILINEAR)


def write_preview(
    root: str | Path,
    out_png: str | Path,
    scene_ids: list[int] | None = None,
    views_per_scene: int = 2,
    grasps_per_view: int = 40,
    camera: str = "realsense",
    seed: int = 0,
) -> Path:
    """Write the contact sheet PNG.

    Args:
        root: dataset root.
        out_png: output file.
        scene_ids: scenes to show (default: the first two on disk).
        views_per_scene: frames per scene (evenly spaced over the scene's frames).
        grasps_per_view: label grasps drawn per frame (random sample).
        seed: seeds the grasp sample.
    Returns:
        The PNG path.
    """
    ds = GraspNetDataset(root, camera)
    scenes = scene_ids if scene_ids is not None else ds.scenes_on_disk()[:2]
    if not scenes:
        raise DatasetError(f"{root}: no scenes to preview")
    rng = np.random.default_rng(seed)
    rows: list[tuple[str, list[Image.Image]]] = []
    for scene_id in scenes:
        anns = ds.ann_ids(scene_id)
        pick = sorted({anns[int(i)] for i in np.linspace(0, len(anns) - 1, min(views_per_scene, len(anns)))})
        rows += [_view_row(ds, scene_id, ann, grasps_per_view, rng) for ann in pick]
    import io

    buf = io.BytesIO()
    _sheet(rows).save(buf, format="PNG", optimize=True)
    return write_bytes_atomic(out_png, buf.getvalue())


def _view_row(ds: GraspNetDataset, scene_id: int, ann: int, grasps_per_view: int, rng: np.random.Generator
              ) -> tuple[str, list[Image.Image]]:
    """One row of the sheet: the caption and the rgb, depth, label and drawn-grasps tiles of a view."""
    frame = ds.frame(scene_id, ann)
    grasps = ds.load_grasps(scene_id, ann)
    if len(grasps) > grasps_per_view:
        grasps = grasps[np.sort(rng.choice(len(grasps), grasps_per_view, replace=False))]
    drawn = draw_grasps(
        frame.rgb, grasps, frame.intrinsics, line_width=max(1, frame.rgb.shape[1] // 640)
    )
    tiles = [
        _tile(frame.rgb),
        _tile(depth_image(frame.depth)),
        _tile(label_image(frame.label)),
        _tile(drawn),
    ]
    caption = (
        f"scene {scene_id} view {ann}: rgb | depth | labels | {len(grasps)} label grasps (mu<=0.4)"
    )
    return caption, tiles


def _sheet(rows: list[tuple[str, list[Image.Image]]]) -> Image.Image:
    """The rows one under the other, each under its caption strip."""
    tile_h = rows[0][1][0].height
    sheet = Image.new("RGB", (4 * TILE_WIDTH, len(rows) * (tile_h + CAPTION_HEIGHT)), "white")
    draw = ImageDraw.Draw(sheet)
    for r, (caption, tiles) in enumerate(rows):
        y = r * (tile_h + CAPTION_HEIGHT)
        draw.text((4, y + 1), caption, fill="black")
        for c, tile in enumerate(tiles):
            sheet.paste(tile, (c * TILE_WIDTH, y + CAPTION_HEIGHT))
    return sheet
