"""Appearance randomisation: what a scene and each of its views look like (``--appearance random``).

``plain`` keeps the original look (one brown table, each object its library colour, fixed light
ranges, clean images): datasets made before this module existed are reproduced exactly. ``random``
draws, from named ranges in :class:`AppearanceConfig`:

* per scene: the table texture (``synth.textures``), each object's texture (its own image when the
  mesh has one, else a procedural / label / photo texture or a plain colour), the fixtures around
  the objects (``synth.fixtures``: plates and boxes at the border, walls, a bin), a floor below a
  smaller table, the camera's focal length and principal point;
* per view: with ``retexture_probability`` a fresh table and object look (the scene's geometry and
  labels do not depend on it), the light (direction, intensity, ambient, specular, colour, shadows),
  and the image pipeline (exposure, white balance, blur, sensor noise, JPEG).

Every draw comes from the generator it is given, so a scene's look depends only on the master seed
and the scene id (and the view index), as the rest of ``synth``.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from PIL import Image, ImageFilter

from edgegrasp.errors import ConfigError
from edgegrasp.synth.textures import TEXTURE_KINDS, ColorConfig, MetalColorConfig, make_texture, pick_kind
from edgegrasp.utils.config import check_bounds

AppearanceMode = Literal["plain", "random"]
PLAIN_TABLE_RGBA = (0.55, 0.45, 0.35, 1.0)
"""The table colour of ``plain`` datasets."""


@dataclass(frozen=True)
class TableLookConfig:
    """Table-top textures.

    Attributes:
        kinds, weights: texture kinds (``synth.textures.TEXTURE_KINDS``) and their relative odds.
        texture_px: texture side, px.
        tiles: the texture is mirror-tiled tiles × tiles times over the 2 m table (seamless).
        floor_probability: share of scenes whose table is smaller, with a floor below it.
        table_half_extent: (min, max) half side of that smaller table, m.
        floor_depth: (min, max) height of the table top above the floor, m.
    """

    kinds: tuple[str, ...] = (
        "plain",
        "value_noise",
        "wood",
        "weave",
        "checker",
        "stripes",
        "speckle",
        "photo",
    )
    weights: tuple[float, ...] = (2.0, 2.0, 1.5, 1.0, 0.7, 0.7, 1.0, 1.5)
    texture_px: int = 512
    tiles: int = 8
    floor_probability: float = 0.25
    table_half_extent: tuple[float, float] = (0.35, 0.6)
    floor_depth: tuple[float, float] = (0.3, 0.8)


@dataclass(frozen=True)
class ObjectLookConfig:
    """Object textures for meshes without their own image (and how often those keep it).

    Attributes:
        kinds, weights: texture kinds and their odds for objects without a texture image.
        label_weight_boxes: extra odds of the ``label`` kind for ``blocky`` shapes (boxes, cans).
        texture_px: texture side, px.
        own_texture_probability: share of draws where a mesh with a texture image keeps it.
    """

    kinds: tuple[str, ...] = (
        "plain",
        "value_noise",
        "stripes",
        "checker",
        "speckle",
        "label",
        "photo",
        "wood",
    )
    weights: tuple[float, ...] = (4.0, 1.5, 1.0, 0.7, 1.0, 2.0, 1.0, 0.5)
    label_weight_boxes: float = 4.0
    texture_px: int = 256
    own_texture_probability: float = 0.85


@dataclass(frozen=True)
class LightLookConfig:
    """TinyRenderer light per view.

    Attributes:
        elevation_deg: (min, max) light elevation above the table, degrees.
        ambient, diffuse, specular: (min, max) coefficients.
        tint: (min, max) strength of a random light colour (0 = white).
        shadow_probability: share of views rendered with shadows.
    """

    elevation_deg: tuple[float, float] = (20.0, 90.0)
    ambient: tuple[float, float] = (0.25, 0.75)
    diffuse: tuple[float, float] = (0.2, 0.8)
    specular: tuple[float, float] = (0.0, 0.6)
    tint: tuple[float, float] = (0.0, 0.3)
    shadow_probability: float = 0.3


@dataclass(frozen=True)
class CameraLookConfig:
    """Per-scene intrinsics jitter.

    Attributes:
        focal_scale: (min, max) factor on the preset's focal length (both axes), covering
            RealSense colour (≈ 1.0 × GraspNet's 927 px at 1280 wide) and depth-aligned frames
            (≈ 0.68: the graspnet-baseline example frame has fx 631 px).
        principal_jitter: principal point moved by up to this share of the image size.
    """

    focal_scale: tuple[float, float] = (0.66, 1.05)
    principal_jitter: float = 0.02


@dataclass(frozen=True)
class ImageLookConfig:
    """The camera's image pipeline, per view.

    Attributes:
        exposure: (min, max) gain on linear intensity.
        gamma: (min, max) exponent applied after the gain.
        white_balance: per-channel gain in 1 ± this.
        blur_probability, blur_sigma_px: share of blurred views and the Gaussian σ range, px at 1280.
        noise_sigma: (min, max) σ of additive Gaussian sensor noise, in 0–1 intensity (one draw per
            ``NOISE_CELL_PX`` cell and channel).
        jpeg_probability, jpeg_quality: share of views passed through JPEG and the quality range.
    """

    exposure: tuple[float, float] = (0.65, 1.35)
    gamma: tuple[float, float] = (0.8, 1.25)
    white_balance: float = 0.12
    blur_probability: float = 0.35
    blur_sigma_px: tuple[float, float] = (0.4, 1.5)
    noise_sigma: tuple[float, float] = (0.0, 0.035)
    jpeg_probability: float = 0.5
    jpeg_quality: tuple[int, int] = (35, 95)


FIXTURE_FIELDS_ADDED_OFF = {"profiles": (0, 0), "base_plate_probability": 0.0}
"""``FixtureLookConfig`` fields added after random-look datasets existed, with the value that draws no such
part: a stored recipe without one was made without those parts (not with today's default)."""

FIXTURE_FLAT_KIND = "flat"
"""Fixture texture kind without a texture: one flat colour (the first fixtures' look)."""


@dataclass(frozen=True)
class FixtureLookConfig:
    """Clutter that is not an object to grasp (``synth.fixtures``): where it stands and how it looks.

    Geometry (m):
        plates: (min, max) raised flat plates per scene (robot base plates, fixture plates).
        plate_size: (min, max) side of a plate, m.
        plate_height: (min, max) thickness of a plate, m.
        boxes: (min, max) tall boxes at the border per scene.
        box_size: (min, max) side of such a box, m.
        box_height: (min, max) height of such a box, m.
        ring: (min, max) distance of a plate's or box's centre from the table centre, m.
        near_probability: share of plates and boxes placed near the objects instead, just outside
            the keep-out square: centre at ``keepout_half_extent`` + 0.5–1 × the footprint's half
            diagonal + a ``near_gap`` draw from the table centre.
        near_gap: (min, max) extra centre distance of those, m.
        keepout_half_extent: no plate or box footprint reaches into the square |x|, |y| < this, m
            (the drop area, ``PhysicsConfig.drop_half_extent`` = 0.12 m, plus a margin).
        placement_tries: positions drawn per plate or box before it is left out.
        wall_probability: share of scenes with a wall behind the table.
        wall_distance: (min, max) distance of the wall from the table centre, m.
        bin_probability: share of scenes of the bin type (objects dropped inside a box with walls).
        bin_half_extent: (min, max) inner half side of the bin, m.
        bin_wall_height: (min, max) bin wall height, m.
        bin_wall_thickness: bin wall thickness, m.

    Look (one per fixture; the four walls of a bin share one):
        texture_kinds, texture_weights: ``flat`` (one colour) or a texture kind of
            ``synth.textures.TEXTURE_KINDS`` (``brushed`` and ``perforated`` drawn at metric sizes),
            and their relative odds.
        metal_probability: share of fixtures in the metal colour family (``metal``) rather than a
            random colour (``AppearanceConfig.colors``); for ``flat``, ``brushed`` and ``perforated``.
        metal: the metal colour family.
        texture_m_per_px: texture resolution on the fixture, m per px.
        texture_px: (min, max) texture side, px (the texture spans the fixture's longest side).
        brushed_strength: (min, max) relative contrast of brushed-metal streaks.
        brushed_streak: (min, max) streak length as a share of the texture side.
        perforated_brushed_probability: share of perforated plates on brushed (not flat) metal.
        hole_pitch: (min, max) spacing of the hole grid, m.
        hole_radius: (min, max) hole radius, m.
        hole_keep: (min, max) share of the grid's holes that are drilled (sparse bolt holes to
            pegboards).
        hole_bolt_share: (min, max) share of drilled holes holding a bolt head.
        hole_stagger_probability: share of hole grids with staggered rows.
        sheen_probability: share of textured metal fixtures with a baked soft reflection band.
        sheen_strength: (min, max) peak relative brightening of that band.
        shiny_probability: share of metal fixtures that are shiny: stronger sheen and missing depth.
        shiny_drop_prob: (min, max) share of a shiny fixture's pixels without a depth reading
            (blobs, ``depth_noise.surface_dropout``).

    Robot-cell parts (drawn after everything above, from a generator of their own, so that adding them
    moved no earlier draw; placed like plates; label 0 like every fixture):
        profiles: (min, max) aluminium extrusion profiles (rails) per scene: long metal bars with
            dark lengthwise T-slots, lying on the table.
        profile_length: (min, max) length of a profile, m.
        profile_section: (min, max) side of a profile's square section, m (20-45 mm profiles).
        profile_double_probability: share of profiles twice as wide as high or high as wide
            (40 × 80 style), with two slots on the wide face.
        profile_slot_width: (min, max) width of a slot's opening, m.
        base_plate_probability: share of scenes with a large perforated metal base plate (a robot's
            mounting plate / optical breadboard) at the border.
        base_plate_size: (min, max) side of that plate, m (its thickness is a ``plate_height`` draw).
    """

    plates: tuple[int, int] = (0, 3)
    plate_size: tuple[float, float] = (0.06, 0.35)
    plate_height: tuple[float, float] = (0.002, 0.05)
    boxes: tuple[int, int] = (0, 2)
    box_size: tuple[float, float] = (0.05, 0.2)
    box_height: tuple[float, float] = (0.05, 0.25)
    ring: tuple[float, float] = (0.3, 0.6)
    near_probability: float = 0.3
    near_gap: tuple[float, float] = (0.0, 0.1)
    keepout_half_extent: float = 0.16
    placement_tries: int = 6
    wall_probability: float = 0.25
    wall_distance: tuple[float, float] = (0.45, 0.9)
    bin_probability: float = 0.25
    bin_half_extent: tuple[float, float] = (0.16, 0.22)
    bin_wall_height: tuple[float, float] = (0.05, 0.14)
    bin_wall_thickness: float = 0.012
    texture_kinds: tuple[str, ...] = (
        FIXTURE_FLAT_KIND,
        "brushed",
        "perforated",
        "plain",
        "value_noise",
        "speckle",
        "stripes",
        "checker",
        "wood",
        "weave",
        "photo",
    )
    texture_weights: tuple[float, ...] = (1.5, 2.5, 1.5, 1.5, 1.0, 0.8, 0.4, 0.3, 0.4, 0.3, 0.8)
    metal_probability: float = 0.55
    metal: MetalColorConfig = MetalColorConfig()
    texture_m_per_px: float = 0.001
    texture_px: tuple[int, int] = (128, 512)
    brushed_strength: tuple[float, float] = (0.04, 0.25)
    brushed_streak: tuple[float, float] = (0.05, 0.5)
    perforated_brushed_probability: float = 0.5
    hole_pitch: tuple[float, float] = (0.012, 0.06)
    hole_radius: tuple[float, float] = (0.002, 0.007)
    hole_keep: tuple[float, float] = (0.25, 1.0)
    hole_bolt_share: tuple[float, float] = (0.0, 0.3)
    hole_stagger_probability: float = 0.3
    sheen_probability: float = 0.5
    sheen_strength: tuple[float, float] = (0.05, 0.35)
    shiny_probability: float = 0.35
    shiny_drop_prob: tuple[float, float] = (0.1, 0.5)
    profiles: tuple[int, int] = (0, 2)
    profile_length: tuple[float, float] = (0.2, 0.7)
    profile_section: tuple[float, float] = (0.02, 0.045)
    profile_double_probability: float = 0.3
    profile_slot_width: tuple[float, float] = (0.005, 0.01)
    base_plate_probability: float = 0.2
    base_plate_size: tuple[float, float] = (0.3, 0.6)

    def __post_init__(self) -> None:
        self._check_geometry()
        self._check_look()

    def _check_geometry(self) -> None:
        """ConfigError naming the first geometry field out of its valid range."""
        for name in (
            "plate_size",
            "plate_height",
            "box_size",
            "box_height",
            "ring",
            "wall_distance",
            "bin_half_extent",
            "bin_wall_height",
            "hole_pitch",
            "hole_radius",
            "profile_length",
            "profile_section",
            "profile_slot_width",
            "base_plate_size",
        ):
            _check_range(f"fixtures.{name}", getattr(self, name), positive=True)
        _check_range("fixtures.near_gap", self.near_gap)
        for name in ("plates", "boxes", "profiles", "texture_px"):
            lo, hi = getattr(self, name)
            if int(lo) != lo or int(hi) != hi or not 0 <= lo <= hi:
                raise ConfigError(
                    f"appearance.fixtures.{name} must be integers 0 <= min <= max, got {(lo, hi)}"
                )
        if self.texture_px[0] < 2:
            raise ConfigError(f"appearance.fixtures.texture_px must be at least 2 px, got {self.texture_px}")
        for name in (
            "near_probability",
            "wall_probability",
            "bin_probability",
            "metal_probability",
            "perforated_brushed_probability",
            "hole_stagger_probability",
            "sheen_probability",
            "shiny_probability",
            "profile_double_probability",
            "base_plate_probability",
        ):
            check_bounds(f"appearance.fixtures.{name}", getattr(self, name), ge=0, le=1)  # a probability
        for name in ("keepout_half_extent", "bin_wall_thickness", "texture_m_per_px"):
            check_bounds(f"appearance.fixtures.{name}", getattr(self, name), gt=0)
        check_bounds("appearance.fixtures.placement_tries", self.placement_tries, ge=1)

    def _check_look(self) -> None:
        """ConfigError naming the first look field out of its valid range."""
        for name in ("brushed_strength", "brushed_streak", "sheen_strength"):
            _check_range(f"fixtures.{name}", getattr(self, name))
        for name in ("hole_keep", "hole_bolt_share", "shiny_drop_prob"):
            _check_range(f"fixtures.{name}", getattr(self, name), upper=1.0)
        unknown = set(self.texture_kinds) - set(TEXTURE_KINDS) - {FIXTURE_FLAT_KIND}
        if unknown:
            raise ConfigError(
                f"appearance.fixtures: unknown texture kinds {sorted(unknown)}; known "
                f"{(FIXTURE_FLAT_KIND, *TEXTURE_KINDS)}"
            )
        w = self.texture_weights
        if len(w) != len(self.texture_kinds) or not w or min(w) < 0 or sum(w) <= 0:
            raise ConfigError(
                "appearance.fixtures.texture_weights must be one non-negative weight per texture kind "
                f"with a positive sum, got {w} for {self.texture_kinds}"
            )
        mw = self.metal.weights
        if len(mw) != 3 or min(mw) < 0 or sum(mw) <= 0:
            raise ConfigError(f"appearance.fixtures.metal.weights must be 3 non-negative odds, got {mw}")
        for name in (
            "aluminium_value",
            "steel_value",
            "dark_value",
            "grey_saturation",
            "anodised_saturation",
        ):
            _check_range(f"fixtures.metal.{name}", getattr(self.metal, name), upper=1.0)


def _check_range(name: str, value, positive: bool = False, upper: float | None = None) -> None:
    """Raise ConfigError unless ``value`` is a (min, max) pair with min <= max, both ends ≥ 0 (> 0 when
    ``positive``) and ≤ ``upper`` when given."""
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f"appearance.{name} must be a (min, max) pair, got {value!r}") from None
    bounds = {"gt": 0.0} if positive else {"ge": 0.0}
    check_bounds(f"appearance.{name}", (lo, hi), le=upper, **bounds)
    if not lo <= hi:
        raise ConfigError(f"appearance.{name} must be a range with min <= max, got {tuple(value)}")


@dataclass(frozen=True)
class AppearanceConfig:
    """How scenes look. ``mode = "plain"`` ignores every other field.

    Attributes:
        mode: ``plain`` (the original look) or ``random``.
        retexture_probability: per view, the probability of drawing a new table and object look.
        colors: how random colours are drawn.
        table, objects, light, camera, image, fixtures: the ranges of each part.
    """

    mode: AppearanceMode = "plain"
    retexture_probability: float = 0.35
    colors: ColorConfig = ColorConfig()
    table: TableLookConfig = TableLookConfig()
    objects: ObjectLookConfig = ObjectLookConfig()
    light: LightLookConfig = LightLookConfig()
    camera: CameraLookConfig = CameraLookConfig()
    image: ImageLookConfig = ImageLookConfig()
    fixtures: FixtureLookConfig = field(default_factory=FixtureLookConfig)

    def __post_init__(self) -> None:
        if self.mode not in ("plain", "random"):
            raise ConfigError(f"appearance.mode must be 'plain' or 'random', got {self.mode!r}")
        for kinds in (self.table.kinds, self.objects.kinds):
            unknown = set(kinds) - set(TEXTURE_KINDS)
            if unknown:
                raise ConfigError(
                    f"appearance: unknown texture kinds {sorted(unknown)}; known {TEXTURE_KINDS}"
                )

    @property
    def random(self) -> bool:
        return self.mode == "random"


@dataclass(frozen=True)
class LightDraw:
    """One view's light for TinyRenderer: direction (3,) towards the light, colour (3,) 0–1, coefficients."""

    direction: tuple[float, float, float]
    color: tuple[float, float, float]
    ambient: float
    diffuse: float
    specular: float
    shadow: bool


@dataclass(frozen=True)
class ImageDraw:
    """One view's image pipeline draw (see :class:`ImageLookConfig`)."""

    exposure: float
    gamma: float
    white_balance: tuple[float, float, float]
    blur_sigma_px: float
    noise_sigma: float
    jpeg_quality: int  # 0 = no JPEG


def draw_light(rng: np.random.Generator, cfg: LightLookConfig) -> LightDraw:
    az = rng.uniform(0, 2 * np.pi)
    el = np.deg2rad(rng.uniform(*cfg.elevation_deg))
    direction = (float(np.cos(el) * np.cos(az)), float(np.cos(el) * np.sin(az)), float(np.sin(el)))
    tint = rng.uniform(*cfg.tint)
    color = 1.0 - tint * rng.uniform(0, 1, 3)
    return LightDraw(
        direction,
        tuple(float(c) for c in color),
        float(rng.uniform(*cfg.ambient)),
        float(rng.uniform(*cfg.diffuse)),
        float(rng.uniform(*cfg.specular)),
        bool(rng.uniform() < cfg.shadow_probability),
    )


def draw_image(rng: np.random.Generator, cfg: ImageLookConfig) -> ImageDraw:
    blur = float(rng.uniform(*cfg.blur_sigma_px)) if rng.uniform() < cfg.blur_probability else 0.0
    jpeg = (
        int(rng.integers(cfg.jpeg_quality[0], cfg.jpeg_quality[1] + 1))
        if rng.uniform() < cfg.jpeg_probability
        else 0
    )
    return ImageDraw(
        float(rng.uniform(*cfg.exposure)),
        float(rng.uniform(*cfg.gamma)),
        tuple(float(g) for g in rng.uniform(1 - cfg.white_balance, 1 + cfg.white_balance, 3)),
        blur,
        float(rng.uniform(*cfg.noise_sigma)),
        jpeg,
    )


REFERENCE_WIDTH = 1280
"""Image width at which pixel quantities (blur σ) are given."""
NOISE_CELL_PX = 2
"""Side of the cells of the image sensor noise, px (one draw per cell and channel)."""


def apply_image_pipeline(rgb: np.ndarray, draw: ImageDraw, rng: np.random.Generator) -> np.ndarray:
    """(H, W, 3) uint8 rendered image → (H, W, 3) uint8 as a camera would deliver it.

    Order: exposure and white balance on intensity, gamma, Gaussian blur, additive noise, JPEG.
    """
    # exposure, white balance and gamma as one lookup table per channel (exact on uint8; Pillow's
    # point() applies it in C), then blur on the uint8 image, then noise in float32 in place
    levels = np.arange(256, dtype=np.float64) / 255.0
    gains = draw.exposure * np.asarray(draw.white_balance, np.float64)
    lut = np.clip(np.round(np.clip(levels[:, None] * gains[None], 0, 1) ** draw.gamma * 255.0), 0, 255)
    image = Image.fromarray(np.ascontiguousarray(rgb)).point(lut.T.astype(int).reshape(-1).tolist())
    if draw.blur_sigma_px > 0:
        image = image.filter(ImageFilter.GaussianBlur(draw.blur_sigma_px * rgb.shape[1] / REFERENCE_WIDTH))
    out = np.asarray(image)
    if draw.noise_sigma > 0:
        # drawn on a grid of NOISE_CELL_PX cells: demosaiced camera noise is correlated over ~2 px,
        # and it is 4x cheaper than per-pixel draws
        h, w = out.shape[:2]
        c = NOISE_CELL_PX
        coarse = rng.standard_normal((-(-h // c), -(-w // c), 3), dtype=np.float32)
        noisy = np.repeat(np.repeat(coarse, c, axis=0), c, axis=1)[:h, :w]
        noisy *= np.float32(255.0 * draw.noise_sigma)
        noisy += out
        noisy += np.float32(0.5)  # round half up on the cast below
        np.clip(noisy, 0.0, 255.0, out=noisy)
        out = noisy.astype(np.uint8)
    if draw.jpeg_quality > 0:
        buf = io.BytesIO()
        Image.fromarray(out).save(buf, format="JPEG", quality=draw.jpeg_quality)
        out = np.asarray(Image.open(io.BytesIO(buf.getvalue())).convert("RGB"))
    return out


def draw_table_texture(rng: np.random.Generator, cfg: AppearanceConfig) -> np.ndarray:
    """(S, S, 3) uint8 table texture."""
    kind = pick_kind(cfg.table.kinds, cfg.table.weights, rng)
    return make_texture(kind, cfg.table.texture_px, rng, cfg.colors)


def draw_object_texture(
    rng: np.random.Generator, cfg: AppearanceConfig, family: str, has_own: bool
) -> np.ndarray | None:
    """(S, S, 3) uint8 texture for one object, or None = keep the mesh's own texture image."""
    if has_own and rng.uniform() < cfg.objects.own_texture_probability:
        return None
    weights = list(cfg.objects.weights)
    if family == "blocky" and "label" in cfg.objects.kinds:
        weights[cfg.objects.kinds.index("label")] += cfg.objects.label_weight_boxes
    kind = pick_kind(cfg.objects.kinds, tuple(weights), rng)
    return make_texture(kind, cfg.objects.texture_px, rng, cfg.colors)
