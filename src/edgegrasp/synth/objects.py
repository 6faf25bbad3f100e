"""Object library for synthetic scenes: packaged and user meshes cleaned to one watertight outer surface.

Sources:
  * pybullet_data ``random_urdfs/NNN``: procedural shapes stored as V-HACD convex decompositions whose
    pieces touch along coincident internal faces. Each piece's hull is inflated by ``INFLATE_M`` and
    the hulls are unioned with manifold3d, which removes the internal faces (a plain union keeps them);
    physics keeps the original compound. Families by shape: ``blocky`` (mostly axis-aligned faces),
    ``blob`` (rounded), ``mixed``.
  * pybullet_data named meshes (duck, bunny, torus, ...), rescaled to household sizes: family ``named``.
  * a user folder of OBJ/PLY/STL meshes with a unit scale: family ``user``.

A mesh with NaN vertices, that is not watertight, or that stays in several bodies (floating parts) is
skipped with a logged reason. The model frame of every object has its origin at the centre of mass
(axes as in the source file), so poses are centre-of-mass poses.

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
USER_MESH_SUFFIXES = (".obj", ".ply", ".stl")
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
    """

    source: ObjectSource
    mesh: trimesh.Trimesh
    com: np.ndarray = field(repr=False)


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
    # geometry only: skip the materials, so a broken texture image cannot stop the load (and a large
    # one is not decoded every time an object is cleaned)
    loaded = trimesh.load(str(path), force="mesh", process=False, skip_materials=True)
    vertices = np.asarray(loaded.vertices, np.float64) * np.asarray(scale, np.float64)
    if not np.isfinite(vertices).all():
        raise SkippedObject(f"{path}: NaN or infinite vertices")
    if len(loaded.faces) == 0:
        raise SkippedObject(f"{path}: no faces")
    return trimesh.Trimesh(vertices, np.asarray(loaded.faces), process=merge)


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
        SkippedObject: NaN vertices, not watertight, several bodies (floating parts), or zero volume.
    """
    raw = load_raw_mesh(source.path, source.scale, merge=not source.compound)
    bodies = [trimesh.Trimesh(b.vertices, b.faces, process=True) for b in raw.split(only_watertight=False)]
    if len(bodies) == 1 and raw.is_watertight and not source.compound:
        mesh = raw
    else:
        open_bodies = [i for i, b in enumerate(bodies) if not b.is_watertight]
        if open_bodies:
            raise SkippedObject(
                f"{source.name} ({source.path}): {len(open_bodies)} of {len(bodies)} pieces are not "
                "watertight"
            )
        mesh = union_of_inflated_hulls(bodies) if source.compound or len(bodies) > 1 else raw
    if float(mesh.extents.max()) > MAX_OBJECT_EXTENT_M:
        hint = ""
        for factor, unit in UNIT_HINTS:  # the first unit that makes the mesh object-sized
            if MIN_HINT_EXTENT_M <= factor * float(mesh.extents.max()) <= MAX_OBJECT_EXTENT_M:
                hint = f" (a mesh in {unit}? use --mesh-scale {factor * source.scale[0]:g})"
                break
        raise SkippedObject(
            f"{source.name} ({source.path}): {float(mesh.extents.max()):.3g} m long at scale "
            f"{source.scale[0]:g}, more than the {MAX_OBJECT_EXTENT_M} m of a graspable object{hint}"
        )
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
    return CleanObject(source, mesh, com)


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
    order = np.argsort(-areas)[:AXIS_CANDIDATES]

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
    from edgegrasp.synth.visual_mesh import inspect_mesh_file

    # a colour per file name, stable across machines and folders
    rgb = np.random.default_rng(zlib.crc32(f.name.encode())).uniform(*USER_COLOR_RANGE, 3)
    rgba = (*rgb.round(3).tolist(), 1.0)
    look = inspect_mesh_file(f)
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
        raise InputError(
            f"--mesh-dir {root}: no {'/'.join(USER_MESH_SUFFIXES)} files or object folders found"
        )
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


def build_library(request: LibraryRequest, seed: int) -> tuple[list[LibraryEntry], list[str]]:
    """Choose and validate the objects of a dataset, deterministically for a seed.

    random_urdfs are visited in a seeded order and cleaned until each family has its share; the named
    meshes (or user meshes) are taken in order. Ids: seen first, then similar, then novel.

    Returns:
        (entries, skipped) where skipped lists one human-readable reason per rejected source.
    """
    skipped: list[str] = []

    def usable(src: ObjectSource) -> ObjectSource | None:
        try:
            obj = clean_mesh(src)
        except SkippedObject as exc:
            skipped.append(str(exc))
            log.info("skipping object: %s", exc)
            return None
        if src.family in ("mixed",) and src.compound:
            return ObjectSource(src.name, shape_family(obj.mesh), src.path, src.scale, src.rgba, src.compound)
        return src

    chosen: dict[Split, list[ObjectSource]] = {"seen": [], "similar": [], "novel": []}
    if request.mesh_dir is not None:
        for split, sources in user_sources(request.mesh_dir, request.mesh_scale).items():
            for src in sources:
                ok = usable(src)
                if ok is not None:
                    chosen[split].append(ok)
    else:
        n_fam = request.num_seen + request.num_similar
        want_blob = int(round(n_fam * request.blob_fraction))
        want = {"blob": want_blob, "blocky": n_fam - want_blob}
        picked: dict[str, list[ObjectSource]] = {"blob": [], "blocky": []}
        data = pybullet_data_path()
        for index in np.random.default_rng(seed).permutation(NUM_RANDOM_URDFS):
            if all(len(picked[f]) >= want[f] for f in want):
                break
            try:
                src = usable(random_urdf_source(int(index), data))
            except SkippedObject as exc:
                skipped.append(str(exc))
                continue
            if src is not None and src.family in picked and len(picked[src.family]) < want[src.family]:
                picked[src.family].append(src)
        # interleave the families, then deal: the first num_seen are seen, the rest similar
        mixed = [s for pair in zip(picked["blocky"], picked["blob"]) for s in pair]
        mixed += picked["blocky"][len(picked["blob"]) :] + picked["blob"][len(picked["blocky"]) :]
        chosen["seen"] = mixed[: request.num_seen]
        chosen["similar"] = mixed[request.num_seen : n_fam]
        for named in NAMED_MESHES:
            if len(chosen["novel"]) >= request.num_novel:
                break
            try:
                src = usable(named_source(named, data))
            except SkippedObject as exc:
                skipped.append(str(exc))
                continue
            if src is not None:
                chosen["novel"].append(src)
    if request.household_dir is not None:
        for split, sources in user_sources(
            request.household_dir, 1.0, "household", auto_split=True, option="--household-dir"
        ).items():
            for src in sources:
                ok = usable(src)
                if ok is not None:
                    chosen[split].append(ok)
    entries: list[LibraryEntry] = []
    for split in USER_SPLIT_FOLDERS:
        for src in chosen[split]:
            entries.append(LibraryEntry(len(entries), split, src))
    if not entries:
        raise InputError("build_library: no usable objects (see the logged reasons)")
    return entries, skipped
