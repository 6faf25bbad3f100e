"""Fixtures: static boxes that are part of a scene but not objects to grasp.

Plates and tall boxes at the border of the view (a robot's base plate, clamps, other equipment), a
wall behind the table, and the walls of a bin for the bin-picking scene type. Fixtures are static in
physics (objects settle against bin walls), are drawn in every view with label 0 (background: not
graspable), and are part of the scene mesh of the collision labels, so no collision-free label grasp
passes through a bin wall.

Frames: a fixture's pose is box frame → table frame (table top z = 0, z up), metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from edgegrasp.geometry.rotations import make_transform
from edgegrasp.synth.appearance import AppearanceConfig
from edgegrasp.synth.textures import random_color

WALL_HALF_WIDTH = 1.0
"""Half width of a wall behind the table, m."""
WALL_HALF_HEIGHT = 0.6
"""Half height of that wall, m."""
WALL_HALF_THICKNESS = 0.01
"""Half thickness of that wall, m."""


@dataclass(frozen=True)
class BoxFixture:
    """One static box.

    Attributes:
        half_extents: (3,) half sides along the box axes, m.
        pose: (4, 4) box → table.
        rgba: colour.
        kind: ``bin_wall``, ``plate``, ``box`` or ``wall``.
    """

    half_extents: tuple[float, float, float]
    pose: np.ndarray
    rgba: tuple[float, float, float, float]
    kind: str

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


def sample_fixtures(rng: np.random.Generator, cfg: AppearanceConfig) -> SceneFixtures:
    """One scene's fixtures drawn from ``cfg.fixtures`` (``no_fixtures()`` in plain mode)."""
    if not cfg.random:
        return no_fixtures()
    f = cfg.fixtures

    def rgba() -> tuple[float, float, float, float]:
        return (*(float(c) for c in random_color(rng, cfg.colors)), 1.0)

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
        boxes += bin_walls(
            float(hx), float(hy), float(rng.uniform(*f.bin_wall_height)), f.bin_wall_thickness, rgba()
        )
        bin_outer = (float(hx) + f.bin_wall_thickness, float(hy) + f.bin_wall_thickness)
    for kind, count, size, height in (
        ("plate", f.plates, f.plate_size, f.plate_height),
        ("box", f.boxes, f.box_size, f.box_height),
    ):
        for _ in range(int(rng.integers(count[0], count[1] + 1))):
            sx, sy = rng.uniform(*size, 2) / 2
            hz = rng.uniform(*height) / 2
            ring = max(
                f.ring[0], (f.bin_half_extent[1] + f.bin_wall_thickness + max(sx, sy)) if is_bin else 0
            )
            outer = min(f.ring[1], half - max(sx, sy))  # stays on the table
            if outer < ring:
                continue
            r = rng.uniform(ring, outer)
            a = rng.uniform(0, 2 * np.pi)
            pose = _yaw(rng.uniform(0, np.pi), (r * np.cos(a), r * np.sin(a), hz))
            color = rgba()
            # the radial bounds above do not account for the yaw (a footprint reaches its half diagonal)
            # nor for the bin's corners: drop a box that hangs over the table edge or cuts into the bin
            corners = _footprint((float(sx), float(sy)), pose)
            if np.abs(corners).max() > half or (is_bin and _overlaps_rectangle(corners, *bin_outer)):
                continue
            boxes.append(BoxFixture((float(sx), float(sy), float(hz)), pose, color, kind))
    if rng.uniform() < f.wall_probability:
        a = rng.uniform(0, 2 * np.pi)
        d = rng.uniform(*f.wall_distance)
        z = WALL_HALF_HEIGHT - (floor or 0.0)  # stands on the floor, or on the table
        pose = _yaw(a + np.pi / 2, (d * np.cos(a), d * np.sin(a), z))
        boxes.append(
            BoxFixture((WALL_HALF_WIDTH, WALL_HALF_THICKNESS, WALL_HALF_HEIGHT), pose, rgba(), "wall")
        )
    return SceneFixtures(tuple(boxes), is_bin, half, floor)
