"""The self-contained HTML viewer: everything inline (the pinned three.js, its licence, the data), the data
read back exactly, and in a real headless Chromium (skipped without one): the page loads offline, WebGL
draws (the canvas is not blank; an empty scene's is), and it lists every grasp and shows one's 17 numbers."""

from __future__ import annotations

import hashlib
import re
from importlib import resources

import numpy as np
import pytest
from PIL import Image
from scipy.spatial.transform import Rotation

from edgegrasp import GraspSet
from edgegrasp.grasp.gripper import load_gripper
from edgegrasp.viz.gripper_geometry import gripper_boxes
from edgegrasp.viz.html_viewer import (
    GRASP_COLUMNS,
    THREE_MIN_JS_SHA256,
    THREE_VERSION,
    gripper_edges,
    read_viewer_data,
    viewer_data,
    viewer_html,
    write_viewer,
)
from helpers.browser import chromium_missing, dump_dom, screenshot

PANEL_PX = 330
"""Width of the page's side panel; the canvas is left of it."""
N_GRASPS = 37


def _grasps(n: int, seed: int = 0) -> GraspSet:
    rng = np.random.default_rng(seed)
    return GraspSet(
        scores=rng.random(n), widths=rng.uniform(0.01, 0.08, n), heights=np.full(n, 0.02),
        depths=rng.uniform(0.01, 0.04, n), rotations=Rotation.random(n, random_state=seed).as_matrix(),
        translations=rng.uniform(-0.15, 0.15, (n, 3)) + [0, 0, 0.6], object_ids=np.full(n, -1))


def _scene(n_points: int = 4000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    points = rng.uniform(-0.25, 0.25, (n_points, 3)) * [1, 1, 0.1] + [0, 0, 0.65]
    return points, rng.integers(0, 256, (n_points, 3), np.uint8)


def test_the_vendored_three_js_is_the_pinned_release_with_its_licence():
    root = resources.files("edgegrasp").joinpath("assets", "three")
    source = root.joinpath("three.min.js").read_bytes()
    assert hashlib.sha256(source).hexdigest() == THREE_MIN_JS_SHA256
    assert b"Copyright 2010-2023 Three.js Authors" in source[:400] and THREE_VERSION == "0.159.0"
    licence = root.joinpath("LICENSE").read_text()
    assert licence.startswith("The MIT License") and "three.js authors" in licence


def test_the_page_is_self_contained_and_its_data_reads_back_exactly(tmp_path):
    points, colors = _scene()
    grasps = _grasps(N_GRASPS)
    title = 'scene </script><script>alert("x")</script> <!-- 1'
    page = write_viewer(tmp_path / "v.html", points, colors, grasps, load_gripper("franka_hand"), title)
    text = page.read_text()
    assert not re.search(r"<(script|img|link|iframe)[^>]*\b(src|href)\s*=", text, re.IGNORECASE)
    assert text.count("<script") == 3 and text.count("</script>") == 3  # the title broke out of nothing
    assert "The MIT License" in text and "Copyright 2010-2023 Three.js Authors" in text
    data = read_viewer_data(text)
    assert data["title"] == title and data["columns"] == list(GRASP_COLUMNS)
    np.testing.assert_array_equal(data["grasps"], grasps.sort_by_score().to_array(np.float64))
    assert data["gripper"]["max_width"] == 0.08 and data["num_points"] == len(points)
    import base64

    back = np.frombuffer(base64.b64decode(data["points"]), "<f4").reshape(-1, 3)
    np.testing.assert_allclose(back, points, rtol=0, atol=1e-6)  # float32 of metres below 1 m
    many = viewer_data(*_scene(9000), grasps, max_points=5000)
    assert many["num_points"] == 5000 and many["shown"] == 20


def test_gripper_edges_are_the_drawn_boxes_edges():
    grasps = _grasps(5)
    edges = gripper_edges(grasps)
    assert edges.shape == (5, 48, 2, 3)
    corners = gripper_boxes(grasps)  # (5, 4, 8, 3)
    assert np.linalg.norm(edges[:, :, 1] - edges[:, :, 0], axis=-1).min() > 0
    for n in range(5):  # every end point is one of that grasp's box corners
        for e in edges[n].reshape(-1, 3):
            assert np.min(np.linalg.norm(corners[n].reshape(-1, 3) - e, axis=1)) < 1e-12


@pytest.fixture(scope="module")
def pages(tmp_path_factory):
    reason = chromium_missing()
    if reason:
        pytest.skip(reason)
    root = tmp_path_factory.mktemp("viewer")
    full = write_viewer(root / "full.html", *_scene(), _grasps(N_GRASPS), title="full")
    empty = root / "empty.html"
    empty.write_text(viewer_html(viewer_data(np.zeros((0, 3)), None, GraspSet.empty(), title="empty")))
    return root, full, empty


def test_chromium_loads_the_page_offline_and_lists_every_grasp(pages):
    _root, full, _empty = pages
    dom = dump_dom(full)
    body = re.search(r"<body[^>]*>", dom).group(0)
    assert 'data-state="ready"' in body and 'data-webgl="ok"' in body, body
    listed = re.search(r'<ol id="grasps">(.*?)</ol>', dom, re.S).group(1)
    assert listed.count("<li") == N_GRASPS
    assert f'<span id="total">{N_GRASPS}</span>' in dom and 'data-shown="20"' in body
    # a link that shows 5 and selects the 2nd: its 17 numbers in the details panel
    dom = dump_dom(full, "#shown=5&select=2")
    assert 'data-shown="5"' in dom and 'data-selected="1"' in dom
    details = re.search(r'<pre id="details">(.*?)</pre>', dom, re.S).group(1)
    second = _grasps(N_GRASPS).sort_by_score().to_array(np.float64)[1]
    assert "grasp 2 of 37" in details and all(name in details for name in GRASP_COLUMNS)
    assert f"{second[0]:.6f}" in details and f"{second[15]:.6f}" in details
    assert re.search(r'<ol id="grasps">.*?<li[^>]*class="[^"]*hidden', dom, re.S)  # rows past the 5th


def _canvas_pixels(png) -> np.ndarray:
    with Image.open(png) as image:
        rgb = np.asarray(image.convert("RGB"))
    return rgb[:, : rgb.shape[1] - PANEL_PX - 10]


def test_chromium_draws_the_scene_and_the_grippers(pages):
    root, full, empty = pages
    drawn = _canvas_pixels(screenshot(full, root / "full.png"))
    blank = _canvas_pixels(screenshot(empty, root / "empty.png"))
    assert len(np.unique(blank.reshape(-1, 3), axis=0)) <= 2  # the background only
    colours = np.unique(drawn.reshape(-1, 3), axis=0)
    background = np.array([0x1B, 0x1D, 0x21])
    off_background = np.abs(drawn.astype(int) - background).sum(-1) > 30
    assert len(colours) > 100 and off_background.mean() > 0.02, (len(colours), off_background.mean())
