"""Score colours from the shipped plasma table are matplotlib's, value for value; drawing imports neither
matplotlib nor trimesh."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from matplotlib import colormaps

from edgegrasp.viz.overlay import SCORE_COLORMAP, colormap_lut, colormap_rgb, score_colors


def matplotlib_score_colors(scores) -> np.ndarray:
    """The formula ``score_colors`` had before the table (matplotlib's colour map called on floats)."""
    s = np.asarray(scores, dtype=np.float64)
    if s.size == 0:
        return np.zeros((0, 3), np.uint8)
    span = s.max() - s.min()
    t = (s - s.min()) / span if span > 0 else np.ones_like(s)
    return (colormaps[SCORE_COLORMAP](0.15 + 0.85 * t)[:, :3] * 255).astype(np.uint8)


def test_table_is_matplotlibs():
    cmap = colormaps[SCORE_COLORMAP]
    table = colormap_lut()
    assert table.shape == (cmap.N, 3) == (256, 3) and table.dtype == np.float64
    assert np.array_equal(table, cmap(np.arange(cmap.N))[:, :3])
    assert colormap_lut() is table  # read once


def test_float_indexing_is_matplotlibs():
    n = colormaps[SCORE_COLORMAP].N
    edges = np.arange(n + 1) / n
    x = np.concatenate([
        np.linspace(0.0, 1.0, 200_001),
        edges, np.nextafter(edges, -np.inf), np.nextafter(edges, np.inf),  # bin edges and their neighbours
        [0.0, 1.0, -0.0, 5e-324, 1 - 2**-53, -1e-300, -0.5, 1.5, 1e300, -1e300, np.inf, -np.inf, np.nan],
        np.random.default_rng(0).random(10_000),
    ])
    np.testing.assert_array_equal(colormap_rgb(x), colormaps[SCORE_COLORMAP](x)[:, :3])


SCORE_CASES = {
    "one": [0.3],
    "zero_one": [0.0, 1.0],
    "equal": [0.7] * 5,
    "zeros": [0.0] * 3,
    "ones": [1.0] * 4,
    "tiny_span": [0.5, 0.5 + 1e-15, 0.5 + 2e-15],
    "denormal_span": [0.0, 5e-324, 1e-323],
    "ulp_span": [1.0, np.nextafter(1.0, 2.0)],
    "negative": [-3.0, -1.0, -2.5, 0.0],
    "large": [1e300, -1e300, 0.0],
    "with_inf": [0.1, np.inf, 0.4],  # NaN reaches the colour map: its "bad" colour, black
    "grid": list(np.linspace(0.0, 1.0, 1001)),
    "bin_edges": list(np.arange(257) / 256),
}


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")  # inf - inf in "with_inf"
@pytest.mark.parametrize("scores", list(SCORE_CASES.values()), ids=list(SCORE_CASES))
def test_score_colors_are_matplotlibs(scores):
    new = score_colors(np.array(scores))
    assert new.dtype == np.uint8 and new.shape == (len(scores), 3)
    np.testing.assert_array_equal(new, matplotlib_score_colors(scores))


def test_score_colors_random_sets():
    rng = np.random.default_rng(1)
    for size in (1, 2, 3, 10, 50, 1000):
        for scale in (1.0, 1e-9, 1e6):
            scores = rng.normal(0.5, 0.3, size) * scale
            np.testing.assert_array_equal(score_colors(scores), matplotlib_score_colors(scores))
    rounded = np.round(rng.random(500), 2)  # many ties
    np.testing.assert_array_equal(score_colors(rounded), matplotlib_score_colors(rounded))
    float32 = rng.random(300).astype(np.float32)
    np.testing.assert_array_equal(score_colors(float32), matplotlib_score_colors(float32))
    assert score_colors(np.zeros(0)).shape == (0, 3)


def test_drawing_and_glb_import_neither_matplotlib_nor_trimesh(tmp_path):
    code = (
        "import sys\n"
        "import numpy as np\n"
        "from edgegrasp import CameraIntrinsics, GraspSet\n"
        "from edgegrasp.predict.outputs import write_prediction\n"
        "from edgegrasp.viz import draw_grasps, export_scene\n"
        "g = GraspSet(scores=np.array([0.2, 0.9]), widths=np.full(2, 0.04), heights=np.full(2, 0.02),\n"
        "             depths=np.full(2, 0.02), rotations=np.stack([np.eye(3)] * 2),\n"
        "             translations=np.array([[0, 0, 0.5], [0.05, 0, 0.5]]), object_ids=np.full(2, -1))\n"
        "k = CameraIntrinsics(60.0, 60.0, 32.0, 24.0, 64, 48)\n"
        "draw_grasps(np.zeros((48, 64, 3), np.uint8), g, k)\n"
        f"export_scene({str(tmp_path / 's.glb')!r}, np.random.default_rng(0).random((10, 3)), g)\n"
        "loaded = sorted(m for m in ('matplotlib', 'trimesh', 'networkx') if m in sys.modules)\n"
        "assert not loaded, f'imported {loaded}'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, env={**os.environ, "OMP_NUM_THREADS": "1"},
                   timeout=120, stdin=subprocess.DEVNULL)
