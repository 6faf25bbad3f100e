"""Fixtures: static boxes that are part of a scene but not objects to grasp.

Plates and tall boxes at the border of the view (a robot's base plate, clamps, other equipment), a
wall behind the table, and the walls of a bin for the bin-picking scene type. Fixtures are static in
physics (objects settle against bin walls), are drawn in every view with label 0 (background: not
graspable), and are part of the scene mesh of the collision labels, so no collision-free label grasp
passes through a bin wall.

Each fixture has a look (:class:`FixtureLook`, drawn from ``FixtureLookConfig``): one flat colour,
or a texture as varied as the table's (``synth.textures``) plus machine-like ones: brushed metal,
perforated / bolt-hole plates, in a metal colour family (aluminium, steel, dark anodised) or a random
colour; metal fixtures can be shiny (a baked reflection band and missing depth). The look is drawn
from its own generator, seeded by one draw of the scene's, so it never shifts the geometry draws.

Frames: a fixture's pose is box frame → table frame (table top z = 0, z up), metres.

Every scene's fixtures are saved beside its files (``scenes/scene_XXXX/fixtures.json``,
:func:`write_scene_fixtures`): their geometry and flat colours, which ``simgrasp`` replays.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from edgegrasp.errors import DatasetError
from edgegrasp.geometry.rotations import make_transform
from edgegrasp.synth.appearance import FIXTURE_FLAT_KIND, AppearanceConfig
from edgegrasp.synth.textures import (
    brushed_metal,
    hole_grid,
    make_texture,
    metal_color,
    pick_kind,
    random_color,
    sheen,
    slotted,
)
from edgegrasp.utils.atomic import write_text_atomic

WALL_HALF_WIDTH = 1.0
"""Half width of a wall behind the table, m."""
WALL_HALF_HEIGHT = 0.6
"""Half height of that wall, m."""
WALL_HALF_THICKNESS = 0.01
"""Half thickness of that wall, m."""


SHINY_SHEEN_FACTOR = 1.5
"""A shiny fixture's sheen strength is this times a draw of ``FixtureLookConfig.sheen_strength``."""
NEAR_MIN_DIAGONAL_SHARE = 0.5
"""A near fixture's centre is at least the keep-out half side plus this share of its footprint's half
diagonal from the table centre (less always overlaps the keep-out square)."""
PROFILE_UPRIGHT_SHARE = 0.5
"""Share of double (40 × 80) profiles lying on their narrow face (standing tall); the rest lie wide."""
LOOK_SEED_HIGH = 2**63
"""Exclusive upper bound of the one draw from the scene generator that seeds the fixtures' looks."""


@dataclass(frozen=True)
class FixtureLook:
    """How one fixture is drawn.

    Attributes:
        kind: ``flat`` or the texture kind (``synth.textures``).
        texture: (S, S, 3) uint8 image spanning ``texture_side`` metres on every face (None = flat
            ``rgba``); fixtures sharing a look share the array (one texture load).
        texture_side: metres the texture's side spans on the fixture (≥ its longest side).
        metal: drawn in the metal colour family.
        depth_drop: share of the fixture's pixels without a depth reading (0 = none; shiny metal).
    """

    kind: str
    texture: np.ndarray | None
    texture_side: float
    metal: bool
    depth_drop: float


@dataclass(frozen=True)
class BoxFixture:
    """One static box.

    Attributes:
        half_extents: (3,) half sides along the box axes, m.
        pose: (4, 4) box → table.
        rgba: colour (the flat colour, or the mean of the texture).
        kind: ``bin_wall``, ``plate``, ``box``, ``wall`` or ``profile`` (an extrusion profile).
        look: its texture and material (None = the flat ``rgba``, as in the first fixtures).
    """

    half_extents: tuple[float, float, float]
    pose: np.ndarray
    rgba: tuple[float, float, float, float]
    kind: str
    look: FixtureLook | None = None

    def mesh(self) -> trimesh.Trimesh:
        """The box as a watertight mesh in the table frame."""
        return trimesh.creation.box(extents=2 * np.asarray(self.half_extents), transform=self.pose)


@dataclass(frozen=True)
class SceneFixtures:
    """Everything static around the objects of one scene.

    Attributes:
        boxes: the fixtures.
        is_bin: the scene is of the bin type (its first four boxes are the bin walls).
        table_half_extent: half side of the drawn table top, m.
        floor_depth: height of the table top above a drawn floor, m; None = no floor (the table fills
            every view).
    """

    boxes: tuple[BoxFixture, ...]
    is_bin: bool
    table_half_extent: float
    floor_depth: float | None

    def mesh(self) -> trimesh.Trimesh | None:
        """All fixtures as one mesh in the table frame (None without fixtures)."""
        if not self.boxes:
            return None
        return trimesh.util.concatenate([b.mesh() for b in self.boxes])


NO_FIXTURES_TABLE_HALF_EXTENT = 1.0
"""Half side of the table top of scenes without a floor, m."""


def no_fixtures() -> SceneFixtures:
    """The plain scene: a 2 × 2 m table and nothing else."""
    return SceneFixtures((), False, NO_FIXTURES_TABLE_HALF_EXTENT, None)


def _yaw(angle: float, xyz) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return make_transform(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.asarray(xyz, float))


def bin_walls(half_x: float, half_y: float, height: float, thickness: float, rgba) -> list[BoxFixture]:
    """Four walls around the rectangle |x| ≤ half_x, |y| ≤ half_y (inner sides), standing on z = 0."""
    t, h = thickness / 2, height / 2
    walls = [
        ((t, half_y + thickness, h), (half_x + t, 0.0, h)),
        ((t, half_y + thickness, h), (-half_x - t, 0.0, h)),
        ((half_x + thickness, t, h), (0.0, half_y + t, h)),
        ((half_x + thickness, t, h), (0.0, -half_y - t, h)),
    ]
    return [BoxFixture(ext, make_transform(np.eye(3), pos), rgba, "bin_wall") for ext, pos in walls]


def _footprint(half_xy: tuple[float, float], pose: np.ndarray) -> np.ndarray:
    """(4, 2) corners, in order, of a box's footprint on the table (x, y), m."""
    sx, sy = half_xy
    corners = np.array([[sx, sy], [sx, -sy], [-sx, -sy], [-sx, sy]])
    return corners @ pose[:2, :2].T + pose[:2, 3]


def _overlaps_rectangle(corners: np.ndarray, half_x: float, half_y: float) -> bool:
    """Whether a convex footprint (corners in order) overlaps the rectangle |x| < half_x, |y| < half_y
    (separating-axis test: the rectangle's two axes and the footprint's edge normals)."""
    rect = np.array([[half_x, half_y], [half_x, -half_y], [-half_x, -half_y], [-half_x, half_y]])
    for poly in (corners, rect):
        for i in range(len(poly)):
            edge = poly[(i + 1) % len(poly)] - poly[i]
            axis = np.array([-edge[1], edge[0]])
            a, b = corners @ axis, rect @ axis
            if a.max() <= b.min() or b.max() <= a.min():
                return False
    return True


def draw_fixture_look(
    rng: np.random.Generator, cfg: AppearanceConfig, side: float
) -> tuple[FixtureLook, np.ndarray]:
    """One fixture look for a box whose longest side is ``side`` metres (see ``FixtureLookConfig``),
    and its (3,) mean RGB in [0, 1] (the flat colour, or the texture's mean)."""
    f = cfg.fixtures
    kind = pick_kind(f.texture_kinds, f.texture_weights, rng)
    metal = bool(rng.uniform() < f.metal_probability)
    shiny = metal and bool(rng.uniform() < f.shiny_probability)
    depth_drop = float(rng.uniform(*f.shiny_drop_prob)) if shiny else 0.0
    base = metal_color(rng, f.metal) if metal else random_color(rng, cfg.colors)
    if kind == FIXTURE_FLAT_KIND:
        return FixtureLook(kind, None, side, metal, depth_drop), base
    size = int(np.clip(round(side / f.texture_m_per_px), *f.texture_px))
    px_per_m = size / side

    def brushed() -> np.ndarray:
        return brushed_metal(
            size, rng, base, rng.uniform(*f.brushed_strength), rng.uniform(*f.brushed_streak)
        )

    if kind == "brushed":
        img = brushed()
    elif kind == "perforated":
        if rng.uniform() < f.perforated_brushed_probability:
            img = brushed()
        else:
            img = np.broadcast_to(np.asarray(base, np.float32), (size, size, 3)).copy()
        img = hole_grid(
            img,
            rng,
            rng.uniform(*f.hole_pitch) * px_per_m,
            rng.uniform(*f.hole_radius) * px_per_m,
            rng.uniform(*f.hole_keep),
            rng.uniform(*f.hole_bolt_share),
            bool(rng.uniform() < f.hole_stagger_probability),
        )
    else:
        img = make_texture(kind, size, rng, cfg.colors).astype(np.float32) / np.float32(255.0)
    if metal and (shiny or rng.uniform() < f.sheen_probability):
        img = sheen(img, rng, rng.uniform(*f.sheen_strength) * (SHINY_SHEEN_FACTOR if shiny else 1.0))
    texture = np.clip(img * np.float32(255.0) + np.float32(0.5), 0, 255).astype(np.uint8)
    return FixtureLook(kind, texture, side, metal, depth_drop), texture.reshape(-1, 3).mean(0) / 255.0


def _metal_texture(rng: np.random.Generator, cfg: AppearanceConfig, side: float):
    """A brushed-metal texture for a part whose longest side is ``side`` m: (S, S, 3) float image, its
    px per m, and whether the part is shiny (metal colour family, ``FixtureLookConfig`` streaks)."""
    f = cfg.fixtures
    size = int(np.clip(round(side / f.texture_m_per_px), *f.texture_px))
    base = metal_color(rng, f.metal)
    img = brushed_metal(size, rng, base, rng.uniform(*f.brushed_strength), rng.uniform(*f.brushed_streak))
    return img, size / side, bool(rng.uniform() < f.shiny_probability)


def _finished_look(rng, cfg: AppearanceConfig, img: np.ndarray, side: float, kind: str, shiny: bool):
    """The look of a metal part from its texture: sheen as for other metal fixtures, depth loss when
    shiny; returns (look, mean RGB in [0, 1])."""
    f = cfg.fixtures
    if shiny or rng.uniform() < f.sheen_probability:
        img = sheen(img, rng, rng.uniform(*f.sheen_strength) * (SHINY_SHEEN_FACTOR if shiny else 1.0))
    depth_drop = float(rng.uniform(*f.shiny_drop_prob)) if shiny else 0.0
    texture = np.clip(img * np.float32(255.0) + np.float32(0.5), 0, 255).astype(np.uint8)
    return FixtureLook(kind, texture, side, True, depth_drop), texture.reshape(-1, 3).mean(0) / 255.0


def draw_profile_look(rng: np.random.Generator, cfg: AppearanceConfig, length: float, across: float,
                      up: float) -> tuple[FixtureLook, np.ndarray]:
    """The look of an extrusion profile ``length`` m long with an ``across`` × ``up`` m section: brushed
    metal with dark slots along its length, centred on each long face (two on the wide face of a
    double profile, at a quarter of its width from the middle)."""
    f = cfg.fixtures
    img, px_per_m, shiny = _metal_texture(rng, cfg, length)
    wide, narrow = max(across, up), min(across, up)
    centres = (-wide / 4, wide / 4) if wide >= 2 * narrow - 1e-9 else (0.0,)
    img = slotted(img, rng, [c * px_per_m for c in centres], rng.uniform(*f.profile_slot_width) * px_per_m)
    return _finished_look(rng, cfg, img, length, "slotted", shiny)


def draw_base_plate_look(rng: np.random.Generator, cfg: AppearanceConfig, side: float
                         ) -> tuple[FixtureLook, np.ndarray]:
    """The look of a robot's mounting plate (breadboard) whose longest side is ``side`` m: brushed metal
    with a regular grid of tapped holes (``FixtureLookConfig.hole_*``), never staggered."""
    f = cfg.fixtures
    img, px_per_m, shiny = _metal_texture(rng, cfg, side)
    img = hole_grid(img, rng, rng.uniform(*f.hole_pitch) * px_per_m, rng.uniform(*f.hole_radius) * px_per_m,
                    rng.uniform(*f.hole_keep), rng.uniform(*f.hole_bolt_share), False)
    return _finished_look(rng, cfg, img, side, "perforated", shiny)


def _placed(
    rng: np.random.Generator,
    f,
    half_xy: tuple[float, float],
    hz: float,
    table_half: float,
    is_bin: bool,
    bin_outer: tuple[float, float],
) -> np.ndarray | None:
    """(4, 4) pose of a plate or box of footprint half sides ``half_xy`` (m) standing on the table,
    or None when ``f.placement_tries`` positions all failed: on the table, outside the keep-out
    square around the drop area and outside the bin."""
    sx, sy = half_xy
    if rng.uniform() < f.near_probability:  # just outside the keep-out square (rejection does the rest)
        diag = float(np.hypot(sx, sy))
        ring = (
            f.keepout_half_extent + NEAR_MIN_DIAGONAL_SHARE * diag + f.near_gap[0],
            f.keepout_half_extent + diag + f.near_gap[1],
        )
    else:
        ring = f.ring
    inner = max(ring[0], (f.bin_half_extent[1] + f.bin_wall_thickness + max(sx, sy)) if is_bin else 0)
    outer = min(ring[1], table_half - max(sx, sy))  # stays on the table
    if outer < inner:
        return None
    for _ in range(f.placement_tries):
        r = rng.uniform(inner, outer)
        a = rng.uniform(0, 2 * np.pi)
        pose = _yaw(rng.uniform(0, np.pi), (r * np.cos(a), r * np.sin(a), hz))
        # the radial bounds above do not account for the yaw (a footprint reaches its half diagonal)
        # nor for the bin's corners: a box that hangs over the table edge, reaches into the drop
        # area or cuts into the bin is drawn again
        corners = _footprint((sx, sy), pose)
        if np.abs(corners).max() > table_half:
            continue
        if _overlaps_rectangle(corners, f.keepout_half_extent, f.keepout_half_extent):
            continue
        if is_bin and _overlaps_rectangle(corners, *bin_outer):
            continue
        return pose
    return None


def sample_fixtures(rng: np.random.Generator, cfg: AppearanceConfig) -> SceneFixtures:
    """One scene's fixtures drawn from ``cfg.fixtures`` (``no_fixtures()`` in plain mode)."""
    if not cfg.random:
        return no_fixtures()
    f = cfg.fixtures
    look_rng = np.random.default_rng(int(rng.integers(LOOK_SEED_HIGH)))

    def looked(ext, pose, kind: str, look=None) -> BoxFixture:
        if look is None:
            look = draw_fixture_look(look_rng, cfg, 2 * max(ext))
        return _part(ext, pose, kind, look)

    if rng.uniform() < cfg.table.floor_probability:
        half = float(rng.uniform(*cfg.table.table_half_extent))
        floor: float | None = float(rng.uniform(*cfg.table.floor_depth))
    else:
        half, floor = NO_FIXTURES_TABLE_HALF_EXTENT, None
    boxes: list[BoxFixture] = []
    is_bin = bool(rng.uniform() < f.bin_probability)
    bin_outer = (0.0, 0.0)
    if is_bin:
        hx, hy = rng.uniform(*f.bin_half_extent, 2)
        walls = bin_walls(
            float(hx), float(hy), float(rng.uniform(*f.bin_wall_height)), f.bin_wall_thickness, (0, 0, 0, 1)
        )
        look = draw_fixture_look(look_rng, cfg, 2 * max(max(w.half_extents) for w in walls))
        boxes += [looked(w.half_extents, w.pose, w.kind, look) for w in walls]
        bin_outer = (float(hx) + f.bin_wall_thickness, float(hy) + f.bin_wall_thickness)
    for kind, count, size, height in (
        ("plate", f.plates, f.plate_size, f.plate_height),
        ("box", f.boxes, f.box_size, f.box_height),
    ):
        for _ in range(int(rng.integers(count[0], count[1] + 1))):
            sx, sy = (float(v) for v in rng.uniform(*size, 2) / 2)
            hz = float(rng.uniform(*height) / 2)
            pose = _placed(rng, f, (sx, sy), hz, half, is_bin, bin_outer)
            if pose is not None:
                boxes.append(looked((sx, sy, hz), pose, kind))
    if rng.uniform() < f.wall_probability:
        a = rng.uniform(0, 2 * np.pi)
        d = rng.uniform(*f.wall_distance)
        z = WALL_HALF_HEIGHT - (floor or 0.0)  # stands on the floor, or on the table
        pose = _yaw(a + np.pi / 2, (d * np.cos(a), d * np.sin(a), z))
        boxes.append(looked((WALL_HALF_WIDTH, WALL_HALF_THICKNESS, WALL_HALF_HEIGHT), pose, "wall"))
    # drawn last, from a generator of their own: the parts added later move no earlier draw
    parts_rng = np.random.default_rng(int(look_rng.integers(LOOK_SEED_HIGH)))
    boxes += robot_cell_parts(parts_rng, cfg, half, is_bin, bin_outer)
    return SceneFixtures(tuple(boxes), is_bin, half, floor)


def _part(half_extents, pose, kind: str, look: tuple[FixtureLook, np.ndarray]) -> BoxFixture:
    """A fixture of ``look`` = (its look, its mean RGB in [0, 1]), as ``draw_*_look`` return it."""
    fixture_look, rgb = look
    return BoxFixture(tuple(float(v) for v in half_extents), pose, (*(float(c) for c in rgb), 1.0), kind,
                      fixture_look)


def robot_cell_parts(rng: np.random.Generator, cfg: AppearanceConfig, table_half: float, is_bin: bool,
                     bin_outer: tuple[float, float]) -> list[BoxFixture]:
    """A robot cell's metal parts on the table (``FixtureLookConfig`` ``base_plate_*`` and
    ``profile_*``): a large perforated base plate, then extrusion profiles lying flat, each placed like
    a plate (outside the drop area and the bin; left out when no place is found)."""
    f = cfg.fixtures
    parts: list[BoxFixture] = []
    if rng.uniform() < f.base_plate_probability:
        sx, sy = (float(v) for v in rng.uniform(*f.base_plate_size, 2) / 2)
        hz = float(rng.uniform(*f.plate_height) / 2)
        pose = _placed(rng, f, (sx, sy), hz, table_half, is_bin, bin_outer)
        if pose is not None:
            parts.append(_part((sx, sy, hz), pose, "plate", draw_base_plate_look(rng, cfg, 2 * max(sx, sy))))
    for _ in range(int(rng.integers(f.profiles[0], f.profiles[1] + 1))):
        length = float(rng.uniform(*f.profile_length))
        across = up = float(rng.uniform(*f.profile_section))
        if rng.uniform() < f.profile_double_probability:  # 40 x 80: lying on its narrow or its wide face
            if rng.uniform() < PROFILE_UPRIGHT_SHARE:
                up *= 2
            else:
                across *= 2
        pose = _placed(rng, f, (length / 2, across / 2), up / 2, table_half, is_bin, bin_outer)
        if pose is not None:
            parts.append(_part((length / 2, across / 2, up / 2), pose, "profile",
                               draw_profile_look(rng, cfg, length, across, up)))
    return parts


FIXTURES_FILE = "fixtures.json"
"""Per scene folder (``scenes/scene_XXXX/``): the scene's fixtures as geometry, so the simulator can replay
bins and walls. graspnetAPI's loaders read fixed file names only and ignore it."""
FIXTURES_FORMAT = 1
"""Version of the ``fixtures.json`` layout."""
FIXTURE_KINDS = ("bin_wall", "plate", "box", "wall", "profile")


def fixtures_to_dict(fixtures: SceneFixtures) -> dict:
    """The fixtures' geometry as JSON-ready data (half extents and box → table poses in metres, the flat
    colour, the kind); the looks' textures are not kept (a replay draws the flat colour)."""
    return {
        "format": FIXTURES_FORMAT,
        "frame": "table (z up, table top z = 0), metres",
        "is_bin": bool(fixtures.is_bin),
        "table_half_extent": float(fixtures.table_half_extent),
        "floor_depth": None if fixtures.floor_depth is None else float(fixtures.floor_depth),
        "boxes": [
            {
                "kind": b.kind,
                "half_extents": [float(v) for v in b.half_extents],
                "pose": np.asarray(b.pose, np.float64).tolist(),
                "rgba": [float(v) for v in b.rgba],
            }
            for b in fixtures.boxes
        ],
    }


def fixtures_from_dict(data: dict, where: str = "fixtures") -> SceneFixtures:
    """Inverse of :func:`fixtures_to_dict` (geometry and flat colours; ``look`` None).

    Raises:
        ValueError: a field is missing or malformed (named with ``where``).
    """
    try:
        if data.get("format") != FIXTURES_FORMAT:
            raise ValueError(f"format {data.get('format')!r}, expected {FIXTURES_FORMAT}")
        boxes = []
        for k, b in enumerate(data["boxes"]):
            ext = tuple(float(v) for v in b["half_extents"])
            pose = np.asarray(b["pose"], np.float64)
            rgba = tuple(float(v) for v in b["rgba"])
            if len(ext) != 3 or not all(np.isfinite(ext)) or min(ext) <= 0:
                raise ValueError(f"box {k}: half_extents must be 3 finite values > 0 m, got {ext}")
            if pose.shape != (4, 4) or not np.isfinite(pose).all():
                raise ValueError(f"box {k}: pose must be a finite 4 x 4 matrix, got shape {pose.shape}")
            if len(rgba) != 4 or b["kind"] not in FIXTURE_KINDS:
                raise ValueError(f"box {k}: rgba must have 4 values and kind be one of {FIXTURE_KINDS}")
            boxes.append(BoxFixture(ext, pose, rgba, str(b["kind"])))
        floor = data["floor_depth"]
        return SceneFixtures(
            tuple(boxes),
            bool(data["is_bin"]),
            float(data["table_half_extent"]),
            None if floor is None else float(floor),
        )
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ValueError(f"{where}: malformed fixtures ({type(exc).__name__}: {exc})") from None


def write_scene_fixtures(scene_dir: str | Path, fixtures: SceneFixtures) -> Path:
    """Write ``scene_dir/fixtures.json`` atomically; returns its path."""
    path = Path(scene_dir) / FIXTURES_FILE
    write_text_atomic(path, json.dumps(fixtures_to_dict(fixtures), indent=1))
    return path


def read_scene_fixtures(scene_dir: str | Path) -> SceneFixtures | None:
    """The fixtures of a scene folder, or None when it has no ``fixtures.json`` (a dataset made before
    fixtures were saved, or by another tool).

    Raises:
        DatasetError: the file is unreadable or malformed.
    """
    path = Path(scene_dir) / FIXTURES_FILE
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise DatasetError(f"{path}: unreadable ({exc})") from None
    try:
        return fixtures_from_dict(data, str(path))
    except ValueError as exc:
        raise DatasetError(str(exc)) from None
