"""Fixture looks (``--appearance random``): textured, metallic and perforated plates, boxes and walls;
their UV boxes, config validation, placement (more and larger plates, near ones outside the drop
area), label 0 and the collision mesh, and the missing depth of shiny fixtures."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from edgegrasp.synth.appearance import FIXTURE_FLAT_KIND, AppearanceConfig, FixtureLookConfig
from edgegrasp.synth.depth_noise import add_depth_noise
from edgegrasp.synth.fixtures import (
    BoxFixture,
    SceneFixtures,
    _footprint,
    _overlaps_rectangle,
    draw_fixture_look,
    draw_profile_look,
    sample_fixtures,
)
from edgegrasp.synth.presets import TINY
from edgegrasp.synth.render import GRASPNET_REALSENSE, RenderLook, SceneRenderer, look_at
from edgegrasp.synth.textures import MetalColorConfig, hole_grid, metal_color
from edgegrasp.synth.visual_mesh import box_face_uv_mesh

RANDOM = AppearanceConfig(mode="random")
"""Random appearance with the default fixture ranges."""
PLATE_HALF = (0.15, 0.1, 0.01)
"""Half sides of the test plate, m (30 × 20 × 2 cm)."""
CAMERA_HEIGHT = 0.45
"""Height of the straight-down test camera above the table, m."""
CENTRE_WINDOW_PX = 40
"""Half side of the image window at the image centre that the test plate fills, px (at 320 × 180)."""


def _only(kind: str, **fixture_fields) -> AppearanceConfig:
    """Random appearance whose fixtures all get the texture kind ``kind``."""
    fx = replace(FixtureLookConfig(), texture_kinds=(kind,), texture_weights=(1.0,), **fixture_fields)
    return replace(RANDOM, fixtures=fx)


def _plate(cfg: AppearanceConfig, seed: int = 0) -> SceneFixtures:
    """One plate of ``PLATE_HALF`` at the table centre with a look drawn from ``cfg``."""
    look, rgb = draw_fixture_look(np.random.default_rng(seed), cfg, 2 * max(PLATE_HALF))
    pose = np.eye(4)
    pose[2, 3] = PLATE_HALF[2]
    box = BoxFixture(PLATE_HALF, pose, (*(float(c) for c in rgb), 1.0), "plate", look)
    return SceneFixtures((box,), False, 1.0, None)


def _shoot(fixtures: SceneFixtures):
    """A straight-down 320 × 180 view of the table centre (plain table) with ``fixtures``."""
    k = GRASPNET_REALSENSE.scaled(320, 180)
    cam = look_at(np.array([0.0, 1e-4, CAMERA_HEIGHT]), np.zeros(3))
    with SceneRenderer([], np.zeros((0, 4, 4)), look=RenderLook(fixtures=fixtures)) as r:
        return r.render(cam, k, np.random.default_rng(0)), k


def _centre(a: np.ndarray) -> np.ndarray:
    h, w = a.shape[:2]
    c = CENTRE_WINDOW_PX
    return a[h // 2 - c : h // 2 + c, w // 2 - c : w // 2 + c]


# ================================================================================== looks and textures
@pytest.mark.parametrize("kind", FixtureLookConfig().texture_kinds)
def test_every_fixture_kind_draws_a_seeded_look(kind):
    cfg = _only(kind)
    look, rgb = draw_fixture_look(np.random.default_rng(3), cfg, 0.3)
    again, _ = draw_fixture_look(np.random.default_rng(3), cfg, 0.3)
    assert look.kind == kind and rgb.shape == (3,) and 0 <= rgb.min() and rgb.max() <= 1
    if kind == FIXTURE_FLAT_KIND:
        assert look.texture is None
        return
    lo, hi = cfg.fixtures.texture_px
    assert look.texture.dtype == np.uint8 and look.texture.shape[2] == 3
    assert lo <= look.texture.shape[0] == look.texture.shape[1] <= hi
    assert look.texture_side == pytest.approx(0.3)
    np.testing.assert_array_equal(look.texture, again.texture)
    assert look.texture.reshape(-1, 3).std(axis=0).max() > 1.0  # not one flat colour


def test_metal_colours_are_grey_or_dark():
    import colorsys

    cfg = MetalColorConfig()
    rng = np.random.default_rng(0)
    for _ in range(300):
        h, s, v = colorsys.rgb_to_hsv(*metal_color(rng, cfg))
        if v > cfg.dark_value[1] + 1e-9:  # aluminium or steel: almost no saturation
            assert s <= cfg.grey_saturation[1] + 1e-6
        else:
            assert s <= cfg.anodised_saturation[1] + 1e-6


def test_brushed_metal_streaks_run_along_one_axis():
    look, _ = draw_fixture_look(np.random.default_rng(1), _only("brushed"), 0.3)
    g = look.texture.astype(float).mean(axis=2)
    along_u = np.abs(np.diff(g, axis=1)).mean()
    along_v = np.abs(np.diff(g, axis=0)).mean()
    assert max(along_u, along_v) > 2 * min(along_u, along_v)  # anisotropic


def test_hole_grid_drills_dark_round_holes_at_the_given_pitch():
    size, pitch, radius = 256, 32.0, 6.0
    base = np.full((size, size, 3), 0.7, np.float32)
    img = hole_grid(base, np.random.default_rng(0), pitch, radius, keep=1.0, bolt_share=0.0, stagger=False)
    dark = img.mean(axis=2) < 0.2
    assert dark.mean() == pytest.approx(np.pi * radius**2 / pitch**2, rel=0.2)
    sparse = hole_grid(base, np.random.default_rng(0), pitch, radius, keep=0.3, bolt_share=0.0, stagger=True)
    assert (sparse.mean(axis=2) < 0.2).mean() < 0.6 * dark.mean()


def test_box_face_uvs_keep_one_metric_scale_on_every_face():
    half, side = (0.15, 0.05, 0.01), 0.32
    vertices, faces, uv = box_face_uv_mesh(half, side)
    assert faces.shape == (12, 3) and uv.shape == (12, 3, 2)
    assert uv.min() >= 0 and uv.max() <= 1
    tri = vertices[faces]
    for f in range(12):  # UV distances are metric distances / side on every face
        for a, b in ((0, 1), (1, 2)):
            assert np.linalg.norm(uv[f, a] - uv[f, b]) == pytest.approx(
                np.linalg.norm(tri[f, a] - tri[f, b]) / side
            )
    with pytest.raises(ValueError, match="longest side"):
        box_face_uv_mesh(half, 0.2)


# ================================================================================== config validation
@pytest.mark.parametrize(
    "field, value, match",
    [
        ("plate_size", (0.3, 0.1), "plate_size"),
        ("plate_height", (0.0, 0.05), "plate_height"),
        ("hole_keep", (0.5, 1.5), "hole_keep"),
        ("shiny_drop_prob", (-0.1, 0.5), "shiny_drop_prob"),
        ("plates", (3, 1), "plates"),
        ("texture_px", (128.5, 512), "texture_px"),
        ("metal_probability", 1.5, "metal_probability"),
        ("keepout_half_extent", 0.0, "keepout_half_extent"),
        ("texture_kinds", ("flat", "marble"), "marble"),
        ("texture_weights", (1.0, 2.0), "texture_weights"),
        ("ring", (0.3,), "ring"),
        ("metal", MetalColorConfig(dark_value=(0.3, 0.1)), "dark_value"),
    ],
)
def test_bad_fixture_ranges_are_a_named_value_error(field, value, match):
    with pytest.raises(ValueError, match=match):
        replace(FixtureLookConfig(), **{field: value})


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("plate_height", (0.0, 0.05), r"fixtures.plate_height must be > 0 \(each value\), got \(0.0, 0.05\)"),
        ("plate_size", (0.3, 0.1), r"fixtures.plate_size must be a range with min <= max, got \(0.3, 0.1\)"),
        ("hole_keep", (0.5, 1.5), r"appearance.fixtures.hole_keep must be in \[0, 1\] \(each value\)"),
        ("metal_probability", 1.5, r"appearance.fixtures.metal_probability must be in \[0, 1\], got 1.5"),
        ("placement_tries", 0, "appearance.fixtures.placement_tries must be ≥ 1, got 0"),
        ("plates", (3, 1), "appearance.fixtures.plates must be integers"),
    ],
)
def test_fixture_config_errors_are_config_errors_naming_field_and_value(field, value, message):
    from edgegrasp.errors import ConfigError

    with pytest.raises(ConfigError, match=message):
        replace(FixtureLookConfig(), **{field: value})
    with pytest.raises(ConfigError, match="appearance.mode"):
        AppearanceConfig(mode="fancy")


# =========================================================================================== placement
def test_plates_are_varied_and_never_reach_into_the_drop_area():
    f = RANDOM.fixtures
    sizes, nearest, farthest, per_scene = [], [], [], []
    for seed in range(200):
        fx = sample_fixtures(np.random.default_rng(seed), RANDOM)
        plates = [b for b in fx.boxes if b.kind == "plate"]
        per_scene.append(len(plates))
        for b in fx.boxes:
            if b.kind not in ("plate", "box"):
                continue
            corners = _footprint(b.half_extents[:2], b.pose)
            assert not _overlaps_rectangle(corners, f.keepout_half_extent, f.keepout_half_extent)
            assert f.keepout_half_extent > TINY.physics.drop_half_extent
            assert np.abs(corners).max() <= fx.table_half_extent + 1e-9
            if b.kind == "plate":
                sizes.append(2 * max(b.half_extents[:2]))
                assert f.plate_height[0] - 1e-12 <= 2 * b.half_extents[2] <= f.plate_height[1] + 1e-12
                nearest.append(np.abs(corners).max(axis=1).min())  # Chebyshev distance of the nearest corner
                farthest.append(np.abs(corners).max())
            assert b.look is not None and b.rgba[3] == 1.0
    assert f.plates[1] <= max(per_scene) <= f.plates[1] + 1 and min(per_scene) == 0  # + a base plate
    assert max(sizes) > 0.3  # large plates occur
    assert min(nearest) < f.keepout_half_extent + 0.03  # some plates sit right beside the drop area
    assert max(farthest) > 0.6  # and some reach the image border


def test_fixtures_share_one_texture_per_bin_and_are_in_the_collision_mesh():
    cfg = replace(RANDOM, fixtures=replace(FixtureLookConfig(), bin_probability=1.0))
    fx = sample_fixtures(np.random.default_rng(5), cfg)
    walls = fx.boxes[:4]
    assert len({id(w.look) for w in walls}) == 1
    mesh = fx.mesh()
    assert len(mesh.faces) == 12 * len(fx.boxes)
    for b in fx.boxes:
        lo, hi = b.mesh().bounds
        assert (mesh.bounds[0] <= lo + 1e-12).all() and (hi <= mesh.bounds[1] + 1e-12).all()


# ============================================================================================= render
def test_a_textured_plate_renders_textured_as_background_and_a_flat_one_flat():
    textured, k = _shoot(_plate(_only("perforated", metal_probability=1.0, shiny_probability=0.0)))
    flat, _ = _shoot(_plate(_only(FIXTURE_FLAT_KIND, metal_probability=1.0, shiny_probability=0.0)))
    plate_z = CAMERA_HEIGHT - 2 * PLATE_HALF[2]
    for shot in (textured, flat):
        np.testing.assert_allclose(_centre(shot.depth), plate_z, atol=2e-3)  # the plate fills the window
        assert (_centre(shot.label) == 0).all()  # fixtures are background
        assert shot.depth_drop is None  # not shiny
    assert _centre(textured.rgb).reshape(-1, 3).std(axis=0).max() > 8.0
    assert _centre(flat.rgb).reshape(-1, 3).std(axis=0).max() < 2.0


def test_a_shiny_fixture_loses_depth_where_the_renderer_says():
    cfg = _only("brushed", metal_probability=1.0, shiny_probability=1.0, shiny_drop_prob=(0.5, 0.5))
    fixtures = _plate(cfg)
    assert fixtures.boxes[0].look.depth_drop == 0.5
    shot, k = _shoot(fixtures)
    assert (_centre(shot.depth_drop) == 0.5).all()
    assert shot.depth_drop[0, 0] == 0.0  # the table around it keeps its depth
    clean = add_depth_noise(shot.depth, k, np.random.default_rng(2), rgb=shot.rgb)
    shiny = add_depth_noise(shot.depth, k, np.random.default_rng(2), rgb=shot.rgb, depth_drop=shot.depth_drop)
    assert ((clean == 0) <= (shiny == 0)).all()  # only removes readings
    lost = (_centre(shiny) == 0).mean() - (_centre(clean) == 0).mean()
    assert lost == pytest.approx(0.5, abs=0.2)
    zero = add_depth_noise(
        shot.depth, k, np.random.default_rng(2), rgb=shot.rgb, depth_drop=np.zeros_like(shot.depth_drop)
    )
    np.testing.assert_array_equal(zero, clean)  # the same random draws: nothing else changes


def test_robot_cell_parts_come_last_and_move_no_earlier_draw():
    off = replace(RANDOM, fixtures=replace(RANDOM.fixtures, profiles=(0, 0), base_plate_probability=0.0))
    with_parts = 0
    for seed in range(60):
        before = sample_fixtures(np.random.default_rng(seed), off).boxes
        now = sample_fixtures(np.random.default_rng(seed), RANDOM).boxes
        assert len(now) >= len(before)
        for a, b in zip(before, now):  # the first fixtures are the same, look and all
            assert a.kind == b.kind and a.half_extents == b.half_extents and a.rgba == b.rgba
            np.testing.assert_array_equal(a.pose, b.pose)
        with_parts += len(now) > len(before)
    assert with_parts > 20  # most scenes get a profile or a base plate


def test_profiles_are_long_slotted_metal_bars_outside_the_drop_area():
    f = RANDOM.fixtures
    profiles = []
    for seed in range(200):
        boxes = sample_fixtures(np.random.default_rng(seed), RANDOM).boxes
        profiles += [b for b in boxes if b.kind == "profile"]
    assert len(profiles) > 100
    doubles = 0
    for b in profiles:
        length, across, up = (2 * v for v in b.half_extents)
        assert f.profile_length[0] - 1e-9 <= length <= f.profile_length[1] + 1e-9
        side = min(across, up)
        assert f.profile_section[0] - 1e-9 <= side <= f.profile_section[1] + 1e-9
        doubles += max(across, up) > 1.5 * side
        assert b.look.metal and b.look.kind == "slotted" and b.look.texture_side == pytest.approx(length)
        np.testing.assert_allclose(b.pose[2, 3], up / 2)  # lying on the table
        corners = _footprint(b.half_extents[:2], b.pose)
        assert not _overlaps_rectangle(corners, f.keepout_half_extent, f.keepout_half_extent)
    assert 0.1 < doubles / len(profiles) < 0.5  # profile_double_probability = 0.3


def test_a_profile_slot_is_a_dark_band_along_its_length_at_the_face_centre():
    rng = np.random.default_rng(0)
    look, _ = draw_profile_look(rng, RANDOM, 0.4, 0.03, 0.03)
    tex = look.texture.astype(np.float32).mean(axis=2)  # (S, S)
    size = tex.shape[0]
    rows = tex.mean(axis=1)
    centre = rows[size // 2 - 1: size // 2 + 1].mean()
    assert centre < 0.4 * np.median(rows)  # the slot: dark across the whole length (every column)
    assert (tex[size // 2] < 0.5 * np.median(tex)).mean() > 0.95
    double, _ = draw_profile_look(np.random.default_rng(0), RANDOM, 0.4, 0.04, 0.08)
    px_per_m = double.texture.shape[0] / 0.4
    rows = double.texture.astype(np.float32).mean(axis=(1, 2))
    quarter = int(round(0.08 / 4 * px_per_m))
    dark = 0.4 * np.median(rows)
    assert rows[size // 2 - quarter] < dark and rows[size // 2 + quarter] < dark
    assert rows[size // 2] > 0.6 * np.median(rows)  # two slots on the wide face, none in its middle
