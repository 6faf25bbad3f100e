"""Procedural primitive objects: boxes, cylinders, prisms, frustums, capsules, ellipsoids, tori, wedges,
irregular convex hulls and two-box blocks, of random graspable sizes, written as a mesh folder.

Why: the packaged training objects are pybullet's ``random_urdfs`` (blocky and rounded blobs) and a few
household scans; in simulated clutter removal the shipped model slips and collides most on shapes of
kinds it never saw (a lying cylinder, a prism's sloped faces, a ring lying flat: docs/simgrasp.md).
A family of parametric shapes with random proportions widens what training shows, as EGAD (Morrison
et al. 2020) and Dex-Net's procedural objects do. The folder is a ``--household-dir`` / ``--mesh-dir``
for ``edgegrasp synth``: files in ``OUT/<split>/`` go to that split, and ``OUT/primitives.json``
records each object's family and parameters (metres), so the set is reproducible from its seed.

Sizes: every object fits the gripper across at least one axis (its smallest extent ≤
``MAX_GRASP_EXTENT_M``, below the 10 cm opening) and is longer than the 1.5 cm household minimum.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh

from edgegrasp.errors import InputError
from edgegrasp.utils.atomic import write_text_atomic

FAMILIES: tuple[str, ...] = (
    "box", "cylinder", "prism", "frustum", "capsule", "ellipsoid", "torus", "wedge", "hull", "block2",
)
"""The shape families, dealt round-robin so every family has its share."""
MAX_GRASP_EXTENT_M = 0.08
"""Largest allowed smallest extent, m: the 10 cm gripper opening minus margin on both sides."""
MIN_EXTENT_M = 0.02
"""Smallest allowed longest extent, m (above the 1.5 cm household minimum of ``synth.objects``)."""
ROUND_SECTIONS = 48
"""Facets around cylinders, frustums and capsules (a 48-gon is within 0.2 % of the circle)."""
TORUS_SECTIONS = (48, 16)
"""(around the ring, around the tube) facets of a torus."""
ELLIPSOID_SUBDIVISIONS = 3
"""Icosphere subdivisions of an ellipsoid (642 vertices)."""
PRISM_SIDES = (3, 4, 5, 6)
"""Side counts of the prisms (polygon sections)."""
HULL_POINTS = (8, 20)
"""Random points (min, max) whose convex hull is an irregular polyhedron."""
SPLITS = ("seen", "similar", "novel")
MAX_DRAWS = 20
"""Draws of one object before giving up on a gripper-sized one."""
BLOCK_OVERLAP_M = 0.005
"""How far the second box of an L / T block sinks into the first, m (the union is then one solid)."""


@dataclass(frozen=True)
class Primitive:
    """One generated object.

    Attributes:
        name: file stem, ``prim_NNN_family``.
        family: one of ``FAMILIES``.
        params: the family's parameters, metres (and counts), as drawn.
        extents: (3,) axis-aligned extents of the mesh, m.
    """

    name: str
    family: str
    params: dict
    extents: tuple[float, float, float]


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _box(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    dims = sorted([_u(rng, 0.02, 0.08), _u(rng, 0.02, 0.10), _u(rng, 0.03, 0.16)])
    return trimesh.creation.box(extents=dims), {"extents": dims}


def _cylinder(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    p = {"radius": _u(rng, 0.015, 0.04), "height": _u(rng, 0.03, 0.16)}
    return trimesh.creation.cylinder(p["radius"], p["height"], sections=ROUND_SECTIONS), p


def _prism(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    """A regular n-gon prism stretched in its section (an irregular prism), axis along z."""
    p = {
        "sides": int(rng.choice(PRISM_SIDES)), "circumradius": _u(rng, 0.02, 0.045),
        "height": _u(rng, 0.03, 0.14), "stretch": _u(rng, 0.7, 1.3),
    }
    mesh = trimesh.creation.cylinder(p["circumradius"], p["height"], sections=p["sides"])
    mesh.apply_scale((p["stretch"], 1.0, 1.0))
    return mesh, p


def _frustum(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    """A truncated cone: a cylinder whose top ring is shrunk by ``top_ratio``."""
    p = {"radius": _u(rng, 0.02, 0.045), "height": _u(rng, 0.04, 0.12), "top_ratio": _u(rng, 0.25, 0.85)}
    mesh = trimesh.creation.cylinder(p["radius"], p["height"], sections=ROUND_SECTIONS)
    v = mesh.vertices.copy()
    top = v[:, 2] > 0
    v[top, :2] *= p["top_ratio"]
    return trimesh.Trimesh(v, mesh.faces, process=True), p


def _capsule(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    p = {"radius": _u(rng, 0.015, 0.035), "height": _u(rng, 0.02, 0.10)}
    return trimesh.creation.capsule(height=p["height"], radius=p["radius"], count=[ROUND_SECTIONS, 24]), p


def _ellipsoid(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    radii = sorted([_u(rng, 0.015, 0.035), _u(rng, 0.015, 0.05), _u(rng, 0.02, 0.06)])
    mesh = trimesh.creation.icosphere(subdivisions=ELLIPSOID_SUBDIVISIONS)
    mesh.apply_scale(radii)
    return mesh, {"radii": radii}


def _torus(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    major = _u(rng, 0.025, 0.05)
    p = {"major_radius": major, "minor_radius": _u(rng, 0.007, min(0.018, 0.5 * major))}
    mesh = trimesh.creation.torus(
        p["major_radius"], p["minor_radius"],
        major_sections=TORUS_SECTIONS[0], minor_sections=TORUS_SECTIONS[1],
    )
    return mesh, p


def _wedge(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    """A triangular section (base, height, apex offset) extruded along z: sloped faces."""
    p = {
        "base": _u(rng, 0.03, 0.08), "rise": _u(rng, 0.02, 0.07), "apex": _u(rng, 0.0, 1.0),
        "length": _u(rng, 0.04, 0.14),
    }
    tri = np.array([[0.0, 0.0], [p["base"], 0.0], [p["apex"] * p["base"], p["rise"]]])
    pts = np.concatenate([np.c_[tri, np.zeros(3)], np.c_[tri, np.full(3, p["length"])]])
    return trimesh.convex.convex_hull(pts), p


def _hull(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    """The convex hull of random points in a random box: an irregular polyhedron."""
    n = int(rng.integers(HULL_POINTS[0], HULL_POINTS[1] + 1))
    box = sorted([_u(rng, 0.03, 0.07), _u(rng, 0.03, 0.09), _u(rng, 0.04, 0.12)])
    pts = rng.uniform(-0.5, 0.5, size=(n, 3)) * np.asarray(box)
    corners = np.array([[-0.5, -0.5, -0.5], [0.5, 0.5, 0.5]]) * np.asarray(box)  # keeps it box-sized
    return trimesh.convex.convex_hull(np.concatenate([pts, corners])), {"points": n, "box": box}


def _block2(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    """Two boxes joined into an L or T (non-convex), as a union of overlapping solids."""
    a = [_u(rng, 0.02, 0.05), _u(rng, 0.02, 0.05), _u(rng, 0.06, 0.12)]
    b = [_u(rng, 0.02, 0.05), _u(rng, 0.04, 0.09), _u(rng, 0.02, 0.04)]
    at = _u(rng, -0.5, 0.5) * (a[2] - b[2])  # where along the first box the second sits
    first = trimesh.creation.box(extents=a)
    second = trimesh.creation.box(extents=b)
    second.apply_translation((0.0, 0.5 * (a[1] + b[1]) - BLOCK_OVERLAP_M, at))
    mesh = trimesh.boolean.union([first, second], engine="manifold")
    return mesh, {"first": a, "second": b, "offset": at}


BUILDERS: dict[str, Callable[[np.random.Generator], tuple[trimesh.Trimesh, dict]]] = {
    "box": _box, "cylinder": _cylinder, "prism": _prism, "frustum": _frustum, "capsule": _capsule,
    "ellipsoid": _ellipsoid, "torus": _torus, "wedge": _wedge, "hull": _hull, "block2": _block2,
}


def make_primitive(family: str, rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    """One watertight primitive of ``family``, centred at its centroid, metres, with its parameters.

    Draws that come out too large to grasp across any axis (all extents > ``MAX_GRASP_EXTENT_M``) are
    drawn again, up to ``MAX_DRAWS`` times (deterministic for the generator's state).

    Raises:
        InputError: an unknown family.
        RuntimeError: no gripper-sized watertight draw in ``MAX_DRAWS`` (a bug: tested per family).
    """
    if family not in BUILDERS:
        raise InputError(f"primitives: unknown family {family!r} (choose from {', '.join(FAMILIES)})")
    for _ in range(MAX_DRAWS):
        mesh, params = BUILDERS[family](rng)
        mesh.apply_translation(-mesh.centroid)
        ext = np.asarray(mesh.extents)
        if not (mesh.is_watertight and mesh.is_volume):
            raise RuntimeError(f"primitives: a {family} came out not watertight ({params})")
        if ext.min() <= MAX_GRASP_EXTENT_M and ext.max() >= MIN_EXTENT_M:
            return mesh, params
    raise RuntimeError(f"primitives: no gripper-sized {family} in {MAX_DRAWS} draws (last extents {ext} m)")


def _obj_text(mesh: trimesh.Trimesh) -> str:
    """OBJ text of a mesh, geometry only (``synth`` colours user meshes by their file names)."""
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in mesh.vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.faces]
    return "\n".join(lines) + "\n"


def write_primitives(
    out_dir: str | Path,
    count: int,
    seed: int = 0,
    split: str = "seen",
    families: tuple[str, ...] = FAMILIES,
) -> list[Primitive]:
    """Write ``count`` primitives as ``out_dir/<split>/prim_NNN_<family>.obj`` and
    ``out_dir/primitives.json``; families dealt round-robin, sizes from ``np.random.default_rng(seed)``.

    Every file is written atomically; rerunning with the same arguments rewrites the same files.

    Raises:
        InputError: ``count`` < 1, an unknown split or family, or ``out_dir`` exists as a file.
    """
    if count < 1:
        raise InputError(f"primitives: --count must be at least 1, got {count}")
    if split not in SPLITS:
        raise InputError(f"primitives: --split must be one of {', '.join(SPLITS)}, got {split!r}")
    unknown = [f for f in families if f not in BUILDERS]
    if unknown or not families:
        raise InputError(f"primitives: unknown families {unknown} (choose from {', '.join(FAMILIES)})")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"primitives: {out} exists and is not a directory")
    folder = out / split
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    made: list[Primitive] = []
    for k in range(count):
        family = families[k % len(families)]
        mesh, params = make_primitive(family, rng)
        name = f"prim_{k:03d}_{family}"
        write_text_atomic(folder / f"{name}.obj", _obj_text(mesh))
        made.append(Primitive(name, family, params, tuple(float(e) for e in mesh.extents)))
    objects = [asdict(p) for p in made]
    manifest = {"seed": seed, "split": split, "families": list(families), "objects": objects}
    write_text_atomic(out / "primitives.json", json.dumps(manifest, indent=1))
    return made
