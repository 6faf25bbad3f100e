"""Render meshes: the object as drawn, with UV coordinates, beside the merged mesh used for everything else.

A textured OBJ keeps its UV seams split (one vertex per UV), so physics, labels and ``nontextured.ply``
use the mesh merged by position (``synth.objects.clean_mesh``). The renderer instead gets
``.synth/visual/NNN.obj``: the same surface in the same model frame (scaled, centred at the centre of
mass), with UVs:

* the file's own UVs when it has them (OBJ ``vt``), so its texture image maps as its author meant;
* otherwise per-face box-projected UVs (each face takes the two coordinates across its dominant normal
  axis), which give procedural and label textures a sensible layout on boxes, cans and blobs;
* a PLY with vertex colours gets box UVs plus a baked colour atlas (one texel per face, the mean
  of its corners' colours), because pybullet's renderer draws textures, not vertex colours.

Textures are discovered from the OBJ's MTL (``map_Kd``) and, for GLB / glTF, from the base-colour
texture of the file's material (an image embedded in the file: ``ObjectSource.texture`` is then
``<file>#embedded`` and the image is written beside the render mesh as ``NNN_texture.png``). GLB / glTF
vertex colours are baked like a PLY's. Which image a render mesh is drawn with is one rule,
``render_texture``, used when the mesh is written and when a later scene reuses it. Anything
unreadable (a missing or corrupt image, a texture on a mesh without UVs) logs a named warning and
falls back to a synthetic texture or the object's colour; it never stops a run.
"""

from __future__ import annotations

import io
import logging
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from PIL import Image

from edgegrasp.utils.atomic import write_bytes_atomic, write_text_atomic

log = logging.getLogger(__name__)

ATLAS_MAX_PX = 2048
"""Largest side of a baked vertex-colour atlas, px (one texel per face; larger meshes share texels)."""
EMBEDDED_TEXTURE_SUFFIXES = (".glb", ".gltf")
"""Mesh files whose texture image lives inside the file (glTF's base-colour texture)."""
EMBEDDED_TEXTURE_TAG = "#embedded"
"""``ObjectSource.texture`` of a file with an embedded texture: ``<mesh file>#embedded``."""


@dataclass(frozen=True)
class MeshLook:
    """What a mesh file brings for rendering.

    Attributes:
        texture: path of its colour image, None when it has none (or it could not be used).
        has_uv: the file has UVs for every vertex.
        vertex_colors: the file has per-vertex colours (PLY).
        warnings: human-readable reasons why a texture was not used.
    """

    texture: str | None
    has_uv: bool
    vertex_colors: bool
    warnings: tuple[str, ...] = ()


def _mtl_texture(obj_path: Path) -> tuple[str | None, list[str]]:
    """The first ``map_Kd`` image named by the OBJ's MTL files, checked to exist and to be readable."""
    warnings: list[str] = []
    where = f"{obj_path.parent.name}/{obj_path.name}"
    text = obj_path.read_text(errors="replace")
    mtl_names = [n for line in re.findall(r"^mtllib\s+(.+?)\s*$", text, flags=re.M) for n in line.split()]
    for mtl_name in mtl_names:
        mtl = obj_path.parent / mtl_name
        if not mtl.is_file():
            warnings.append(f"{where}: material file {mtl_name} not found")
            continue
        # map_Kd [-option value...] file: options take one to three numbers, the file name comes last
        for line in re.findall(r"^\s*map_Kd\s+(.+?)\s*$", mtl.read_text(errors="replace"), re.M):
            tex_name = line.split()[-1]
            tex = mtl.parent / tex_name
            if not tex.is_file():
                warnings.append(f"{where}: texture {tex_name} named by {mtl_name} not found")
                continue
            try:
                with Image.open(tex) as im:
                    im.load()  # decode the pixels: verify() passes broken pixel data with valid CRCs
            except Exception as exc:  # noqa: BLE001 - any decoder failure means "unusable texture"
                warnings.append(f"{where}: texture {tex_name} cannot be read ({type(exc).__name__}: {exc})")
                continue
            return str(tex), warnings
    return None, warnings


def inspect_mesh_file(path: str | Path) -> MeshLook:
    """Texture, UVs and vertex colours of a mesh file, with warnings for what cannot be used."""
    path = Path(path)
    warnings: list[str] = []
    texture = None
    if path.suffix.lower() == ".obj":
        texture, warnings = _mtl_texture(path)
        has_uv = re.search(r"^vt\s", path.read_text(errors="replace"), flags=re.M) is not None
        vertex_colors = False
    else:
        try:
            loaded = trimesh.load(str(path), force="mesh", process=False)
        except Exception as exc:  # noqa: BLE001
            return MeshLook(None, False, False, (f"{path.name}: cannot be read for its colours ({exc})",))
        visual = loaded.visual
        has_uv = getattr(visual, "uv", None) is not None and len(visual.uv) == len(loaded.vertices)
        vertex_colors = visual.kind == "vertex"
        if path.suffix.lower() in EMBEDDED_TEXTURE_SUFFIXES:
            texture, warnings = _embedded_texture(path, visual)
        elif visual.kind == "texture" and getattr(visual.material, "image", None) is None:
            warnings.append(f"{path.name}: textured material without an image")
    if texture is not None and not has_uv:
        warnings.append(f"{path.name}: has a texture image but no UV coordinates; texture not used")
        texture = None
    for w in warnings:
        log.warning("mesh colours: %s", w)
    return MeshLook(texture, has_uv, vertex_colors, tuple(warnings))


def _material_image(visual) -> Image.Image | None:
    """The colour image of a loaded mesh's material: glTF's base-colour texture, or a simple material's."""
    material = getattr(visual, "material", None)
    image = getattr(material, "baseColorTexture", None)
    if image is None:
        image = getattr(material, "image", None)
    return image if isinstance(image, Image.Image) else None


def _embedded_texture(path: Path, visual) -> tuple[str | None, list[str]]:
    """``(<file>#embedded, [])`` when a GLB / glTF carries a readable colour image, else (None, warnings)."""
    if visual.kind != "texture":
        return None, []
    image = _material_image(visual)
    if image is None:
        return None, [f"{path.name}: textured material without an image"]
    try:
        image.load()
    except Exception as exc:  # noqa: BLE001 - any decoder failure means "unusable texture"
        return None, [f"{path.name}: embedded texture cannot be read ({type(exc).__name__}: {exc})"]
    return f"{path}{EMBEDDED_TEXTURE_TAG}", []


def box_projected_uv(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 3, 2) per-corner UVs in [0, 1]: each face projected along its dominant normal axis.

    Args:
        vertices: (V, 3) m, model frame (centred).
        faces: (F, 3) int.
    """
    tri = vertices[faces]  # (F, 3, 3)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    axis = np.argmax(np.abs(normal), axis=1)
    others = np.array([[1, 2], [0, 2], [0, 1]])[axis]  # (F, 2)
    uv = np.take_along_axis(tri, others[:, None, :].repeat(3, 1), axis=2)  # (F, 3, 2)
    half = max(float(np.abs(vertices).max()), 1e-6)
    return np.clip(uv / (2 * half) + 0.5, 0.0, 1.0)


def box_face_uv_mesh(half_extents, texture_side: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A box centred at the origin with per-face UVs at one metric scale (for textured fixtures).

    Each face maps to a window of the texture ``texture_side`` metres across, centred on the
    texture: u, v = 0.5 + (the face's two in-plane coordinates) / ``texture_side``, so a texture
    keeps its aspect and size on every face (holes stay round on a long plate). Needs
    ``texture_side`` ≥ the box's longest side for UVs inside [0, 1].

    Args:
        half_extents: (3,) half sides, m.
        texture_side: metres spanned by the texture's side.
    Returns:
        vertices (8, 3) m, faces (12, 3) int (outward winding), corner UVs (12, 3, 2).
    """
    half = np.asarray(half_extents, np.float64)
    if texture_side < 2 * half.max() - 1e-9:
        raise ValueError(
            f"texture_side {texture_side} m is shorter than the box's longest side {2 * half.max()} m"
        )
    box = trimesh.creation.box(extents=2 * half)
    vertices, faces = np.asarray(box.vertices, np.float64), np.asarray(box.faces)
    tri = vertices[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    others = np.array([[1, 2], [0, 2], [0, 1]])[np.argmax(np.abs(normal), axis=1)]
    coords = np.take_along_axis(tri, others[:, None, :].repeat(3, 1), axis=2)  # (F, 3, 2)
    return vertices, faces, np.clip(0.5 + coords / texture_side, 0.0, 1.0)


def write_box_obj(path: str | Path, half_extents, texture_side: float) -> Path:
    """Write ``box_face_uv_mesh`` as an OBJ (m, box frame) to ``path``; returns the path."""
    vertices, faces, corner_uv = box_face_uv_mesh(half_extents, texture_side)
    path = Path(path)
    path.write_text(_obj_text(vertices, faces, corner_uv))
    return path


def _obj_text(vertices: np.ndarray, faces: np.ndarray, corner_uv: np.ndarray) -> str:
    """OBJ with one ``vt`` per face corner (positions shared)."""
    lines = ["# edgegrasp render mesh: metres, model frame"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"vt {u:.6f} {v:.6f}" for u, v in corner_uv.reshape(-1, 2)]
    f1 = faces + 1
    t = np.arange(1, 3 * len(faces) + 1).reshape(-1, 3)
    lines += [f"f {a}/{ta} {b}/{tb} {c}/{tc}" for (a, b, c), (ta, tb, tc) in zip(f1, t)]
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class RenderMesh:
    """Files of one object's render mesh: the OBJ (with UVs) and its own texture image, if any."""

    obj: str
    texture: str | None


def atlas_path(out_obj: str | Path) -> Path:
    """The baked vertex-colour atlas of the render mesh ``out_obj`` (``NNN_atlas.png``)."""
    out_obj = Path(out_obj)
    return out_obj.with_name(out_obj.stem + "_atlas.png")


def embedded_texture_path(out_obj: str | Path) -> Path:
    """Where the image embedded in a GLB / glTF is written beside its render mesh (``NNN_texture.png``)."""
    out_obj = Path(out_obj)
    return out_obj.with_name(out_obj.stem + "_texture.png")


def uses_file_uvs(src) -> bool:
    """The render mesh keeps the file's own vertices and UVs (else: the cleaned mesh, box-projected UVs)."""
    return bool(src.has_uv) and not src.compound


def render_texture(src, out_obj: str | Path) -> str | None:
    """The image the render mesh ``out_obj`` of ``src`` (an ``ObjectSource``) is drawn with: the one rule.

    A baked vertex-colour atlas beside it; else, when the file's UVs are kept, the source's own image
    (a GLB / glTF's embedded image as written beside the mesh); else None (the object's colour or a
    synthetic texture).
    """
    atlas = atlas_path(out_obj)
    if atlas.is_file():
        return str(atlas)
    if src.texture is None or not uses_file_uvs(src):
        return None
    if src.texture.endswith(EMBEDDED_TEXTURE_TAG):
        embedded = embedded_texture_path(out_obj)
        return str(embedded) if embedded.is_file() else None
    return src.texture


def write_render_mesh(clean, out_obj: str | Path) -> RenderMesh:
    """Write the render mesh of a cleaned object (``synth.objects.CleanObject``) to ``out_obj``.

    Returns the files; the texture (``render_texture``) is the source's image, a baked atlas for
    vertex colours, or None.
    """
    src = clean.source
    out_obj = Path(out_obj)
    out_obj.parent.mkdir(parents=True, exist_ok=True)
    look = inspect_mesh_file(src.path) if Path(src.path).is_file() else MeshLook(None, False, False)
    offset = -np.asarray(clean.com, np.float64)
    if uses_file_uvs(src):
        vertices, faces, corner_uv = _file_uv_mesh(src, offset, out_obj)
    else:
        vertices = np.asarray(clean.mesh.vertices, np.float64)
        faces = np.asarray(clean.mesh.faces)
        corner_uv = box_projected_uv(vertices, faces)
        if look.vertex_colors and not src.compound:
            corner_uv, vertices, faces = _bake_vertex_colors(src, offset, out_obj)
    write_text_atomic(out_obj, _obj_text(vertices, faces, corner_uv))
    return RenderMesh(str(out_obj), render_texture(src, out_obj))


def _file_uv_mesh(src, offset: np.ndarray, out_obj: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices, faces, corner UVs) of the file itself, in the model frame; a GLB / glTF's embedded
    image is written beside ``out_obj``. Box-projected UVs where the loaded file has none per vertex."""
    embedded = src.texture is not None and src.texture.endswith(EMBEDDED_TEXTURE_TAG)
    # geometry and UVs only: loading an OBJ's material would decode (and crash on) a broken texture
    # image; a GLB keeps its UVs only with its materials (its image is embedded and was read already)
    raw = trimesh.load(str(src.path), force="mesh", process=False, skip_materials=not embedded)
    vertices = np.asarray(raw.vertices, np.float64) * np.asarray(src.scale) + offset
    faces = np.asarray(raw.faces)
    uv = np.asarray(raw.visual.uv, np.float64) if getattr(raw.visual, "uv", None) is not None else None
    if uv is None or len(uv) != len(vertices):
        uv = None
    if embedded and uv is not None:
        image = _material_image(raw.visual)
        if image is not None:
            buf = io.BytesIO()
            image.convert("RGB").save(buf, format="PNG")
            write_bytes_atomic(embedded_texture_path(out_obj), buf.getvalue())
    corner_uv = uv[faces] if uv is not None else box_projected_uv(vertices, faces)
    return vertices, faces, corner_uv


def _bake_vertex_colors(src, offset: np.ndarray, out_obj: Path):
    """(corner UVs, vertices, faces) of a vertex-coloured file, its atlas written to ``atlas_path``:
    one texel per face."""
    raw = trimesh.load(str(src.path), force="mesh", process=False)
    vertices = np.asarray(raw.vertices, np.float64) * np.asarray(src.scale) + offset
    faces = np.asarray(raw.faces)
    colors = np.asarray(raw.visual.vertex_colors, np.float64)[:, :3]
    face_rgb = colors[faces].mean(axis=1)  # (F, 3) 0-255
    side = int(min(ATLAS_MAX_PX, np.ceil(np.sqrt(len(faces)))))
    texel = np.arange(len(faces)) % (side * side)
    atlas = np.zeros((side * side, 3))
    counts = np.bincount(texel, minlength=side * side)[:, None]
    np.add.at(atlas, texel, face_rgb)
    atlas = (atlas / np.maximum(counts, 1)).reshape(side, side, 3)
    row, col = texel // side, texel % side
    uv = np.stack([(col + 0.5) / side, 1.0 - (row + 0.5) / side], axis=1)  # OBJ v points up
    buf = io.BytesIO()
    Image.fromarray(np.clip(atlas, 0, 255).astype(np.uint8)).save(buf, format="PNG")
    write_bytes_atomic(atlas_path(out_obj), buf.getvalue())
    return np.repeat(uv[:, None, :], 3, axis=1), vertices, faces
