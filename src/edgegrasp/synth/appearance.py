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

from edgegrasp.synth.textures import TEXTURE_KINDS, ColorConfig, make_texture, pick_kind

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


@dataclass(frozen=True)
class FixtureLookConfig:
    """Clutter that is not an object to grasp (``synth.fixtures``).

    Attributes:
        plates: (min, max) raised flat plates at the image border per scene (robot bases, fixtures).
        plate_size: (min, max) side of a plate, m.
        plate_height: (min, max) thickness of a plate, m.
        boxes: (min, max) tall boxes at the border per scene.
        box_size: (min, max) side of such a box, m.
        box_height: (min, max) height of such a box, m.
        ring: (min, max) distance of plates and boxes from the table centre, m (outside the drop area).
        wall_probability: share of scenes with a wall behind the table.
        wall_distance: (min, max) distance of the wall from the table centre, m.
        bin_probability: share of scenes of the bin type (objects dropped inside a box with walls).
        bin_half_extent: (min, max) inner half side of the bin, m.
        bin_wall_height: (min, max) bin wall height, m.
        bin_wall_thickness: bin wall thickness, m.
    """

    plates: tuple[int, int] = (0, 2)
    plate_size: tuple[float, float] = (0.08, 0.3)
    plate_height: tuple[float, float] = (0.004, 0.04)
    boxes: tuple[int, int] = (0, 2)
    box_size: tuple[float, float] = (0.05, 0.2)
    box_height: tuple[float, float] = (0.05, 0.25)
    ring: tuple[float, float] = (0.3, 0.55)
    wall_probability: float = 0.25
    wall_distance: tuple[float, float] = (0.45, 0.9)
    bin_probability: float = 0.25
    bin_half_extent: tuple[float, float] = (0.16, 0.22)
    bin_wall_height: tuple[float, float] = (0.05, 0.14)
    bin_wall_thickness: float = 0.012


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
            raise ValueError(f"appearance.mode must be 'plain' or 'random', got {self.mode!r}")
        for kinds in (self.table.kinds, self.objects.kinds):
            unknown = set(kinds) - set(TEXTURE_KINDS)
            if unknown:
                raise ValueError(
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
