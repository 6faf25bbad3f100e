"""Object library for synthetic scenes: packaged and user meshes cleaned to one watertight outer surface.

Sources:
  * pybullet_data ``random_urdfs/NNN``: procedural shapes stored as V-HACD convex decompositions whose
    pieces touch along coincident internal faces. Each piece's hull is inflated by ``INFLATE_M`` and
    the hulls are unioned with manifold3d, which removes the internal faces (a plain union keeps them);
    physics keeps the original compound. Families by shape: ``blocky`` (mostly axis-aligned faces),
    ``blob`` (rounded), ``mixed``.
  * pybullet_data named meshes (duck, bunny, torus, ...), rescaled to household sizes: family ``named``.
  * a user folder of OBJ/PLY/STL/GLB/glTF meshes with a unit scale: family ``user`` (``--mesh-dir``,
    instead of the packaged ones), or ``household`` (``--household-dir``, beside them).

A mesh that cannot be read, has NaN vertices, is not object-sized (longer than 0.6 m or shorter than
1.5 cm: a unit hint is given), is not watertight, or stays in several bodies (floating parts) is
skipped with a reason. User and household meshes whose pieces are open are repaired where possible
(holes filled, or open pieces replaced by their convex hulls) when the repaired surface stays within
``REPAIR_MAX_DEVIATION_M`` of the file's; the deviation is reported. The model frame of every object
has its origin at the centre of mass (axes as in the source file), so poses are centre-of-mass poses.

Splits, as on GraspNet: ``seen`` objects (train and test_seen scenes) and ``similar`` objects
(test_similar) are disjoint instances of the same random_urdfs families; ``novel`` objects
(test_novel) are the named meshes (or the user's ``novel/`` folder).
"""

from __future__ import annotations

import logging
import re
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import trimesh

from edgegrasp.errors import InputError

log = logging.getLogger(__name__)

Family = Literal["blocky", "blob", "mixed", "named", "user", "household"]
Split = Literal["seen", "similar", "novel"]

INFLATE_M = 0.0002
"""Outward offset of each V-HACD hull before the union, m (closes the touching seams; measured 0.2 mm)."""
AXIS_TOL_DEG = 10.0
"""A face counts as axis-aligned when its normal is within this angle of one of 3 dominant axes."""
BLOCKY_MIN_FRACTION = 0.8
"""Axis-aligned area fraction at or above which a shape is ``blocky``."""
BLOB_MAX_FRACTION = 0.5
"""Axis-aligned area fraction below which a shape is ``blob``; in between is ``mixed``."""
AXIS_CANDIDATES = 64
"""Largest faces tried as the first dominant axis."""
DENSE_MAX_EDGE_M = 0.002
"""Edge length of the dense ``nontextured.ply``, m: a vertex every ≤ 2 mm, like GraspNet's scans."""
NUM_RANDOM_URDFS = 1000
"""Folders ``random_urdfs/000`` .. ``999`` in pybullet_data."""
USER_MESH_SUFFIXES = (".obj", ".ply", ".stl", ".glb", ".gltf")
USER_SPLIT_FOLDERS: tuple[Split, ...] = ("seen", "similar", "novel")

DEFAULT_RGBA = (0.7, 0.7, 0.7, 1.0)
USER_COLOR_RANGE = (0.2, 0.95)
"""User meshes get a random RGB colour with channels in this range."""


@dataclass(frozen=True)
class NamedMesh:
    """A pybullet_data mesh with the size it gets: ``target_extent`` (isotropic, longest side, m) or
    ``scale`` (per-axis factors, e.g. jenga's anisotropic URDF scale)."""

    name: str
    path: str  # relative to pybullet_data
    target_extent: float | None = None
    scale: tuple[float, float, float] | None = None
    rgba: tuple[float, float, float, float] = DEFAULT_RGBA


NAMED_MESHES: tuple[NamedMesh, ...] = (
    NamedMesh("duck", "duck.obj", target_extent=0.10, rgba=(0.95, 0.8, 0.1, 1.0)),
    NamedMesh("teddy", "teddy2_VHACD_CHs.obj", target_extent=0.10, rgba=(0.6, 0.4, 0.2, 1.0)),
    NamedMesh("bunny", "bunny.obj", target_extent=0.10, rgba=(0.85, 0.85, 0.8, 1.0)),
    NamedMesh("soccerball", "soccerball.obj", target_extent=0.07, rgba=(0.9, 0.9, 0.9, 1.0)),
    NamedMesh("torus", "torus/torus_textured.obj", target_extent=0.08, rgba=(0.2, 0.6, 0.9, 1.0)),
    NamedMesh("domino", "domino/domino.obj", target_extent=0.08, rgba=(0.95, 0.95, 0.9, 1.0)),
    NamedMesh("jenga", "jenga/jenga.obj", scale=(0.15, 0.05, 0.03), rgba=(0.8, 0.6, 0.4, 1.0)),
    NamedMesh("sphere", "textured_sphere_smooth.obj", target_extent=0.06, rgba=(0.9, 0.2, 0.2, 1.0)),
    NamedMesh("cube", "cube.obj", target_extent=0.05, rgba=(0.3, 0.8, 0.3, 1.0)),
    NamedMesh("toy_cylinder", "toys/cylinder.obj", target_extent=0.08, rgba=(0.9, 0.5, 0.1, 1.0)),
    NamedMesh("toy_prism", "toys/prism.obj", target_extent=0.08, rgba=(0.5, 0.2, 0.7, 1.0)),
    NamedMesh("mug", "objects/mug.obj", target_extent=0.10, rgba=(0.9, 0.9, 0.95, 1.0)),
    NamedMesh("lego", "lego/lego.obj", target_extent=0.06, rgba=(0.9, 0.1, 0.1, 1.0)),
)
"""Named pybullet_data meshes tried for the novel split (mug and lego are open / in pieces: skipped)."""


@dataclass(frozen=True)
class ObjectSource:
    """Where an object comes from, enough to rebuild it deterministically in any process.

    Attributes:
        name: human-readable name (``random_urdf_042``, ``duck``, a user file stem).
        family: shape family.
        path: mesh file.
        scale: (3,) per-axis factor from file units to metres.
        rgba: render colour.
        compound: True when ``path`` is a convex decomposition whose pieces physics can use as is.
        texture: the mesh's own colour image (from its MTL's ``map_Kd``), None when it has none.
        has_uv: the file carries per-vertex UV coordinates (rendered with them; merged away for
            physics, labels and ``nontextured.ply``).
    """

    name: str
    family: Family
    path: str
    scale: tuple[float, float, float]
    rgba: tuple[float, float, float, float] = DEFAULT_RGBA
    compound: bool = False
    texture: str | None = None
    has_uv: bool = False


@dataclass(frozen=True)
class CleanObject:
    """A cleaned object in its model frame (origin at the centre of mass), metres.

    Attributes:
        source: where it came from.
        mesh: watertight single-body triangle mesh, outward normals.
        com: (3,) centre of mass in the source file's scaled frame, m (model = scaled source − com).
        repair: how the mesh was repaired, None when it was used as it is.
    """

    source: ObjectSource
    mesh: trimesh.Trimesh
    com: np.ndarray = field(repr=False)
    repair: str | None = None
    """How a user / household mesh was repaired (with the deviation), None when it was not."""


class SkippedObject(InputError):
    """A source mesh that cannot be used; the message says why."""


def pybullet_data_path() -> Path:
    import pybullet_data

    return Path(pybullet_data.getDataPath())


def load_raw_mesh(path: str | Path, scale: tuple[float, float, float], merge: bool = True) -> trimesh.Trimesh:
    """Load a mesh file as one triangle mesh scaled to metres, without visuals.

    With ``merge`` the vertices are merged by position (texture seams closed); without it the file's
    own vertex indexing is kept, so the pieces of a convex decomposition stay separate bodies.
    """
    path = Path(path)
    if not path.is_file():
        raise SkippedObject(f"{path}: file not found")
    try:
        # geometry only: skip the materials, so a broken texture image cannot stop the load (and a
        # large one is not decoded every time an object is cleaned)
        loaded = trimesh.load(str(path), force="mesh", process=False, skip_materials=True)
        if not isinstance(loaded, trimesh.Trimesh):
            raise SkippedObject(f"{path}: no triangles in the file (read as a {type(loaded).__name__})")
        vertices = np.asarray(loaded.vertices, np.float64)
        faces = np.asarray(loaded.faces)
    except SkippedObject:
        raise
    except Exception as exc:  # noqa: BLE001 - any parser failure: the file is not a readable mesh
        raise SkippedObject(f"{path}: cannot be read as a mesh ({type(exc).__name__}: {exc})") from exc
    if len(faces) == 0 or len(vertices) == 0:
        raise SkippedObject(f"{path}: no faces (an empty or truncated file?)")
    if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        raise SkippedObject(f"{path}: malformed mesh (vertices {vertices.shape}, faces {faces.shape})")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise SkippedObject(f"{path}: faces index vertices that the file does not have (truncated?)")
    vertices = vertices * np.asarray(scale, np.float64)
    if not np.isfinite(vertices).all():
        raise SkippedObject(f"{path}: NaN or infinite vertices")
    return trimesh.Trimesh(vertices, faces, process=merge)


def union_of_inflated_hulls(bodies: list[trimesh.Trimesh], inflate: float = INFLATE_M) -> trimesh.Trimesh:
    """One outer surface from touching convex pieces: inflate each hull by ``inflate`` m, then union them."""
    hulls = []
    for body in bodies:
        hull = body.convex_hull
        hulls.append(trimesh.Trimesh(hull.vertices + inflate * hull.vertex_normals, hull.faces, process=True))
    if len(hulls) == 1:
        return hulls[0]
    return trimesh.boolean.union(hulls, engine="manifold")


def clean_mesh(source: ObjectSource) -> CleanObject:
    """Rebuild one object from its source as a watertight single body centred at its centre of mass.

    Raises:
        SkippedObject: unreadable, NaN vertices, not object-sized, a user mesh of more than
            ``MAX_USER_MESH_FACES`` faces, not watertight (and not repairable), several bodies (floating
            parts), or zero volume.
    """
    raw = load_raw_mesh(source.path, source.scale, merge=not source.compound)
    check_object_size(source, float(raw.extents.max()))
    if repairable(source) and len(raw.faces) > MAX_USER_MESH_FACES:
        raise SkippedObject(
            f"{source.name} ({source.path}): {len(raw.faces):,} faces, more than the {MAX_USER_MESH_FACES:,} "
            "a user mesh may have (cleaning, repair and labels take time and memory in proportion: "
            "~25 s and ~2 GB at the limit); simplify it first (e.g. quadric decimation)"
        )
    mesh, repair = _outer_surface(source, raw)
    trimesh.repair.fix_normals(mesh)
    n_bodies = len(mesh.split(only_watertight=False))
    if n_bodies != 1:
        raise SkippedObject(
            f"{source.name} ({source.path}): {n_bodies} separate bodies after cleaning (floating parts)"
        )
    if not mesh.is_watertight or not mesh.is_volume:
        raise SkippedObject(f"{source.name} ({source.path}): not a watertight volume after cleaning")
    com = np.asarray(mesh.center_mass, np.float64)
    mesh = mesh.copy()
    mesh.apply_translation(-com)  # no re-processing: merging close vertices again can break the surface
    if not mesh.is_watertight:
        raise SkippedObject(f"{source.name} ({source.path}): not watertight after centring")
    return CleanObject(source, mesh, com, repair)


def check_object_size(source: ObjectSource, extent: float) -> None:
    """Refuse a mesh that is not object-sized (longest side ``extent`` m), with a ``--mesh-scale`` hint.

    Raises:
        SkippedObject: longer than ``MAX_OBJECT_EXTENT_M``, or (user and household meshes) shorter
            than ``MIN_OBJECT_EXTENT_M``.
    """
    scale = source.scale[0]
    if extent > MAX_OBJECT_EXTENT_M:
        hint = ""
        for factor, unit in UNIT_HINTS:  # the first unit that makes the mesh object-sized
            if MIN_HINT_EXTENT_M <= factor * extent <= MAX_OBJECT_EXTENT_M:
                hint = f" (a mesh in {unit}? use --mesh-scale {factor * scale:g})"
                break
        raise SkippedObject(
            f"{source.name} ({source.path}): {extent:.3g} m long at scale {scale:g}, more than the "
            f"{MAX_OBJECT_EXTENT_M} m of a graspable object{hint}"
        )
    # packaged shapes keep their sizes (random_urdfs 602 and 824 are 1.5 and 0.8 cm long): the
    # libraries of the presets do not change
    if extent < MIN_OBJECT_EXTENT_M and repairable(source):
        fits = [f for f in SMALL_UNIT_FACTORS if MIN_HINT_EXTENT_M <= f * extent <= MAX_OBJECT_EXTENT_M]
        best = min(fits, key=lambda f: abs(np.log(f * extent / TYPICAL_EXTENT_M)), default=None)
        hint = f" (wrong units? use --mesh-scale {best * scale:g})" if best is not None else ""
        raise SkippedObject(
            f"{source.name} ({source.path}): {extent * 1000:.3g} mm long at scale {scale:g}, less than "
            f"the {MIN_OBJECT_EXTENT_M * 1000:g} mm below which the gripper finds no grasp{hint}"
        )


def repairable(source: ObjectSource) -> bool:
    """User and household meshes are repaired; packaged ones are used as they are or skipped."""
    return source.family in ("user", "household")


def _outer_surface(source: ObjectSource, raw: trimesh.Trimesh) -> tuple[trimesh.Trimesh, str | None]:
    """One outer surface of a loaded mesh, and how it was repaired (None: as it is)."""
    bodies = [trimesh.Trimesh(b.vertices, b.faces, process=True) for b in raw.split(only_watertight=False)]
    if len(bodies) == 1 and raw.is_watertight and not source.compound:
        return raw, None
    open_bodies = [i for i, b in enumerate(bodies) if not b.is_watertight]
    where = f"{source.name} ({source.path})"
    if open_bodies:
        if not repairable(source):
            raise SkippedObject(f"{where}: {len(open_bodies)} of {len(bodies)} pieces are not watertight")
        return repair_open_pieces(source, raw, bodies)
    if not (source.compound or len(bodies) > 1):
        if raw.is_watertight or not repairable(source):
            return raw, None
        # split() closed the piece (it fills triangle and quad holes): use it
        return bodies[0], _checked_repair(where, raw, bodies[0], "not watertight: small holes filled")
    mesh = union_of_inflated_hulls(bodies)
    if not repairable(source):
        return mesh, None
    how = f"{len(bodies)} separate bodies: union of their convex hulls"
    return mesh, _checked_repair(where, raw, mesh, how)


def repair_open_pieces(
    source: ObjectSource, raw: trimesh.Trimesh, bodies: list[trimesh.Trimesh]
) -> tuple[trimesh.Trimesh, str]:
    """Close the open pieces of a mesh: fill their holes where that closes them, else replace them by
    their (0.2 mm inflated) convex hulls, and union the pieces.

    Raises:
        SkippedObject: the repaired surface strays more than ``REPAIR_MAX_DEVIATION_M`` from the file's.
    """
    where = f"{source.name} ({source.path})"
    pieces, filled, hulled = [], 0, 0
    for body in bodies:
        if body.is_watertight:
            pieces.append(body)
            continue
        closed = body.copy()
        trimesh.repair.fill_holes(closed)
        if closed.is_watertight and closed.is_volume:
            pieces.append(closed)
            filled += 1
            continue
        pieces.append(_solid_hull(body))
        hulled += 1
    done = [
        f"{filled} filled" if filled else "",
        f"{hulled} replaced by convex hulls" if hulled else "",
    ]
    how = f"not watertight: {filled + hulled} of {len(bodies)} pieces open, " + ", ".join(
        d for d in done if d
    )
    if len(pieces) == 1:
        mesh = pieces[0]
    else:
        try:
            mesh = trimesh.boolean.union(pieces, engine="manifold")
        except Exception as exc:  # noqa: BLE001 - manifold refuses a piece: not repairable
            raise SkippedObject(f"{where}: not watertight, and the repair failed ({exc})") from exc
    return mesh, _checked_repair(where, raw, mesh, how)


def _solid_hull(body: trimesh.Trimesh) -> trimesh.Trimesh:
    """The convex hull of a piece grown by ``INFLATE_M`` along ±x, ±y, ±z: a volume even for a flat piece."""
    offsets = INFLATE_M * np.concatenate([np.eye(3), -np.eye(3)])
    points = (np.asarray(body.vertices)[:, None, :] + offsets[None]).reshape(-1, 3)
    return trimesh.convex.convex_hull(points)


def repair_deviation(original: trimesh.Trimesh, repaired: trimesh.Trimesh) -> tuple[float, float, float]:
    """How far a repair moved a surface, m, from seeded surface samples (accurate to about their
    spacing, ~1 mm for a 10 cm object).

    Returns:
        (max, mean) distance from the file's surface to the repaired one (what the repair lost: a
        concavity under a hull), and the max distance from the repaired surface to the file's (what it
        added: the patches over holes and openings).
    """
    from scipy.spatial import cKDTree

    a, _ = trimesh.sample.sample_surface(original, REPAIR_SAMPLES, seed=1)
    b, _ = trimesh.sample.sample_surface(repaired, REPAIR_SAMPLES, seed=0)
    lost, _ = cKDTree(b).query(a)
    added, _ = cKDTree(a).query(b)
    return float(lost.max()), float(lost.mean()), float(added.max())


def _checked_repair(where: str, raw: trimesh.Trimesh, mesh: trimesh.Trimesh, how: str) -> str:
    """The repair note with its deviation; refuses a repair that moves the file's surface too far."""
    worst, mean, patch = repair_deviation(raw, mesh)
    moved = f"the file's surface lies within {worst * 1000:.1f} mm of it (mean {mean * 1000:.1f} mm)"
    note = f"repaired ({how}); {moved}, patches reach {patch * 1000:.1f} mm from it"
    if worst > REPAIR_MAX_DEVIATION_M:
        raise SkippedObject(f"{where}: {note}: more than the {REPAIR_MAX_DEVIATION_M * 1000:g} mm allowed")
    return note


def dense_mesh(mesh: trimesh.Trimesh, max_edge: float = DENSE_MAX_EDGE_M) -> trimesh.Trimesh:
    """Subdivide until every edge is ≤ ``max_edge`` m (the evaluator's model points are the vertices)."""
    vertices, faces = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=max_edge)
    return trimesh.Trimesh(vertices, faces, process=True)


def axis_aligned_fraction(mesh: trimesh.Trimesh, tol_deg: float = AXIS_TOL_DEG) -> float:
    """Fraction of surface area whose normal is within ``tol_deg`` of one of 3 dominant orthogonal axes.

    The first axis is the candidate (normal of one of the largest faces) that explains most area; the
    second the best normal orthogonal to it; the third their cross product.
    """
    normals, areas = mesh.face_normals, mesh.area_faces
    cos_tol = np.cos(np.deg2rad(tol_deg))
    # stable: equal-area faces keep mesh order (numpy's default sort orders ties by CPU: SIMD sorts)
    order = np.argsort(-areas, kind="stable")[:AXIS_CANDIDATES]

    def explained(axis: np.ndarray) -> float:
        return float(areas[np.abs(normals @ axis) >= cos_tol].sum())

    a1 = normals[order[np.argmax([explained(normals[i]) for i in order])]]
    ortho = order[np.abs(normals[order] @ a1) < np.sin(np.deg2rad(tol_deg))]
    if len(ortho) == 0:
        perp = np.cross(a1, [1.0, 0.0, 0.0] if abs(a1[0]) < 0.9 else [0.0, 1.0, 0.0])
        a2 = perp / np.linalg.norm(perp)
    else:
        a2 = normals[ortho[np.argmax([explained(normals[i]) for i in ortho])]]
        a2 = a2 - (a2 @ a1) * a1
        a2 /= np.linalg.norm(a2)
    a3 = np.cross(a1, a2)
    aligned = np.max(np.abs(normals @ np.stack([a1, a2, a3], axis=1)), axis=1) >= cos_tol
    return float(areas[aligned].sum() / areas.sum())


def shape_family(mesh: trimesh.Trimesh) -> Family:
    """``blocky`` / ``blob`` / ``mixed`` from ``axis_aligned_fraction``."""
    frac = axis_aligned_fraction(mesh)
    if frac >= BLOCKY_MIN_FRACTION:
        return "blocky"
    if frac < BLOB_MAX_FRACTION:
        return "blob"
    return "mixed"


def _urdf_mesh_info(urdf: Path) -> tuple[str, tuple[float, float, float], tuple[float, float, float, float]]:
    """(mesh file name, scale, rgba) of a random_urdfs URDF's visual mesh."""
    text = urdf.read_text()
    mesh = re.search(r'<mesh\s+filename="([^"]+)"\s+scale="([^"]+)"', text)
    if mesh is None:
        raise SkippedObject(f"{urdf}: no <mesh filename scale> element")
    scale = tuple(float(s) for s in mesh.group(2).split())
    color = re.search(r'<color\s+rgba="([^"]+)"', text)
    rgba = tuple(float(c) for c in color.group(1).split()) if color else DEFAULT_RGBA
    return mesh.group(1), scale, rgba  # type: ignore[return-value]


def random_urdf_source(index: int, data_path: Path | None = None) -> ObjectSource:
    """The ``random_urdfs/NNN`` object (family not yet known: filled in by ``classify``)."""
    folder = (data_path or pybullet_data_path()) / "random_urdfs" / f"{index:03d}"
    mesh_file, scale, rgba = _urdf_mesh_info(folder / f"{index:03d}.urdf")
    return ObjectSource(
        f"random_urdf_{index:03d}", "mixed", str(folder / mesh_file), scale, rgba, compound=True
    )


def named_source(named: NamedMesh, data_path: Path | None = None) -> ObjectSource:
    """A named pybullet_data mesh at its household size."""
    path = (data_path or pybullet_data_path()) / named.path
    if named.scale is not None:
        scale = named.scale
    else:
        raw = load_raw_mesh(path, (1.0, 1.0, 1.0))
        s = float(named.target_extent) / float(raw.extents.max())
        scale = (s, s, s)
    return ObjectSource(named.name, "named", str(path), scale, named.rgba)


MAX_OBJECT_EXTENT_M = 0.6
"""A graspable object longer than this (m) is taken for a mesh in other units (mm, cm) and skipped."""
UNIT_HINTS = ((0.001, "millimetres"), (0.01, "centimetres"))
"""Unit factors suggested for an over-long mesh, tried in this order (CAD files are mostly in mm)."""
MIN_HINT_EXTENT_M = 0.02
"""A unit is suggested only if it makes the object at least this long, m."""
MIN_OBJECT_EXTENT_M = 0.015
"""A mesh shorter than this (m) is skipped: no label grasp passes the evaluator's 10-point test (a 1 cm
cube gets 0 good grasps, a 1.5 cm cube 17 k at 64 points)."""
SMALL_UNIT_FACTORS = (10.0, 100.0, 1000.0)
"""Factors suggested for a tiny mesh (a metre mesh given --mesh-scale 0.001, ...)."""
TYPICAL_EXTENT_M = 0.08
"""Among the factors that make a tiny mesh object-sized, the hint takes the one closest to this."""
REPAIR_MAX_DEVIATION_M = 0.005
"""A repaired user mesh is kept when the file's surface lies within this distance of the repaired one
(m): a hull over a deep concavity moves it further and is refused. Patches over holes are reported,
not limited."""
MAX_USER_MESH_FACES = 1_000_000
"""A user / household mesh with more faces is skipped before any repair: cleaning an open mesh costs
~24 µs and ~2 KB per face (an open 327 k-face sphere: 7.8 s, 690 MB), so the limit bounds it to ~25 s
and ~2 GB; the YCB meshes have 15,728 faces (0.15 s). Measured in docs/synth.md."""
REPAIR_SAMPLES = 20_000
"""Seeded surface samples of the original and of the repaired mesh (``repair_deviation``)."""
FOLDER_MESH_PREFERENCE = ("textured", "visual", "model", "mesh")
"""In a folder per object, the mesh whose name starts with the first of these is the visual mesh;
files starting with ``collision`` are never used."""
HOUSEHOLD_SPLIT_FRACTIONS = (0.6, 0.2, 0.2)
"""Shares of seen / similar / novel objects of a household folder without split subfolders."""


def _folder_mesh(folder: Path) -> Path | None:
    """The visual mesh of a folder holding one object (e.g. YCB: ``textured_simple_reoriented.obj``)."""
    files = [
        f
        for f in sorted(folder.iterdir())
        if f.is_file()
        and f.suffix.lower() in USER_MESH_SUFFIXES
        and not f.name.lower().startswith("collision")
    ]
    for prefix in FOLDER_MESH_PREFERENCE:
        for f in files:
            if f.name.lower().startswith(prefix):
                return f
    return files[0] if files else None


def _mesh_source(f: Path, name: str, family: Family, scale: float) -> ObjectSource:
    from edgegrasp.synth.visual_mesh import MeshLook, inspect_mesh_file

    # a colour per file name, stable across machines and folders
    rgb = np.random.default_rng(zlib.crc32(f.name.encode())).uniform(*USER_COLOR_RANGE, 3)
    rgba = (*rgb.round(3).tolist(), 1.0)
    try:
        look = inspect_mesh_file(f)
    except Exception as exc:  # noqa: BLE001 - an unreadable file: no own colours (clean_mesh judges it)
        log.warning(
            "mesh colours: %s: cannot be read for its colours (%s: %s)", f.name, type(exc).__name__, exc
        )
        look = MeshLook(None, False, False)
    return ObjectSource(
        name, family, str(f), (scale, scale, scale), tuple(rgba), texture=look.texture, has_uv=look.has_uv
    )


def _meshes_in(folder: Path) -> list[tuple[str, Path]]:
    """(name, mesh file) of every mesh file in ``folder`` and of every object subfolder of it."""
    out = []
    for f in sorted(folder.iterdir()):
        if f.is_file() and f.suffix.lower() in USER_MESH_SUFFIXES:
            out.append((f.stem, f))
        elif f.is_dir() and f.name not in USER_SPLIT_FOLDERS:
            mesh = _folder_mesh(f)
            if mesh is not None:
                out.append((f.name, mesh))
    return out


def user_sources(
    mesh_dir: str | Path,
    scale: float,
    family: Family = "user",
    auto_split: bool = False,
    option: str = "--mesh-dir",
) -> dict[Split, list[ObjectSource]]:
    """User meshes by split.

    Layout: mesh files (OBJ + MTL + texture, PLY / GLB with vertex colours, STL) or one folder per
    object, either directly in ``mesh_dir`` or in ``mesh_dir/{seen,similar,novel}/``. Objects directly in
    ``mesh_dir`` are ``seen``, or with ``auto_split`` dealt into seen / similar / novel by
    ``HOUSEHOLD_SPLIT_FRACTIONS`` in an order fixed by their names (CRC-32), so adding an object never
    moves another one to a different split... unless it changes the counts.

    Args:
        mesh_dir: the folder.
        scale: factor from the files' units to metres (0.001 for millimetres).
        family: family recorded for these objects.
        auto_split: deal the top-level objects into the three splits.
        option: the command-line option named in error messages.
    """
    root = Path(mesh_dir)
    if not root.is_dir():
        raise InputError(f"{option} {root}: not a directory")
    out: dict[Split, list[ObjectSource]] = {s: [] for s in USER_SPLIT_FOLDERS}
    top = _meshes_in(root)
    if auto_split and top:
        order = sorted(top, key=lambda item: (zlib.crc32(item[0].encode()), item[0]))
        n = len(order)
        n_seen = max(1, int(round(n * HOUSEHOLD_SPLIT_FRACTIONS[0])))
        n_sim = int(round(n * HOUSEHOLD_SPLIT_FRACTIONS[1])) if n - n_seen > 1 else 0
        for k, (name, f) in enumerate(order):
            split: Split = "seen" if k < n_seen else "similar" if k < n_seen + n_sim else "novel"
            out[split].append(_mesh_source(f, name, family, scale))
    else:
        out["seen"] += [_mesh_source(f, name, family, scale) for name, f in top]
    for split in USER_SPLIT_FOLDERS:
        if (root / split).is_dir():
            out[split] += [_mesh_source(f, name, family, scale) for name, f in _meshes_in(root / split)]
    if not any(out.values()):
        raise InputError(f"{option} {root}: no {'/'.join(USER_MESH_SUFFIXES)} files or object folders found")
    for split in out:
        out[split].sort(key=lambda src: src.name)
    return out


@dataclass(frozen=True)
class LibraryEntry:
    """One object of a dataset: its id (``models/NNN``), split and source."""

    obj_id: int
    split: Split
    source: ObjectSource


@dataclass(frozen=True)
class LibraryRequest:
    """How many objects of each split to build.

    Attributes:
        num_seen: objects for train / test_seen scenes.
        num_similar: held-out instances of the same families for test_similar scenes.
        num_novel: named meshes for test_novel scenes (at most the usable named meshes).
        blob_fraction: share of ``blob`` shapes among seen and similar (the rest ``blocky``).
        mesh_dir: user meshes instead of the packaged ones.
        mesh_scale: unit factor of the user meshes.
        household_dir: a folder of household meshes (e.g. YCB objects, one folder each) added beside
            the packaged shapes, split-aware (``user_sources(..., auto_split=True)``), metres.
    """

    num_seen: int = 20
    num_similar: int = 0
    num_novel: int = 0
    blob_fraction: float = 0.5
    mesh_dir: str | None = None
    mesh_scale: float = 1.0
    household_dir: str | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.mesh_scale) and self.mesh_scale > 0):
            raise InputError(f"--mesh-scale must be a positive number, got {self.mesh_scale}")


@dataclass(frozen=True)
class MeshReport:
    """What became of one user / household mesh: ``used``, ``repaired`` or ``skipped``, and why."""

    name: str
    path: str
    split: Split
    status: Literal["used", "repaired", "skipped"]
    note: str = ""


class _Vetting:
    """Cleans candidate sources, keeping every rejection's reason (``skipped``) and, for user and
    household meshes, one ``MeshReport`` each."""

    def __init__(self, report: list[MeshReport] | None, physics_dir: Path | None = None) -> None:
        self.skipped: list[str] = []
        self.report = report if report is not None else []
        self.physics_dir = physics_dir

    def usable(self, src: ObjectSource, split: Split | None = None) -> ObjectSource | None:
        """``src`` (with its family when it was unknown), or None when it cannot be used."""
        try:
            obj = clean_mesh(src)
        except SkippedObject as exc:
            return self._skip(src, split, str(exc))
        except Exception as exc:  # noqa: BLE001 - a user file that breaks a mesh library: skipped
            if not repairable(src):
                raise
            return self._skip(src, split, f"{src.name} ({src.path}): {type(exc).__name__}: {exc}")
        if self.physics_dir is not None and repairable(src) and not src.compound:
            reason = physics_shape_problem(obj, self.physics_dir)
            if reason is not None:
                return self._skip(src, split, reason)
        if split is not None:
            status = "repaired" if obj.repair else "used"
            self.report.append(MeshReport(src.name, src.path, split, status, obj.repair or ""))
        if src.family in ("mixed",) and src.compound:
            return ObjectSource(src.name, shape_family(obj.mesh), src.path, src.scale, src.rgba, src.compound)
        return src

    def _skip(self, src: ObjectSource, split: Split | None, reason: str) -> None:
        """Record a rejection; returns None (nothing usable)."""
        self.skipped.append(reason)
        log.info("skipping object: %s", reason)
        if split is not None:
            self.report.append(MeshReport(src.name, src.path, split, "skipped", reason))
        return None


def physics_shape_problem(obj: CleanObject, physics_dir: str | Path) -> str | None:
    """Why physics cannot use a cleaned user mesh (V-HACD fails within its limits), None when it can.

    Decomposes the ``textured.obj`` the dataset will hold, in a bounded child process, into
    ``physics_dir`` by the file's hash (``synth.vhacd``): making the object later reuses it.
    """
    from edgegrasp.synth.vhacd import PhysicsShapeError, decomposition_for

    text = trimesh.exchange.obj.export_obj(obj.mesh, include_texture=False)  # as GraspNetWriter writes it
    try:
        decomposition_for(text.encode("utf-8"), physics_dir)
    except PhysicsShapeError as exc:
        thinnest = float(np.min(trimesh.bounds.oriented_bounds(obj.mesh)[1]))
        return f"{obj.source.name} ({obj.source.path}): {exc} ({thinnest * 1000:.2g} mm at its thinnest)"
    return None


def build_library(
    request: LibraryRequest,
    seed: int,
    report: list[MeshReport] | None = None,
    physics_dir: str | Path | None = None,
) -> tuple[list[LibraryEntry], list[str]]:
    """Choose and validate the objects of a dataset, deterministically for a seed.

    random_urdfs are visited in a seeded order and cleaned until each family has its share; the named
    meshes (or user meshes) are taken in order. Ids: seen first, then similar, then novel.

    Args:
        request: what to build.
        seed: master seed.
        report: when given, one ``MeshReport`` per user / household mesh is appended to it.
        physics_dir: when given, user / household meshes are also decomposed for physics there
            (bounded, ``physics_shape_problem``): one that V-HACD cannot do is skipped.
    Returns:
        (entries, skipped) where skipped lists one human-readable reason per rejected source.
    """
    vetting = _Vetting(report, None if physics_dir is None else Path(physics_dir))
    chosen: dict[Split, list[ObjectSource]] = {"seen": [], "similar": [], "novel": []}
    if request.mesh_dir is not None:
        _add_user_objects(chosen, vetting, user_sources(request.mesh_dir, request.mesh_scale))
    else:
        chosen["seen"], chosen["similar"] = _packaged_family_objects(request, seed, vetting)
        chosen["novel"] = _packaged_named_objects(request, vetting)
    if request.household_dir is not None:
        household = user_sources(
            request.household_dir, 1.0, "household", auto_split=True, option="--household-dir"
        )
        _add_user_objects(chosen, vetting, household)
    entries: list[LibraryEntry] = []
    for split in USER_SPLIT_FOLDERS:
        for src in chosen[split]:
            entries.append(LibraryEntry(len(entries), split, src))
    if not entries:
        reasons = "; ".join(vetting.skipped[:3]) + ("; ..." if len(vetting.skipped) > 3 else "")
        raise InputError(f"build_library: no usable objects ({reasons or 'none given'})")
    return entries, vetting.skipped


def _add_user_objects(
    chosen: dict[Split, list[ObjectSource]], vetting: _Vetting, sources: dict[Split, list[ObjectSource]]
) -> None:
    for split, split_sources in sources.items():
        for src in split_sources:
            ok = vetting.usable(src, split)
            if ok is not None:
                chosen[split].append(ok)


def _packaged_family_objects(
    request: LibraryRequest, seed: int, vetting: _Vetting
) -> tuple[list[ObjectSource], list[ObjectSource]]:
    """(seen, similar) random_urdfs: visited in a seeded order until each family has its share."""
    n_fam = request.num_seen + request.num_similar
    want_blob = int(round(n_fam * request.blob_fraction))
    want = {"blob": want_blob, "blocky": n_fam - want_blob}
    picked: dict[str, list[ObjectSource]] = {"blob": [], "blocky": []}
    data = pybullet_data_path()
    for index in np.random.default_rng(seed).permutation(NUM_RANDOM_URDFS):
        if all(len(picked[f]) >= want[f] for f in want):
            break
        try:
            src = vetting.usable(random_urdf_source(int(index), data))
        except SkippedObject as exc:
            vetting.skipped.append(str(exc))
            continue
        if src is not None and src.family in picked and len(picked[src.family]) < want[src.family]:
            picked[src.family].append(src)
    # interleave the families, then deal: the first num_seen are seen, the rest similar
    mixed = [s for pair in zip(picked["blocky"], picked["blob"]) for s in pair]
    mixed += picked["blocky"][len(picked["blob"]) :] + picked["blob"][len(picked["blocky"]) :]
    return mixed[: request.num_seen], mixed[request.num_seen : n_fam]


def _packaged_named_objects(request: LibraryRequest, vetting: _Vetting) -> list[ObjectSource]:
    """The first ``num_novel`` usable named meshes."""
    novel: list[ObjectSource] = []
    data = pybullet_data_path()
    for named in NAMED_MESHES:
        if len(novel) >= request.num_novel:
            break
        try:
            src = vetting.usable(named_source(named, data))
        except SkippedObject as exc:
            vetting.skipped.append(str(exc))
            continue
        if src is not None:
            novel.append(src)
    return novel
