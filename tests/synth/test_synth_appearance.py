"""Appearance randomisation (``--appearance random``): textures, the image pipeline, fixtures and bins,
dark / shiny depth dropout, the textured table, config defaults on resume, a tiny random dataset end
to end, and bin walls in the scene collision labels."""

from __future__ import annotations

import colorsys
import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import trimesh

from edgegrasp.cli.main import main
from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.errors import InputError
from edgegrasp.geometry.views import grasp_views, views_to_rotation
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER
from edgegrasp.labels.antipodal import AntipodalConfig, GraspLabels, label_object
from edgegrasp.labels.collision_labels import scene_collision_labels
from edgegrasp.labels.eval_points import voxel_average
from edgegrasp.synth.appearance import (
    AppearanceConfig,
    FixtureLookConfig,
    ImageDraw,
    ObjectLookConfig,
    apply_image_pipeline,
    draw_image,
    draw_light,
    draw_object_texture,
    draw_table_texture,
)
from edgegrasp.synth.depth_noise import DepthNoiseConfig, add_depth_noise, surface_dropout
from edgegrasp.synth.fixtures import NO_FIXTURES_TABLE_HALF_EXTENT, bin_walls, no_fixtures, sample_fixtures
from edgegrasp.synth.objects import dense_mesh
from edgegrasp.synth.pipeline import (
    _STREAM_SCENE_LOOK,
    _scene_intrinsics,
    _seed,
    _with_defaults,
    run_synth,
    state_dir,
)
from edgegrasp.synth.presets import TINY, get_preset
from edgegrasp.synth.render import GRASPNET_REALSENSE, write_tiled_quad
from edgegrasp.synth.sdf import surface_distance
from edgegrasp.synth.textures import (
    TEXTURE_KINDS,
    ColorConfig,
    hsv_to_rgb,
    make_texture,
    pick_kind,
    random_color,
)

RANDOM = AppearanceConfig(mode="random")
BIN_ALWAYS = replace(RANDOM, fixtures=replace(FixtureLookConfig(), bin_probability=1.0))
IDENTITY = ImageDraw(
    exposure=1.0, gamma=1.0, white_balance=(1.0, 1.0, 1.0), blur_sigma_px=0.0, noise_sigma=0.0, jpeg_quality=0
)


# ============================================================================================ textures
@pytest.mark.parametrize("kind", TEXTURE_KINDS)
def test_every_texture_kind_is_a_seeded_uint8_image(kind):
    a = make_texture(kind, 64, np.random.default_rng(1))
    assert a.shape == (64, 64, 3) and a.dtype == np.uint8
    np.testing.assert_array_equal(a, make_texture(kind, 64, np.random.default_rng(1)))
    others = [make_texture(kind, 64, np.random.default_rng(s)) for s in (2, 3, 4)]
    assert all(not np.array_equal(a, b) for b in others)
    assert make_texture(kind, 33, np.random.default_rng(5)).shape == (33, 33, 3)  # odd sizes too


def test_unknown_texture_kind_raises():
    with pytest.raises(ValueError, match="unknown texture kind"):
        make_texture("marble", 32, np.random.default_rng(0))
    with pytest.raises(ValueError):
        pick_kind(("plain",), (1.0, 2.0), np.random.default_rng(0))
    with pytest.raises(ValueError, match="unknown texture kinds"):
        AppearanceConfig(mode="random", objects=replace(ObjectLookConfig(), kinds=("plain", "marble")))
    with pytest.raises(ValueError, match="mode"):
        AppearanceConfig(mode="fancy")


def test_pick_kind_follows_its_weights():
    rng = np.random.default_rng(0)
    picks = [pick_kind(("a", "b", "c"), (1.0, 3.0, 0.0), rng) for _ in range(4000)]
    assert picks.count("c") == 0
    assert picks.count("b") / len(picks) == pytest.approx(0.75, abs=0.03)


@pytest.mark.parametrize(
    ("hsv", "rgb"),
    [
        ((0.0, 1.0, 1.0), (1.0, 0.0, 0.0)),  # red
        ((1 / 3, 1.0, 1.0), (0.0, 1.0, 0.0)),  # green
        ((2 / 3, 1.0, 1.0), (0.0, 0.0, 1.0)),  # blue
        ((0.37, 0.0, 0.5), (0.5, 0.5, 0.5)),  # grey: hue does not matter without saturation
        ((1 / 6, 1.0, 1.0), (1.0, 1.0, 0.0)),  # yellow
        ((0.5, 0.5, 0.8), (0.4, 0.8, 0.8)),  # a desaturated cyan
        ((1.0, 1.0, 1.0), (1.0, 0.0, 0.0)),  # hue 1 wraps to red
    ],
)
def test_hsv_to_rgb_of_known_colours(hsv, rgb):
    np.testing.assert_allclose(hsv_to_rgb(*hsv), rgb, atol=1e-12)


def test_hsv_to_rgb_matches_colorsys_vectorised():
    rng = np.random.default_rng(0)
    h, s, v = rng.uniform(0, 1, (3, 5, 7))
    got = hsv_to_rgb(h, s, v)
    assert got.shape == (5, 7, 3)
    want = np.array([[colorsys.hsv_to_rgb(*hsv) for hsv in zip(hr, sr, vr)] for hr, sr, vr in zip(h, s, v)])
    np.testing.assert_allclose(got, want, atol=1e-12)


@pytest.mark.parametrize("dark", [0.0, 0.2, 0.6])
def test_random_color_dark_share_is_as_configured(dark):
    cfg = ColorConfig(dark_probability=dark)
    rng = np.random.default_rng(0)
    colors = np.array([random_color(rng, cfg) for _ in range(6000)])
    assert colors.min() >= 0.0 and colors.max() <= 1.0
    value = colors.max(axis=1)  # HSV value
    share = float((value < cfg.dark_value[1]).mean())
    assert share == pytest.approx(dark, abs=0.02)
    assert value[value < cfg.dark_value[1]].min(initial=1.0) >= cfg.dark_value[0] - 1e-12


def test_table_and_object_texture_draws():
    rng = np.random.default_rng(0)
    tex = draw_table_texture(rng, RANDOM)
    assert tex.shape == (RANDOM.table.texture_px, RANDOM.table.texture_px, 3) and tex.dtype == np.uint8
    keep = replace(RANDOM, objects=replace(ObjectLookConfig(), own_texture_probability=1.0))
    assert draw_object_texture(rng, keep, "user", has_own=True) is None  # keeps the mesh's own image
    never = replace(RANDOM, objects=replace(ObjectLookConfig(), own_texture_probability=0.0))
    obj = draw_object_texture(rng, never, "user", has_own=True)
    assert obj.shape == (RANDOM.objects.texture_px,) * 2 + (3,)


def test_light_and_image_draws_stay_in_their_ranges():
    rng = np.random.default_rng(0)
    for _ in range(200):
        light = draw_light(rng, RANDOM.light)
        assert np.linalg.norm(light.direction) == pytest.approx(1.0)
        elevation = np.rad2deg(np.arcsin(light.direction[2]))
        assert RANDOM.light.elevation_deg[0] - 1e-9 <= elevation <= RANDOM.light.elevation_deg[1] + 1e-9
        assert all(1.0 - RANDOM.light.tint[1] - 1e-12 <= c <= 1.0 for c in light.color)
        img = draw_image(rng, RANDOM.image)
        assert RANDOM.image.exposure[0] <= img.exposure <= RANDOM.image.exposure[1]
        assert img.jpeg_quality == 0 or RANDOM.image.jpeg_quality[0] <= img.jpeg_quality <= 95
        assert img.blur_sigma_px == 0 or RANDOM.image.blur_sigma_px[0] <= img.blur_sigma_px


# ====================================================================================== image pipeline
def _test_image(h: int = 48, w: int = 64) -> np.ndarray:
    v, u = np.mgrid[0:h, 0:w]
    img = np.stack([u * 255 // (w - 1), v * 255 // (h - 1), (u + v) % 256], axis=-1)
    return img.astype(np.uint8)


def test_identity_image_draw_returns_the_input_exactly():
    every_value = np.arange(256, dtype=np.uint8).reshape(16, 16, 1).repeat(3, axis=2)
    for img in (every_value, _test_image()):
        out = apply_image_pipeline(img, IDENTITY, np.random.default_rng(0))
        assert out.dtype == np.uint8
        np.testing.assert_array_equal(out, img)


def test_exposure_two_doubles_intensities_and_clips():
    img = np.arange(256, dtype=np.uint8).reshape(16, 16, 1).repeat(3, axis=2)
    out = apply_image_pipeline(img, replace(IDENTITY, exposure=2.0), np.random.default_rng(0))
    np.testing.assert_array_equal(out, np.minimum(2 * img.astype(int), 255))


def test_white_balance_and_gamma_by_hand():
    img = np.full((4, 4, 3), 128, np.uint8)
    out = apply_image_pipeline(
        img, replace(IDENTITY, white_balance=(1.0, 0.5, 1.5)), np.random.default_rng(0)
    )
    np.testing.assert_array_equal(out[0, 0], [128, 64, 192])
    out = apply_image_pipeline(img, replace(IDENTITY, gamma=2.0), np.random.default_rng(0))
    np.testing.assert_array_equal(out[0, 0], [64, 64, 64])  # (128/255)² · 255 = 64.25


def test_blur_is_given_at_1280_px_and_keeps_the_mean_and_noise_is_seeded():
    from scipy import ndimage

    img = _test_image(48, 640)
    blurred = apply_image_pipeline(img, replace(IDENTITY, blur_sigma_px=3.0), np.random.default_rng(0))
    sigma = 3.0 * 640 / 1280  # σ is given in px at 1280 wide: 1.5 px here
    want = ndimage.gaussian_filter(img.astype(np.float32) / 255.0, (sigma, sigma, 0))
    # Pillow's Gaussian blur (fast, uint8) approximates scipy's exact kernel to a few levels
    diff = np.abs(blurred.astype(int) - np.clip(np.round(want * 255.0), 0, 255).astype(int))
    assert diff.max() <= 6 and diff.mean() < 1.0
    assert not np.array_equal(blurred, img)
    assert abs(blurred.astype(float).mean() - img.astype(float).mean()) < 1.0
    flat = np.full((64, 64, 3), 128, np.uint8)
    noisy = apply_image_pipeline(flat, replace(IDENTITY, noise_sigma=0.02), np.random.default_rng(3))
    np.testing.assert_array_equal(
        noisy, apply_image_pipeline(flat, replace(IDENTITY, noise_sigma=0.02), np.random.default_rng(3))
    )
    assert (noisy.astype(float) - 128).std() == pytest.approx(0.02 * 255, rel=0.1)


def test_jpeg_changes_bytes_but_keeps_the_mean():
    img = _test_image()
    rng = np.random.default_rng(0)
    img = np.clip(img.astype(int) + rng.integers(-20, 21, img.shape), 0, 255).astype(np.uint8)
    out = apply_image_pipeline(img, replace(IDENTITY, jpeg_quality=40), np.random.default_rng(0))
    assert out.shape == img.shape and out.dtype == np.uint8
    assert not np.array_equal(out, img)
    np.testing.assert_allclose(out.reshape(-1, 3).mean(0), img.reshape(-1, 3).mean(0), atol=3.0)


# ========================================================================================= fast PNG
@pytest.mark.parametrize("shape", [(1, 1), (3, 5), (37, 64), (90, 160)])
def test_fast_rgb_png_reads_back_exactly_and_is_deterministic(shape, tmp_path):
    from PIL import Image

    from edgegrasp.data.images import read_rgb
    from edgegrasp.synth.png import encode_rgb_png, write_rgb_fast

    rng = np.random.default_rng(sum(shape))
    smooth = np.broadcast_to(np.linspace(0, 255, shape[1], dtype=np.uint8)[None, :, None], (*shape, 3))
    for img in (rng.integers(0, 256, (*shape, 3)).astype(np.uint8), np.ascontiguousarray(smooth)):
        path = write_rgb_fast(tmp_path / "x.png", img)
        np.testing.assert_array_equal(read_rgb(path), img)
        with Image.open(path) as opened:
            assert opened.mode == "RGB" and opened.size == (shape[1], shape[0])
        assert encode_rgb_png(img) == path.read_bytes()
    with pytest.raises(InputError, match="uint8"):
        encode_rgb_png(np.zeros((4, 4, 3), np.float32))
    with pytest.raises(InputError, match="3"):
        encode_rgb_png(np.zeros((4, 4), np.uint8))


def test_texture_files_render_like_the_png_ones(monkeypatch):
    """Textures go to pybullet as uncompressed BMP files: the render is the one a PNG texture gives."""
    from PIL import Image

    from edgegrasp.synth.render import RenderLook, SceneRenderer, look_at

    k = GRASPNET_REALSENSE.scaled(160, 90)
    tex = make_texture("photo", 128, np.random.default_rng(1))
    cam = look_at(np.array([0.3, 0.1, 0.5]), np.zeros(3))

    def shot():
        with SceneRenderer([], np.zeros((0, 4, 4)), look=RenderLook(textured_table=True)) as r:
            r.set_table_texture(tex)
            return r.render(cam, k, np.random.default_rng(0)).rgb

    bmp = shot()

    def png_texture(self, image):
        path = str(Path(self._tmp.name) / f"tex_{self._textures}.png")
        Image.fromarray(np.ascontiguousarray(image)).save(path)
        self._textures += 1
        return self.client.loadTexture(path)

    monkeypatch.setattr(SceneRenderer, "_load_texture", png_texture)
    png = shot()
    assert bmp.std() > 5  # the texture is visible
    np.testing.assert_array_equal(bmp, png)


# ======================================================================================= depth dropout
def test_surface_dropout_drops_dark_and_shiny_pixels_only():
    cfg = DepthNoiseConfig()
    h, w = 120, 160
    rgb = np.full((h, w, 3), 128, np.uint8)
    rgb[:, :50] = 5  # dark: luminance 0.02 < 0.08
    rgb[:, 110:] = 252  # highlight: 0.988 > 0.97
    drop = surface_dropout(rgb, np.random.default_rng(0), cfg, px=1.0)
    assert drop.shape == (h, w) and drop.dtype == bool
    assert not drop[:, 50:110].any()  # mid grey keeps its depth
    assert drop[:, :50].mean() == pytest.approx(cfg.dark_drop_prob, abs=0.15)
    assert drop[:, 110:].mean() == pytest.approx(cfg.shiny_drop_prob, abs=0.15)


def test_depth_noise_with_a_mid_grey_image_equals_the_plain_noise():
    k = GRASPNET_REALSENSE.scaled(160, 90)
    depth = np.full((90, 160), 0.6, np.float32)
    plain = add_depth_noise(depth, k, np.random.default_rng(4))
    grey = add_depth_noise(depth, k, np.random.default_rng(4), rgb=np.full((90, 160, 3), 128, np.uint8))
    np.testing.assert_array_equal(plain, grey)
    black = add_depth_noise(depth, k, np.random.default_rng(4), rgb=np.zeros((90, 160, 3), np.uint8))
    assert (black == 0).mean() > (plain == 0).mean() + 0.3
    assert ((plain == 0) <= (black == 0)).all()  # dropout only removes readings


# ============================================================================================ fixtures
def test_bin_walls_inner_faces_heights_and_closed_corners():
    hx, hy, h, t = 0.10, 0.15, 0.08, 0.01
    walls = bin_walls(hx, hy, h, t, (0.1, 0.2, 0.3, 1.0))
    assert len(walls) == 4 and all(b.kind == "bin_wall" and b.rgba == (0.1, 0.2, 0.3, 1.0) for b in walls)
    bounds = [b.mesh().bounds for b in walls]
    want = [
        [[hx, -hy - t, 0.0], [hx + t, hy + t, h]],  # +x wall: inner face at x = hx
        [[-hx - t, -hy - t, 0.0], [-hx, hy + t, h]],  # -x wall
        [[-hx - t, hy, 0.0], [hx + t, hy + t, h]],  # +y wall: inner face at y = hy
        [[-hx - t, -hy - t, 0.0], [hx + t, -hy, h]],  # -y wall
    ]
    for got, exp in zip(bounds, want):
        np.testing.assert_allclose(got, exp, atol=1e-12)
    for b in walls:
        m = b.mesh()
        assert m.is_watertight and m.volume > 0
    from edgegrasp.synth.fixtures import SceneFixtures

    whole = SceneFixtures(tuple(walls), True, 1.0, None).mesh()
    np.testing.assert_allclose(whole.bounds, [[-hx - t, -hy - t, 0], [hx + t, hy + t, h]], atol=1e-12)
    assert no_fixtures().mesh() is None


def test_plain_fixtures_are_none_and_draw_nothing():
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    fx = sample_fixtures(rng, AppearanceConfig())
    assert fx.boxes == () and not fx.is_bin and fx.floor_depth is None
    assert fx.table_half_extent == NO_FIXTURES_TABLE_HALF_EXTENT
    assert rng.bit_generator.state == state  # plain datasets keep their random streams


def _footprint(box) -> np.ndarray:
    """(4, 2) corners of a fixture's footprint on the table, in order."""
    sx, sy, _ = box.half_extents
    c = np.array([[sx, sy], [sx, -sy], [-sx, -sy], [-sx, sy]])
    return c @ box.pose[:2, :2].T + box.pose[:2, 3]


def _convex_overlap(p: np.ndarray, q: np.ndarray, tol: float = 1e-9) -> bool:
    """Separating-axis test of two convex polygons (corners in order)."""
    for poly in (p, q):
        for i in range(len(poly)):
            e = poly[(i + 1) % len(poly)] - poly[i]
            n = np.array([-e[1], e[0]])
            a, b = p @ n, q @ n
            if a.max() <= b.min() + tol or b.max() <= a.min() + tol:
                return False
    return True


def test_random_bin_scenes_have_four_walls_first_and_border_fixtures_outside_the_bin():
    f = BIN_ALWAYS.fixtures
    n_border = 0
    for seed in range(300):
        fx = sample_fixtures(np.random.default_rng(seed), BIN_ALWAYS)
        assert fx.is_bin
        kinds = [b.kind for b in fx.boxes]
        assert kinds[:4] == ["bin_wall"] * 4 and "bin_wall" not in kinds[4:]
        walls = fx.boxes[:4]
        hx = walls[0].pose[0, 3] - walls[0].half_extents[0]  # inner face of the +x wall
        hy = walls[2].pose[1, 3] - walls[2].half_extents[1]
        height = 2 * walls[0].half_extents[2]
        for half in (hx, hy):
            assert f.bin_half_extent[0] - 1e-12 <= half <= f.bin_half_extent[1] + 1e-12
        assert f.bin_wall_height[0] - 1e-12 <= height <= f.bin_wall_height[1] + 1e-12
        # the drop area (objects start within ±drop_half_extent) is inside the bin
        assert min(hx, hy) > TINY.physics.drop_half_extent
        outer = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * (
            hx + f.bin_wall_thickness,
            hy + f.bin_wall_thickness,
        )
        for b in fx.boxes[4:]:
            lo, hi = b.mesh().bounds
            if b.kind == "wall":
                assert lo[2] == pytest.approx(-(fx.floor_depth or 0.0))
                continue
            n_border += 1
            assert b.kind in ("plate", "box", "profile")  # profiles: robot-cell parts, placed alike
            assert lo[2] == pytest.approx(0.0, abs=1e-12)  # stands on the table
            r = np.hypot(*b.pose[:2, 3])
            assert r + max(b.half_extents[:2]) <= fx.table_half_extent + 1e-9
            corners = _footprint(b)
            assert np.abs(corners).max() <= fx.table_half_extent + 1e-9, (
                f"seed {seed}: {b.kind} overhangs the table"
            )
            assert not _convex_overlap(corners, outer), f"seed {seed}: {b.kind} at r={r:.3f} overlaps the bin"
    assert n_border > 300  # the loop did test plates and boxes


def test_random_fixtures_without_bins_and_with_floors():
    floors = 0
    for seed in range(100):
        fx = sample_fixtures(np.random.default_rng(seed), RANDOM)
        assert _same_fixtures(fx, sample_fixtures(np.random.default_rng(seed), RANDOM))  # seeded
        if fx.floor_depth is not None:
            floors += 1
            lo, hi = RANDOM.table.table_half_extent
            assert lo <= fx.table_half_extent <= hi
        for b in fx.boxes:
            if b.kind in ("plate", "box"):
                assert np.abs(_footprint(b)).max() <= fx.table_half_extent + 1e-9
    assert 0 < floors < 100


def _same_fixtures(a, b) -> bool:
    return len(a.boxes) == len(b.boxes) and all(
        x.kind == y.kind and x.half_extents == y.half_extents and np.array_equal(x.pose, y.pose)
        for x, y in zip(a.boxes, b.boxes)
    )


# ==================================================================================== render helpers
def test_tiled_quad_covers_the_table_and_mirrors_its_uvs_without_seams(tmp_path):
    path = tmp_path / "quad.obj"
    write_tiled_quad(path, half_extent=0.5, z=-0.3, tiles=4)
    v, vt, faces = [], [], []
    for line in path.read_text().splitlines():
        p = line.split()
        if p[0] == "v":
            v.append([float(x) for x in p[1:]])
        elif p[0] == "vt":
            vt.append([float(x) for x in p[1:]])
        elif p[0] == "f":
            faces.append([int(c.split("/")[0]) - 1 for c in p[1:]])
    v, vt, faces = np.array(v), np.array(vt), np.array(faces)
    assert len(v) == len(vt) == 4 * 16 and len(faces) == 2 * 16
    np.testing.assert_allclose(v.min(0), [-0.5, -0.5, -0.3])
    np.testing.assert_allclose(v.max(0), [0.5, 0.5, -0.3])
    assert set(np.unique(vt)) == {0.0, 1.0}
    # normals up (+z), so the top side faces the cameras
    tri = v[faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert (normals[:, 2] > 0).all()
    # total area = the square
    assert 0.5 * np.linalg.norm(normals, axis=1).sum() == pytest.approx(1.0)
    # seamless: coincident vertices of neighbouring tiles carry the same UV
    key = [tuple(np.round(p, 6)) for p in v]
    seen: dict = {}
    for k, uv in zip(key, vt):
        seen.setdefault(k, set()).add(tuple(uv))
    assert all(len(s) == 1 for s in seen.values())
    # and the UV follows x, y inside the first tile: u = (x + 0.5) / 0.25
    first = (v[:, 0] <= -0.25 + 1e-9) & (v[:, 1] <= -0.25 + 1e-9)
    np.testing.assert_allclose(vt[first, 0], (v[first, 0] + 0.5) / 0.25, atol=1e-9)
    np.testing.assert_allclose(vt[first, 1], (v[first, 1] + 0.5) / 0.25, atol=1e-9)


def test_scene_intrinsics_plain_is_graspnets_random_is_jittered_in_range():
    base = GRASPNET_REALSENSE.scaled(640, 360)
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    assert _scene_intrinsics(TINY, rng) == base
    assert rng.bit_generator.state == state
    cfg = replace(TINY, appearance=RANDOM)
    cam = RANDOM.camera
    ks = [_scene_intrinsics(cfg, np.random.default_rng(s)) for s in range(50)]
    for k in ks:
        assert (k.width, k.height) == (640, 360)
        assert cam.focal_scale[0] - 1e-9 <= k.fx / base.fx <= cam.focal_scale[1] + 1e-9
        assert k.fx / base.fx == pytest.approx(k.fy / base.fy)
        assert abs(k.cx - base.cx) <= cam.principal_jitter * 640 + 1e-9
        assert abs(k.cy - base.cy) <= cam.principal_jitter * 360 + 1e-9
    assert len({round(k.fx, 6) for k in ks}) == 50
    assert _scene_intrinsics(cfg, np.random.default_rng(7)) == ks[7]


# ============================================================================== config defaults, resume
def test_with_defaults_fills_missing_keys_recursively():
    stored = {"a": 1, "b": {"c": 2}, "x": [1, 2]}
    defaults = {"a": 0, "b": {"c": 0, "d": 3, "e": {"f": 4}}, "g": {"h": 5}, "x": [9]}
    out = _with_defaults(stored, defaults)
    assert out == {"a": 1, "b": {"c": 2, "d": 3, "e": {"f": 4}}, "g": {"h": 5}, "x": [1, 2]}
    assert stored == {"a": 1, "b": {"c": 2}, "x": [1, 2]}  # not modified
    # a stored non-dict value where the default is a dict stays as stored
    assert _with_defaults({"b": 7}, {"b": {"c": 1}}) == {"b": 7}
    # an old config without the new fields reads as the current plain default
    now = json.loads(json.dumps(TINY.to_dict(), default=list))
    old = json.loads(json.dumps(now))
    del old["appearance"], old["library"]["household_dir"]
    assert _with_defaults(old, json.loads(json.dumps(type(TINY)().to_dict(), default=list))) == now


def test_presets_and_cli_appearance_overrides():
    assert get_preset("tiny").appearance.mode == "plain"
    assert get_preset("small").appearance.mode == "random"
    assert get_preset("benchmark").appearance.mode == "random"
    assert get_preset("small").with_overrides(appearance="plain").appearance.mode == "plain"
    cfg = TINY.with_overrides(appearance="random", household_dir="/some/where")
    assert cfg.appearance.mode == "random" and cfg.library.household_dir == "/some/where"
    assert cfg.appearance.fixtures == FixtureLookConfig()  # only the mode changes
    from edgegrasp.cli.main import build_parser

    args = build_parser().parse_args(
        ["synth", "out", "--preset", "small", "--appearance", "plain", "--household-dir", "ycb"]
    )
    assert args.appearance == "plain" and str(args.household_dir) == "ycb"
    assert build_parser().parse_args(["synth", "out"]).appearance is None  # the preset decides
    with pytest.raises(SystemExit):
        build_parser().parse_args(["synth", "out", "--appearance", "fancy"])


# ===================================================================================== tiny dataset
RANDOM_TINY = TINY.with_overrides(appearance="random")
FIXTURE_SURFACE_TOL_M = 0.003
"""A back-projected pixel this close to a fixture box counts as a fixture pixel (depth noise ≈ 1 mm)."""
OBJECT_CLEARANCE_M = 0.01
"""... unless it is this close to an object's surface (contact, silhouette pixels)."""


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    """(random root, plain root): the tiny preset with ``--appearance random`` through the CLI, and the
    plain tiny dataset made from the same objects (copied, so only its scenes are rendered again)."""
    base = tmp_path_factory.mktemp("appearance")
    rnd = base / "random"
    assert main(["synth", str(rnd), "--preset", "tiny", "--appearance", "random", "--quiet"]) == 0
    plain = base / "plain"
    plain.mkdir()
    for part in ("models", "grasp_label"):
        shutil.copytree(rnd / part, plain / part)
    shutil.copytree(state_dir(rnd) / "objects", state_dir(plain) / "objects")
    summary = run_synth(plain, TINY, progress=False)
    assert summary.objects_made == 0 and summary.scenes_made == 2
    return rnd, plain


def test_random_dataset_layout_and_render_meshes(datasets):
    rnd, _ = datasets
    ds = GraspNetDataset(rnd)
    assert ds.scenes_on_disk() == [0, 1]
    assert json.loads((state_dir(rnd) / "config.json").read_text())["appearance"]["mode"] == "random"
    library = json.loads((rnd / "object_library.json").read_text())["objects"]
    for obj in library:  # random mode textures every object: each has a render mesh with UVs
        text = (state_dir(rnd) / "visual" / f"{obj['obj_id']:03d}.obj").read_text()
        assert "\nvt " in text and "\nf " in text


def test_random_images_differ_from_the_plain_ones(datasets):
    rnd, plain = datasets
    a, b = GraspNetDataset(rnd), GraspNetDataset(plain)
    for scene in (0, 1):
        assert a.object_ids(scene) == b.object_ids(scene)
        for ann in (0, 1):
            fa, fb = a.frame(scene, ann), b.frame(scene, ann)
            assert fa.rgb.shape == fb.rgb.shape == (360, 640, 3)
            diff = np.abs(fa.rgb.astype(int) - fb.rgb.astype(int)).mean()
            assert diff > 10, f"scene {scene} view {ann}: random image barely differs ({diff:.1f})"
        assert not np.allclose(a.intrinsics(scene, 0).matrix, b.intrinsics(scene, 0).matrix)
    # the plain dataset keeps GraspNet's camera
    np.testing.assert_allclose(b.intrinsics(0, 0).matrix, GRASPNET_REALSENSE.scaled(640, 360).matrix)


def test_random_intrinsics_are_in_range_and_the_depth_agrees_with_the_written_camera(datasets):
    rnd, _ = datasets
    ds = GraspNetDataset(rnd)
    base = GRASPNET_REALSENSE.scaled(640, 360)
    for scene in (0, 1):
        k = ds.intrinsics(scene, 0)
        assert RANDOM.camera.focal_scale[0] - 1e-6 <= k.fx / base.fx <= RANDOM.camera.focal_scale[1] + 1e-6
        for ann in ds.ann_ids(scene):
            frame = ds.frame(scene, ann)
            points = frame.point_map()
            for obj_id, pose in ds.object_poses(scene, ann).items():
                mask = (frame.label == obj_id + 1) & (frame.depth > 0)
                if mask.sum() < 50:
                    continue
                mesh = ds.model_mesh(obj_id).copy().apply_transform(pose)
                sample = points[mask][:: max(1, mask.sum() // 300)]
                assert np.median(surface_distance(mesh, sample)) < 0.004, (scene, ann, obj_id)


def _scene_records(root: Path) -> list[dict]:
    """The per-scene records of the runs that made scenes (``.synth/runs/*.json``)."""
    runs = [json.loads(p.read_text()) for p in sorted((state_dir(root) / "runs").glob("*.json"))]
    return [s for run in runs for s in run["scenes"]]


def _scene_fixtures(scene: int):
    return sample_fixtures(np.random.default_rng(_seed(RANDOM_TINY.seed, _STREAM_SCENE_LOOK, scene)), RANDOM)


def _box_distance(box, points: np.ndarray) -> np.ndarray:
    """(N,) signed distance of table-frame points to a fixture box, m (negative inside)."""
    inv = np.linalg.inv(box.pose)
    local = points @ inv[:3, :3].T + inv[:3, 3]
    q = np.abs(local) - np.asarray(box.half_extents)
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


def test_fixture_pixels_are_labelled_background(datasets):
    rnd, _ = datasets
    ds = GraspNetDataset(rnd)
    recorded = {s["scene_id"]: s["fixtures"] for s in _scene_records(rnd)}
    n_fixture_pixels = 0
    for scene in (0, 1):
        fixtures = _scene_fixtures(scene)
        assert [b.kind for b in fixtures.boxes] == recorded[scene]  # the same draw as the pipeline's
        assert fixtures.boxes, "the tiny random scenes have fixtures (seed 0)"
        table_from_cam0 = ds.cam0_wrt_table(scene)
        for ann in ds.ann_ids(scene):
            frame = ds.frame(scene, ann)
            valid = frame.depth > 0
            cam_to_table = table_from_cam0 @ ds.camera_pose(scene, ann)
            pts = frame.point_map()[valid].astype(np.float64) @ cam_to_table[:3, :3].T + cam_to_table[:3, 3]
            labels = frame.label[valid]
            near_fixture = np.min([np.abs(_box_distance(b, pts)) for b in fixtures.boxes], axis=0)
            cand = np.nonzero(near_fixture < FIXTURE_SURFACE_TOL_M)[0]
            if not len(cand):
                continue
            clear = np.ones(len(cand), bool)
            for obj_id, pose in ds.object_poses(scene, ann).items():
                mesh = ds.model_mesh(obj_id).copy().apply_transform(cam_to_table @ pose)
                lo, hi = mesh.bounds
                inside_box = (
                    (pts[cand] > lo - OBJECT_CLEARANCE_M) & (pts[cand] < hi + OBJECT_CLEARANCE_M)
                ).all(1)
                if inside_box.any():
                    idx = np.nonzero(inside_box)[0]
                    clear[idx] &= surface_distance(mesh, pts[cand][idx], spacing=1e-3) > OBJECT_CLEARANCE_M
            fixture_labels = labels[cand[clear]]
            n_fixture_pixels += len(fixture_labels)
            assert (fixture_labels == 0).all(), (
                f"scene {scene} view {ann}: {int((fixture_labels != 0).sum())} fixture pixels labelled "
                f"{np.unique(fixture_labels[fixture_labels != 0])}"
            )
    assert n_fixture_pixels > 2000, f"fixtures barely visible ({n_fixture_pixels} px)"


def test_random_datasets_are_deterministic_by_seed(datasets, tmp_path):
    """The same seed makes the same random-appearance files, byte for byte (the .mat header holds the
    date); the colour PNGs (``synth.png``) are ordinary RGB PNGs."""
    rnd, _ = datasets
    again = tmp_path / "again"
    again.mkdir()
    for part in ("models", "grasp_label"):
        shutil.copytree(rnd / part, again / part)
    shutil.copytree(state_dir(rnd) / "objects", state_dir(again) / "objects")
    assert run_synth(again, RANDOM_TINY, progress=False).scenes_made == 2
    files = sorted(p.relative_to(rnd) for p in (rnd / "scenes").rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(again) for p in (again / "scenes").rglob("*") if p.is_file())
    assert any(f.suffix == ".png" and "rgb" in f.parts for f in files)
    for f in files:
        a, b = (rnd / f).read_bytes(), (again / f).read_bytes()
        if f.suffix == ".mat":  # MATLAB 5 header: 116 bytes of text with the creation date
            a, b = a[116:], b[116:]
        assert a == b, f"{f} differs between two runs with the same seed"
    for p in sorted((state_dir(rnd) / "visual").glob("*")):
        assert p.read_bytes() == (state_dir(again) / "visual" / p.name).read_bytes()


def test_random_frames_hold_the_files_write_frame_writes(datasets, tmp_path):
    """``write_frame`` with synth's fast colour encoder (random views) writes what the default writes: the
    same files, the same bytes but for the colour PNG's encoding, which decodes to the same image."""
    from edgegrasp.data.graspnet_writer import GraspNetWriter
    from edgegrasp.data.images import read_depth, read_rgb
    from edgegrasp.synth.png import write_rgb_fast

    rnd, _ = datasets
    ds = GraspNetDataset(rnd)
    frame = ds.frame(0, 1)
    k = ds.intrinsics(0, 1)
    ids = ds.object_ids(0)
    poses = {i: np.eye(4) for i in ids}
    depth = read_depth(ds.layout.depth(0, 1))
    label = frame.label
    roots = {}
    for how in ("write_frame", "random"):
        root = tmp_path / how
        writer = GraspNetWriter(root, "realsense")
        writer.write_scene(0, ids, k.matrix, np.eye(4)[None].repeat(2, 0), np.eye(4))
        args = (0, 1, frame.rgb, depth, label, poses, k, 1000.0)
        if how == "random":
            writer.write_frame(*args, object_names={i: f"obj{i}" for i in ids}, rgb_writer=write_rgb_fast)
        else:
            writer.write_frame(*args, object_names={i: f"obj{i}" for i in ids})
        roots[how] = root
    a, b = roots["write_frame"], roots["random"]
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    for f in files:
        x, y = (a / f).read_bytes(), (b / f).read_bytes()
        if "rgb" in f.parts:
            np.testing.assert_array_equal(read_rgb(a / f), read_rgb(b / f))
            continue
        if f.suffix == ".mat":
            x, y = x[116:], y[116:]
        assert x == y, f


def test_resuming_with_the_same_args_makes_nothing_new(datasets):
    rnd, _ = datasets
    files = {p: p.read_bytes() for p in rnd.rglob("*") if p.is_file() and "runs" not in p.parts}
    runs_before = set((state_dir(rnd) / "runs").glob("*.json"))
    assert main(["synth", str(rnd), "--preset", "tiny", "--appearance", "random", "--quiet"]) == 0
    after = {p for p in rnd.rglob("*") if p.is_file() and "runs" not in p.parts}
    assert after == set(files)
    changed = sorted(str(p.relative_to(rnd)) for p, data in files.items() if p.read_bytes() != data)
    assert changed == []
    new_runs = set((state_dir(rnd) / "runs").glob("*.json")) - runs_before
    for run in new_runs:
        data = json.loads(run.read_text())
        assert data["objects"] == [] and data["scenes"] == []


def test_resuming_random_with_plain_appearance_is_refused(datasets, capsys):
    rnd, plain = datasets
    with pytest.raises(InputError, match="different configuration"):
        run_synth(rnd, TINY, progress=False)
    with pytest.raises(InputError, match="different configuration"):
        run_synth(plain, RANDOM_TINY, progress=False)
    assert main(["synth", str(rnd), "--preset", "tiny", "--appearance", "plain", "--quiet"]) == 2
    assert "different configuration" in capsys.readouterr().err


def test_a_dataset_written_before_the_appearance_fields_resumes_as_plain(datasets, tmp_path):
    _, plain = datasets
    old = tmp_path / "old"
    shutil.copytree(plain, old)
    path = state_dir(old) / "config.json"
    config = json.loads(path.read_text())
    del config["appearance"], config["library"]["household_dir"]
    path.write_text(json.dumps(config))
    summary = run_synth(old, TINY, progress=False)
    assert summary.scenes_made == 0 and summary.objects_made == 0
    with pytest.raises(InputError, match="different configuration"):
        run_synth(old, RANDOM_TINY, progress=False)


@pytest.fixture(scope="module")
def bin_dataset(datasets, tmp_path_factory):
    """The tiny random dataset's objects in two bin scenes (``bin_probability = 1``), via ``run_synth``."""
    rnd, _ = datasets
    root = tmp_path_factory.mktemp("bin") / "bin"
    root.mkdir()
    for part in ("models", "grasp_label"):
        shutil.copytree(rnd / part, root / part)
    shutil.copytree(state_dir(rnd) / "objects", state_dir(root) / "objects")
    config = replace(RANDOM_TINY, appearance=BIN_ALWAYS)
    summary = run_synth(root, config, progress=False)
    assert summary.objects_made == 0 and summary.scenes_made == 2
    return root, config


def test_bin_scenes_keep_their_objects_inside_and_label_grasps_against_the_walls(bin_dataset):
    from edgegrasp.synth.objects import ObjectSource, clean_mesh

    root, config = bin_dataset
    ds = GraspNetDataset(root)
    recorded = {s["scene_id"]: s for s in _scene_records(root)}
    library = {o["obj_id"]: o for o in json.loads((root / "object_library.json").read_text())["objects"]}
    cleans = {}
    for scene in (0, 1):
        assert recorded[scene]["bin"] and recorded[scene]["fixtures"][:4] == ["bin_wall"] * 4
        fixtures = sample_fixtures(
            np.random.default_rng(_seed(config.seed, _STREAM_SCENE_LOOK, scene)), config.appearance
        )
        walls = fixtures.boxes[:4]
        hx = walls[0].pose[0, 3] - walls[0].half_extents[0]
        hy = walls[2].pose[1, 3] - walls[2].half_extents[1]
        table_from_cam0 = ds.cam0_wrt_table(scene)
        obj_ids = ds.object_ids(scene)
        poses = np.stack([table_from_cam0 @ ds.object_poses(scene, 0)[i] for i in obj_ids])
        meshes = []
        for i, pose in zip(obj_ids, poses):
            if i not in cleans:
                o = library[i]
                cleans[i] = clean_mesh(
                    ObjectSource(
                        o["name"],
                        o["family"],
                        o["path"],
                        tuple(o["scale"]),
                        tuple(o["rgba"]),
                        o["compound"],
                        o["texture"],
                        o["has_uv"],
                    )
                )
            posed = cleans[i].mesh.copy().apply_transform(pose)
            lo, hi = posed.bounds
            # settled inside the bin: the whole object within the inner walls (physics keeps it there)
            assert lo[0] > -hx - 1e-3 and hi[0] < hx + 1e-3 and lo[1] > -hy - 1e-3 and hi[1] < hy + 1e-3, (
                scene,
                i,
                lo,
                hi,
                hx,
                hy,
            )
            meshes.append(posed)
        labels = [ds.grasp_labels(i) for i in obj_ids]
        stored = ds.collision_labels(scene)
        objects_only = trimesh.util.concatenate(meshes)
        with_walls = trimesh.util.concatenate(meshes + [fixtures.mesh()])
        free_no_walls = [~c for c in scene_collision_labels(labels, poses, objects_only)]
        free_walls = [~c for c in scene_collision_labels(labels, poses, with_walls)]
        n_blocked = 0
        for k, i in enumerate(obj_ids):
            assert not (free_walls[k] & ~free_no_walls[k]).any()  # walls only take grasps away
            n_blocked += int((free_no_walls[k] & ~free_walls[k]).sum())
            # the dataset's labels are the ones with the walls (up to poses stored in float32)
            agree = (~stored[k] == free_walls[k]).mean()
            assert agree > 0.999, (scene, i, agree)
        assert n_blocked > 0, f"scene {scene}: the bin walls block no grasp"


# ================================================================================ bins and collisions
CUBE_HALF = 0.02
"""Half side of the test cube, m; it rests on the table, centre at z = CUBE_HALF."""


def _cube_scene(walls_half: float | None, wall_height: float = 0.055) -> trimesh.Trimesh:
    cube = trimesh.creation.box(extents=(2 * CUBE_HALF,) * 3).apply_translation([0, 0, CUBE_HALF])
    if walls_half is None:
        return cube
    walls = bin_walls(walls_half, walls_half, wall_height, 0.012, (0.5, 0.5, 0.5, 1.0))
    return trimesh.util.concatenate([cube] + [w.mesh() for w in walls])


def _pose() -> np.ndarray:
    pose = np.eye(4)
    pose[2, 3] = CUBE_HALF
    return pose


def _top_down_label(width: float = 0.06, n_views: int = 300, n_angles: int = 12) -> tuple[GraspLabels, tuple]:
    """One label point at the cube's top centre; only the most vertical view with the closing axis
    nearest table y is a grasp (score 0.5, width ``width``, depth 0.02). Returns (labels, its index)."""
    views = grasp_views(n_views)
    v = int(np.argmax(views[:, 2]))  # approach = -view: the most downward one
    rot = views_to_rotation(-views[v][None, :], np.arange(n_angles) * np.pi / n_angles)  # (A, 3, 3)
    a = int(np.argmax(np.abs(rot[:, 1, 1])))  # closing axis (column 1) nearest ±y
    assert rot[a, 2, 0] < -0.99 and abs(rot[a, 1, 1]) > 0.96  # approach ≈ down, closing ≈ ±y
    depths = np.array([0.01, 0.02, 0.03, 0.04])
    shape = (1, n_views, n_angles, len(depths))
    scores = np.full(shape, -1.0, np.float16)
    scores[0, v, a, 1] = 0.5
    offsets = np.zeros(shape + (3,), np.float16)
    offsets[..., 0] = (np.arange(n_angles) * np.pi / n_angles)[None, None, :, None]
    offsets[..., 1] = depths
    offsets[..., 2] = width
    points = np.array([[0.0, 0.0, CUBE_HALF]], np.float32)
    labels = GraspLabels(points, np.array([[0, 0, 1]], np.float32), offsets, scores, np.zeros(shape, bool))
    return labels, (0, v, a, 1)


def test_a_top_down_grasp_by_hand_collides_with_close_bin_walls_only():
    """Hand case: a 4 cm cube, a top-down grasp at its top centre, width 6 cm, depth 2 cm: the fingers
    sit at 3–4 cm from the centre and reach from z = 6 cm down to 2 cm. Bin walls with inner faces at
    ±3.5 cm (5.5 cm high) cut through the fingers; walls at ±6 cm do not; no walls: free."""
    labels, idx = _top_down_label()
    g = GRASPNET_GRIPPER
    assert (g.finger_width, g.base_depth, g.height) == (0.01, 0.02, 0.02)  # the numbers above
    free = {}
    for name, half in (("none", None), ("far", 0.06), ("close", 0.035)):
        coll = scene_collision_labels([labels], _pose()[None], _cube_scene(half))[0]
        assert coll.sum() == coll.size - (0 if coll[idx] else 1)  # only the one grasp can be free
        free[name] = not coll[idx]
    assert free == {"none": True, "far": True, "close": False}


def test_close_bin_walls_only_turn_free_grasps_into_colliding_ones():
    cube = trimesh.creation.box(extents=(2 * CUBE_HALF,) * 3)
    eval_points = voxel_average(np.asarray(dense_mesh(cube).vertices))
    labels = label_object(cube, eval_points, AntipodalConfig(max_points=12), seed=0)
    assert labels.good.sum() > 500
    pose = _pose()
    free = {}
    for name, half in (("none", None), ("far", 0.12), ("close", 0.035)):
        coll = scene_collision_labels([labels], pose[None], _cube_scene(half))[0]
        assert coll.shape == labels.scores.shape
        assert (coll | labels.good).all()  # non-grasps always collide
        free[name] = ~coll
    assert free["none"].sum() > 100
    assert not (free["far"] & ~free["none"]).any() and not (free["close"] & ~free["far"]).any()
    assert (free["none"] & ~free["close"]).sum() > 0.1 * free["none"].sum()  # close walls block many
    assert free["close"].sum() > 0  # ...but not every grasp (straight down between the walls)


def test_fixtures_are_saved_and_a_resume_restores_a_missing_file(datasets):
    """Every random-look scene saves its fixtures (what simgrasp replays); the file is the scene's own
    draw (``scene_fixtures``), and rerunning the command on a dataset that lacks it (made before it was
    written) writes it back byte for byte without rendering a scene again."""
    from edgegrasp.synth.fixtures import FIXTURES_FILE, fixtures_to_dict, read_scene_fixtures
    from edgegrasp.synth.pipeline import scene_fixtures

    rnd, _ = datasets
    ds = GraspNetDataset(rnd)
    kinds = []
    for scene_id in ds.scenes_on_disk():
        saved = read_scene_fixtures(ds.layout.scene_dir(scene_id))
        assert saved is not None
        drawn = fixtures_to_dict(scene_fixtures(RANDOM_TINY, scene_id))
        assert fixtures_to_dict(saved) == drawn
        kinds += [b.kind for b in saved.boxes]
    assert kinds, "the tiny random scenes have no fixture at all"
    path = ds.layout.scene_dir(0) / FIXTURES_FILE
    before = path.read_bytes()
    path.unlink()
    summary = run_synth(rnd, RANDOM_TINY, progress=False)
    assert summary.scenes_made == 0 and path.read_bytes() == before
