"""Texture images for synthetic scenes: procedural patterns, printed-label patterns and photographs.

Everything here is pure numpy (+ scikit-image's bundled photographs, which ship inside the wheel: no
download) and deterministic for a ``numpy.random.Generator``. Images are (S, S, 3) uint8, RGB.

Kinds:
  * ``plain``: one colour with faint value noise (a painted or plastic surface);
  * ``value_noise``: multi-octave value noise blending two colours (stone, linoleum, mats);
  * ``wood``: distorted growth rings in two related colours;
  * ``weave``: a fabric weave of two thread colours;
  * ``checker`` and ``stripes``: regular patterns of random size, angle and colours;
  * ``speckle``: a base colour with dots of one or two others (terrazzo, foam, granite);
  * ``label``: a printed product label: colour bands, a logo disc and rows of "text" bars;
  * ``photo``: a random crop of one of scikit-image's bundled photographs, colour-jittered
    (grey ones get tinted);
  * ``brushed``: brushed metal, anisotropic streak noise along one texture axis (``brushed_metal``);
  * ``perforated``: a plate with a grid of dark round holes, some with bolt heads (``hole_grid``).

``brushed`` and ``perforated`` are drawn for fixtures (``synth.fixtures``) with metric sizes and a
metal colour (``metal_color``); as kinds of their own they take sizes relative to the texture side.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from PIL import Image
from scipy import ndimage

TextureKind = str
TEXTURE_KINDS: tuple[str, ...] = (
    "plain",
    "value_noise",
    "wood",
    "weave",
    "checker",
    "stripes",
    "speckle",
    "label",
    "photo",
    "brushed",
    "perforated",
)
PHOTO_NAMES: tuple[str, ...] = (
    "astronaut",
    "brick",
    "camera",
    "chelsea",
    "coffee",
    "coins",
    "grass",
    "gravel",
    "hubble_deep_field",
    "immunohistochemistry",
    "moon",
    "page",
    "retina",
    "rocket",
    "text",
)
"""scikit-image photographs bundled with the wheel (``skimage.data``), used as table / object textures."""
PHOTO_MIN_CROP = 0.4
"""A photo texture is a square crop of at least this share of the photo's shorter side."""
NOISE_OCTAVES = 4
"""Octaves of the value noise (each halves the cell size and the amplitude)."""


@dataclass(frozen=True)
class ColorConfig:
    """How random surface colours are drawn (HSV).

    Attributes:
        dark_probability: share of colours drawn dark (value in ``dark_value``): black foam, dark wood.
        dark_value: (min, max) value of dark colours.
        value: (min, max) value of the other colours.
        grey_probability: share of colours with almost no saturation (white plastic, metal, grey mats).
        grey_saturation: (min, max) saturation of those.
        saturation: (min, max) saturation of the others (up to fully saturated: a green cutting mat).
    """

    dark_probability: float = 0.2
    dark_value: tuple[float, float] = (0.03, 0.25)
    value: tuple[float, float] = (0.25, 1.0)
    grey_probability: float = 0.3
    grey_saturation: tuple[float, float] = (0.0, 0.08)
    saturation: tuple[float, float] = (0.1, 1.0)


@dataclass(frozen=True)
class MetalColorConfig:
    """Colours of metal and other machine surfaces (HSV): aluminium, steel, dark anodised.

    Attributes:
        weights: relative odds of (aluminium, steel, dark anodised).
        aluminium_value: (min, max) value of bare or clear-anodised aluminium.
        steel_value: (min, max) value of steel, zinc-plated and grey painted parts.
        dark_value: (min, max) value of dark (black, blue, red) anodised parts.
        grey_saturation: (min, max) saturation of aluminium and steel (a faint warm or cold cast).
        anodised_saturation: (min, max) saturation of dark anodised parts.
    """

    weights: tuple[float, float, float] = (2.0, 1.5, 1.5)
    aluminium_value: tuple[float, float] = (0.55, 0.9)
    steel_value: tuple[float, float] = (0.3, 0.6)
    dark_value: tuple[float, float] = (0.06, 0.25)
    grey_saturation: tuple[float, float] = (0.0, 0.06)
    anodised_saturation: tuple[float, float] = (0.0, 0.45)


def hsv_to_rgb(h: np.ndarray, s: np.ndarray, v: np.ndarray) -> np.ndarray:
    """HSV in [0, 1] (any broadcastable shapes) → RGB in [0, 1], last axis 3."""
    h, s, v = np.broadcast_arrays(np.asarray(h, float), np.asarray(s, float), np.asarray(v, float))
    i = np.floor(h * 6.0).astype(int) % 6
    f = h * 6.0 - np.floor(h * 6.0)
    p, q, t = v * (1 - s), v * (1 - f * s), v * (1 - (1 - f) * s)
    table = np.stack(
        [np.stack(c, -1) for c in ((v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q))]
    )
    return np.take_along_axis(table, i[None, ..., None].repeat(3, -1), 0)[0]


def random_color(rng: np.random.Generator, cfg: ColorConfig = ColorConfig()) -> np.ndarray:
    """(3,) float RGB in [0, 1] drawn as ``cfg`` says."""
    h = rng.uniform()
    if rng.uniform() < cfg.grey_probability:
        s = rng.uniform(*cfg.grey_saturation)
    else:
        s = rng.uniform(*cfg.saturation)
    v = rng.uniform(*(cfg.dark_value if rng.uniform() < cfg.dark_probability else cfg.value))
    return hsv_to_rgb(h, s, v)


def metal_color(rng: np.random.Generator, cfg: MetalColorConfig = MetalColorConfig()) -> np.ndarray:
    """(3,) float RGB in [0, 1] of a metal family drawn with ``cfg.weights``."""
    p = np.asarray(cfg.weights, float)
    family = int(rng.choice(3, p=p / p.sum()))
    h = rng.uniform()
    if family == 2:
        s, v = rng.uniform(*cfg.anodised_saturation), rng.uniform(*cfg.dark_value)
    else:
        s = rng.uniform(*cfg.grey_saturation)
        v = rng.uniform(*(cfg.aluminium_value if family == 0 else cfg.steel_value))
    return hsv_to_rgb(h, s, v)


def related_color(base: np.ndarray, rng: np.random.Generator, spread: float = 0.25) -> np.ndarray:
    """A colour near ``base`` (3,) in [0, 1]: each channel scaled by 1 ± ``spread`` and shifted a little."""
    return np.clip(base * rng.uniform(1 - spread, 1 + spread, 3) + rng.uniform(-0.05, 0.05, 3), 0, 1)


def value_noise(size: int, rng: np.random.Generator, cell: float, octaves: int = NOISE_OCTAVES) -> np.ndarray:
    """(size, size) float32 noise in [0, 1]: random grids of ``cell`` px (halving per octave), bicubic."""
    out = np.zeros((size, size), np.float32)
    amp, total = 1.0, 0.0
    for _ in range(octaves):
        n = max(2, int(np.ceil(size / max(cell, 1.0))) + 3)
        grid = rng.random((n, n), dtype=np.float32)
        out += amp * _resize(grid, int(round(n * size / (n - 3))))[:size, :size]
        total += amp
        amp *= 0.5
        cell /= 2
    out /= total
    lo, hi = out.min(), out.max()
    return (out - lo) / max(hi - lo, 1e-9)


def _resize(grid: np.ndarray, size: int) -> np.ndarray:
    """(n, m) float → (size, size) float, bicubic (Pillow: ~20× faster than scipy's cubic zoom)."""
    img = Image.fromarray(np.ascontiguousarray(grid, np.float32), mode="F")
    return np.asarray(img.resize((size, size), Image.Resampling.BICUBIC), np.float32)


def _blend(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    a, b = np.float32(a), np.float32(b)
    t = np.asarray(t, np.float32)[..., None]
    return a + (b - a) * t


def _coords(size: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates rotated by a random angle: (u, v) each (size, size), px."""
    v, u = np.mgrid[0:size, 0:size].astype(np.float32)
    a = rng.uniform(0, np.pi)
    return u * np.cos(a) + v * np.sin(a), -u * np.sin(a) + v * np.cos(a)


def _plain(size, rng, colors):
    base = random_color(rng, colors)
    return _blend(base, related_color(base, rng, 0.1), value_noise(size, rng, size / 4) * 0.5)


def _value_noise(size, rng, colors):
    a = random_color(rng, colors)
    b = related_color(a, rng, 0.6) if rng.uniform() < 0.6 else random_color(rng, colors)
    t = value_noise(size, rng, size / rng.uniform(2, 24))
    return _blend(a, b, t)


def _wood(size, rng, colors):
    a = random_color(rng, colors)
    b = related_color(a, rng, 0.4) * rng.uniform(0.5, 0.8)
    u, v = _coords(size, rng)
    warp = value_noise(size, rng, size / 3) * rng.uniform(5, 30)
    rings = np.sin((v * rng.uniform(0.02, 0.15) + warp) + 0.3 * np.sin(u * rng.uniform(0.005, 0.02)))
    grain = value_noise(size, rng, 4.0, octaves=2) * 0.3
    return _blend(a, b, np.clip(0.5 + 0.5 * rings * 0.8 + grain - 0.15, 0, 1))


def _weave(size, rng, colors):
    a, b = random_color(rng, colors), random_color(rng, colors)
    b = related_color(a, rng, 0.5) if rng.uniform() < 0.5 else b
    period = rng.uniform(3, 14)
    v, u = np.mgrid[0:size, 0:size].astype(float)
    over = (np.floor(u / period) + np.floor(v / period)) % 2
    thread_u = 0.5 + 0.5 * np.cos(2 * np.pi * v / period)
    thread_v = 0.5 + 0.5 * np.cos(2 * np.pi * u / period)
    shade = np.where(over > 0, thread_u, thread_v)
    img = _blend(a, b, over * 0.8 + 0.1)
    return img * (0.7 + 0.3 * shade[..., None])


def _checker(size, rng, colors):
    a, b = random_color(rng, colors), random_color(rng, colors)
    u, v = _coords(size, rng)
    cell = rng.uniform(8, size / 3)
    return _blend(a, b, ((np.floor(u / cell) + np.floor(v / cell)) % 2).astype(float))


def _stripes(size, rng, colors):
    k = int(rng.integers(2, 4))
    palette = np.stack([random_color(rng, colors) for _ in range(k)])
    u, _ = _coords(size, rng)
    width = rng.uniform(3, size / 4)
    idx = (np.floor(u / width).astype(int)) % k
    return palette[idx]


def _speckle(size, rng, colors):
    base = random_color(rng, colors)
    img = np.broadcast_to(base, (size, size, 3)).copy()
    for _ in range(int(rng.integers(1, 3))):
        dots = ndimage.binary_dilation(
            rng.random((size, size)) < rng.uniform(0.002, 0.03), iterations=int(rng.integers(1, 3))
        )
        img[dots] = random_color(rng, colors)
    return img


def _label(size, rng, colors):
    """A printed label: horizontal colour bands, a logo disc, rows of dark/light 'text' bars."""
    img = np.broadcast_to(random_color(rng, colors), (size, size, 3)).copy()
    v, u = np.mgrid[0:size, 0:size]
    y = 0
    while y < size:  # bands
        h = int(rng.integers(size // 10, size // 3))
        if rng.uniform() < 0.5:
            img[y : y + h] = random_color(rng, colors)
        y += h
    for _ in range(int(rng.integers(1, 3))):  # logos
        cx, cy, r = rng.uniform(0, size), rng.uniform(0, size), rng.uniform(size / 12, size / 4)
        img[(u - cx) ** 2 + (v - cy) ** 2 < r * r] = random_color(rng, colors)
    ink = random_color(rng, colors) if rng.uniform() < 0.5 else np.array([0.05, 0.05, 0.05])
    row_h = int(rng.integers(4, 12))
    for y in range(int(rng.integers(0, row_h)), size - row_h, 2 * row_h):  # text rows
        if rng.uniform() < 0.45:
            continue
        x = int(rng.integers(0, size // 4))
        while x < size:
            w = int(rng.integers(row_h, 5 * row_h))
            img[y : y + row_h, x : x + w] = ink
            x += w + int(rng.integers(row_h // 2 + 1, 2 * row_h))
    return img


@lru_cache(maxsize=len(PHOTO_NAMES))
def _photo_array(name: str) -> np.ndarray:
    import skimage.data

    img = np.asarray(getattr(skimage.data, name)())
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    return np.ascontiguousarray(img[..., :3], np.uint8)


def _photo(size, rng, colors):
    img = _photo_array(PHOTO_NAMES[int(rng.integers(len(PHOTO_NAMES)))])
    h, w = img.shape[:2]
    side = int(rng.uniform(PHOTO_MIN_CROP, 1.0) * min(h, w))
    y, x = int(rng.integers(0, h - side + 1)), int(rng.integers(0, w - side + 1))
    crop = img[y : y + side, x : x + side]
    crop = Image.fromarray(np.ascontiguousarray(crop)).resize((size, size), Image.Resampling.BILINEAR)
    crop = np.asarray(crop, np.float32) / np.float32(255.0)
    if np.ptp(crop - crop.mean(axis=2, keepdims=True)) < 0.05:  # grey photo: tint it
        crop = crop * (0.4 + 0.6 * random_color(rng, colors))[None, None]
    return crop * rng.uniform(0.7, 1.2, 3)[None, None]


BRUSHED_FINE_CELL_PX = 1.5
"""Streak spacing of the fine octave of brushed metal across the brushing direction, px."""
BRUSHED_FINE_SHARE = 0.35
"""Share of the brushed streak contrast in its fine, short octave (the rest in the long streaks)."""


def brushed_metal(
    size: int, rng: np.random.Generator, base: np.ndarray, strength: float, streak: float
) -> np.ndarray:
    """(size, size, 3) float brushed metal: ``base`` (3,) RGB modulated by streaks along texture u.

    Each row is smooth noise of correlation length ``streak`` × size px along u, rows independent
    (anisotropic value noise), plus a fine octave at a tenth of that length; ``strength`` is the
    relative contrast (0.1 = ±10 % of the base value). Transposed with p = 0.5 (brushed along v).
    """
    cols = max(2, int(np.ceil(1.0 / max(streak, 1e-3))) + 1)
    out = np.zeros((size, size), np.float32)
    for share, n in ((1.0 - BRUSHED_FINE_SHARE, cols), (BRUSHED_FINE_SHARE, min(size, 10 * cols))):
        grid = rng.random((size, n), dtype=np.float32) - np.float32(0.5)
        img = Image.fromarray(grid, mode="F").resize((size, size), Image.Resampling.BILINEAR)
        out += np.float32(share) * np.asarray(img, np.float32)
    rows = max(2, int(size / BRUSHED_FINE_CELL_PX))
    across = rng.random((rows, 1), dtype=np.float32) - np.float32(0.5)  # per-row brightness
    out += np.float32(0.5) * np.asarray(
        Image.fromarray(np.repeat(across, 2, 1), mode="F").resize((size, size), Image.Resampling.BILINEAR)
    )
    if rng.uniform() < 0.5:
        out = out.T
    return np.asarray(base, np.float32)[None, None] * (1.0 + np.float32(2.0 * strength) * out[..., None])


def sheen(img: np.ndarray, rng: np.random.Generator, strength: float) -> np.ndarray:
    """``img`` (S, S, 3) float with a baked soft reflection: a bright band across a random direction
    (the room mirrored in a metal surface; TinyRenderer's specular is one exponent for every body).
    ``strength`` is the band's peak relative brightening."""
    size = img.shape[0]
    u, _ = _coords(size, rng)
    centre, width = rng.uniform(-0.2, 1.2) * size, rng.uniform(0.08, 0.4) * size
    band = np.exp(-(((u - centre) / width) ** 2)) + np.float32(0.3) * (u / np.float32(size))
    return img * (1.0 + np.float32(strength) * band[..., None].astype(np.float32))


def hole_grid(
    img: np.ndarray,
    rng: np.random.Generator,
    pitch_px: float,
    radius_px: float,
    keep: float,
    bolt_share: float,
    stagger: bool,
) -> np.ndarray:
    """``img`` (S, S, 3) float with a grid of round holes: dark holes of ``radius_px`` every
    ``pitch_px`` px (odd rows shifted by half a pitch when ``stagger``), each drilled with probability
    ``keep``; a ``bolt_share`` of the drilled ones hold a bolt head (a lighter disc with a dark socket).
    Each hole has a thin bright chamfer ring. Returns a new image."""
    size = img.shape[0]
    pitch = max(float(pitch_px), 2.0)
    radius = float(np.clip(radius_px, 0.7, 0.45 * pitch))
    v, u = np.mgrid[0:size, 0:size].astype(np.float32)
    u0, v0 = rng.uniform(0, pitch, 2)
    row = np.floor((v - v0) / pitch)
    shift = np.where((row % 2 == 1) & stagger, pitch / 2, 0.0).astype(np.float32)
    col = np.floor((u - u0 - shift) / pitch)
    du = (u - u0 - shift) - (col + 0.5) * pitch
    dv = (v - v0) - (row + 0.5) * pitch
    d = np.sqrt(du * du + dv * dv)
    cells = int(np.ceil(size / pitch)) + 2
    cell = ((row.astype(np.int64) + 1) % cells) * cells + (col.astype(np.int64) + 1) % cells
    draw = rng.random(cells * cells)
    drilled = (draw < keep)[cell]
    bolt = (draw < keep * bolt_share)[cell]
    hole_rgb = np.asarray(img.mean(axis=(0, 1)), np.float32) * np.float32(rng.uniform(0.02, 0.2))
    out = img.copy()
    ring = drilled & (d < radius * 1.25) & (d >= radius)
    out[ring] = np.minimum(out[ring] * np.float32(1.25), 1.0)
    out[drilled & (d < radius)] = hole_rgb
    head = bolt & (d < radius * 0.95)
    out[head] = img.mean(axis=(0, 1)) * np.float32(rng.uniform(0.6, 1.1))
    out[head & (d < radius * 0.35)] = hole_rgb
    return out


SLOT_DARKNESS = (0.05, 0.25)
"""(min, max) brightness of a profile's slot interior relative to the metal around it (a T-slot is a
shadowed groove)."""
SLOT_LIP_GAIN = 1.2
"""Brightening of the thin lips along a slot's edges (the chamfer catching the light)."""


def slotted(img: np.ndarray, rng: np.random.Generator, centres_px, width_px: float) -> np.ndarray:
    """``img`` (S, S, 3) float with dark straight slots along texture u: one ``width_px`` wide band of
    rows per ``centres_px`` entry (row offsets from the texture's centre row, px), with bright one-pixel
    lips; an aluminium extrusion profile's T-slots run along its length this way. Returns a new image."""
    size = img.shape[0]
    rows = np.arange(size, dtype=np.float32) - np.float32(size / 2)
    half = max(float(width_px), 1.0) / 2
    out = img.copy()
    for centre in centres_px:
        d = np.abs(rows - np.float32(centre))
        lip = (d >= half) & (d < half + 1.0)
        out[lip] = np.minimum(out[lip] * np.float32(SLOT_LIP_GAIN), 1.0)
        out[d < half] = out[d < half] * np.float32(rng.uniform(*SLOT_DARKNESS))
    return out


def _brushed(size, rng, colors):
    return brushed_metal(
        size, rng, random_color(rng, colors), rng.uniform(0.04, 0.25), rng.uniform(0.05, 0.5)
    )


def _perforated(size, rng, colors):
    base = np.broadcast_to(np.float32(random_color(rng, colors)), (size, size, 3)).copy()
    pitch = rng.uniform(size / 24, size / 4)
    return hole_grid(
        base, rng, pitch, pitch * rng.uniform(0.1, 0.35), rng.uniform(0.3, 1.0), 0.2, rng.uniform() < 0.3
    )


_MAKERS = {
    "plain": _plain,
    "value_noise": _value_noise,
    "wood": _wood,
    "weave": _weave,
    "checker": _checker,
    "stripes": _stripes,
    "speckle": _speckle,
    "label": _label,
    "photo": _photo,
    "brushed": _brushed,
    "perforated": _perforated,
}


def make_texture(
    kind: str, size: int, rng: np.random.Generator, colors: ColorConfig = ColorConfig()
) -> np.ndarray:
    """One (size, size, 3) uint8 texture of ``kind`` (one of ``TEXTURE_KINDS``)."""
    if kind not in _MAKERS:
        raise ValueError(f"unknown texture kind {kind!r}; known: {TEXTURE_KINDS}")
    img = np.asarray(_MAKERS[kind](int(size), rng, colors), np.float32)
    return np.clip(img * np.float32(255.0) + np.float32(0.5), 0, 255).astype(np.uint8)


def pick_kind(kinds: tuple[str, ...], weights: tuple[float, ...], rng: np.random.Generator) -> str:
    """A texture kind drawn with the given (unnormalised) weights."""
    if len(kinds) != len(weights) or not len(kinds):
        raise ValueError(f"texture kinds {kinds} and weights {weights} must be non-empty and of equal length")
    p = np.asarray(weights, float)
    return kinds[int(rng.choice(len(kinds), p=p / p.sum()))]
