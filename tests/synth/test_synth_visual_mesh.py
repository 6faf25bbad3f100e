"""Render meshes (``synth.visual_mesh``) and the household / user-folder parts of ``synth.objects``:
UV layouts, texture discovery with named warnings, the vertex-colour atlas, millimetre detection,
per-object folders, the automatic household split and the YCB folder of ``/work/shared/data``."""

from __future__ import annotations

import struct
import time
import zlib
from pathlib import Path

import numpy as np
import pytest
import trimesh
from PIL import Image

from edgegrasp.synth.objects import (
    HOUSEHOLD_SPLIT_FRACTIONS,
    MAX_OBJECT_EXTENT_M,
    LibraryRequest,
    ObjectSource,
    SkippedObject,
    build_library,
    clean_mesh,
    user_sources,
)
from edgegrasp.synth.pipeline import write_or_reuse_render_mesh
from edgegrasp.synth.visual_mesh import (
    EMBEDDED_TEXTURE_TAG,
    box_projected_uv,
    inspect_mesh_file,
    render_texture,
    write_render_mesh,
)

YCB_DIR = Path("/work/shared/data/ycb_objects")
YCB_OBJECTS = 10
YCB_TEXTURED = {"YcbBanana", "YcbScissors"}
"""The YCB objects of the shared folder whose ``texture_map.png`` is present (the others' MTLs name a
missing image)."""


# ---------------------------------------------------------------------------------------------- helpers
def _write_cube_obj(
    path: Path, half: float = 0.02, uv: bool = True, mtl: str | None = None, offset=(0.0, 0.0, 0.0)
) -> trimesh.Trimesh:
    """A closed cube OBJ (8 shared vertices), optionally with one ``vt`` per vertex and an ``mtllib``."""
    box = trimesh.creation.box(extents=(2 * half,) * 3)
    vertices = box.vertices + np.asarray(offset)
    lines = [f"mtllib {mtl}"] if mtl else []
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    vts = np.random.default_rng(0).uniform(0.0, 1.0, (len(vertices), 2))
    if uv:
        lines += [f"vt {u:.6f} {v:.6f}" for u, v in vts]
    if mtl:
        lines.append("usemtl mat0")
    for f in box.faces + 1:
        lines.append("f " + " ".join(f"{i}/{i}" if uv else str(i) for i in f))
    path.write_text("\n".join(lines) + "\n")
    return trimesh.Trimesh(vertices, box.faces, process=False)


def _write_mtl(folder: Path, texture: str, name: str = "m.mtl") -> str:
    (folder / name).write_text(f"newmtl mat0\nKd 1 1 1\nmap_Kd {texture}\n")
    return name


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return (
        struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    )


def _read_obj(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(vertices (V, 3), vts (T, 2), face vertex indices (F, 3), face vt indices (F, 3)), 0-based."""
    v, vt, fv, ft = [], [], [], []
    for line in Path(path).read_text().splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            v.append([float(x) for x in parts[1:4]])
        elif parts[0] == "vt":
            vt.append([float(x) for x in parts[1:3]])
        elif parts[0] == "f":
            corners = [p.split("/") for p in parts[1:]]
            fv.append([int(c[0]) - 1 for c in corners])
            ft.append([int(c[1]) - 1 for c in corners])
    return np.array(v), np.array(vt), np.array(fv), np.array(ft)


# ----------------------------------------------------------------------------------------- box UVs
def test_box_projected_uv_of_a_cube_spans_each_faces_other_two_coordinates():
    half = 0.03
    cube = trimesh.creation.box(extents=(2 * half,) * 3)
    uv = box_projected_uv(cube.vertices, cube.faces)
    assert uv.shape == (len(cube.faces), 3, 2)
    tri = cube.vertices[cube.faces]
    for f, normal in enumerate(cube.face_normals):
        axis = int(np.argmax(np.abs(normal)))
        others = [a for a in range(3) if a != axis]
        # hand-computed: u, v = the two other coordinates mapped from [-half, half] to [0, 1]
        np.testing.assert_allclose(uv[f], tri[f][:, others] / (2 * half) + 0.5, atol=1e-12)
        assert set(np.round(uv[f].ravel(), 12)) <= {0.0, 1.0}
    # every face's two triangles together cover the full unit square
    for axis in range(3):
        for sign in (-1, 1):
            faces = np.nonzero(np.isclose(cube.face_normals[:, axis], sign))[0]
            assert len(faces) == 2
            corners = {tuple(c) for c in np.round(uv[faces].reshape(-1, 2), 12)}
            assert corners == {(0.0, 0.0), (0.0, 1.0), (1.0, 0.0), (1.0, 1.0)}


def test_box_projected_uv_of_a_box_and_a_blob_stays_in_the_unit_square():
    box = trimesh.creation.box(extents=(0.02, 0.04, 0.06))  # half = largest |coordinate| = 0.03
    uv = box_projected_uv(box.vertices, box.faces)
    top = np.nonzero(box.face_normals[:, 2] > 0.5)[0]
    # the +z face projects (x, y): x in ±0.01 -> u in [1/3, 2/3], y in ±0.02 -> v in [1/6, 5/6]
    np.testing.assert_allclose(np.sort(np.unique(uv[top][..., 0].round(9))), [1 / 3, 2 / 3], atol=1e-9)
    np.testing.assert_allclose(np.sort(np.unique(uv[top][..., 1].round(9))), [1 / 6, 5 / 6], atol=1e-9)
    blob = trimesh.creation.icosphere(3, 0.05)
    blob.vertices *= [1.0, 0.6, 0.3]
    uv = box_projected_uv(blob.vertices, blob.faces)
    assert uv.min() >= 0.0 and uv.max() <= 1.0 and np.ptp(uv) > 0.9


# ------------------------------------------------------------------------------- texture discovery
def test_missing_texture_named_by_the_mtl_warns_with_the_file_name(tmp_path, caplog):
    obj = tmp_path / "cup.obj"
    _write_cube_obj(obj, mtl=_write_mtl(tmp_path, "missing_cup.png"))
    with caplog.at_level("WARNING", logger="edgegrasp.synth.visual_mesh"):
        look = inspect_mesh_file(obj)
    assert look.texture is None and look.has_uv and not look.vertex_colors
    assert len(look.warnings) == 1 and "missing_cup.png" in look.warnings[0] and "cup.obj" in look.warnings[0]
    assert "not found" in look.warnings[0]
    assert any("missing_cup.png" in r.getMessage() for r in caplog.records)


def test_missing_mtl_file_warns(tmp_path):
    obj = tmp_path / "cup.obj"
    _write_cube_obj(obj, mtl="nowhere.mtl")
    look = inspect_mesh_file(obj)
    assert look.texture is None and any("nowhere.mtl" in w for w in look.warnings)


@pytest.mark.parametrize("corruption", ["garbage", "truncated", "bad_pixel_data"])
def test_unreadable_png_texture_warns_and_is_not_used(tmp_path, corruption):
    tex = tmp_path / "tex.png"
    if corruption == "garbage":
        tex.write_bytes(b"\x89PNG\r\n\x1a\n" + b"this is not a png" * 10)
    elif corruption == "truncated":
        full = tmp_path / "full.png"
        Image.fromarray(np.random.default_rng(0).integers(0, 255, (64, 64, 3), dtype=np.uint8)).save(full)
        data = full.read_bytes()
        tex.write_bytes(data[: len(data) // 2])
    else:  # well-formed chunks with valid CRCs around pixel data that does not decompress
        tex.write_bytes(
            b"\x89PNG\r\n\x1a\n"
            + _png_chunk(b"IHDR", struct.pack(">IIBBBBB", 8, 8, 8, 2, 0, 0, 0))
            + _png_chunk(b"IDAT", b"not zlib data " * 4)
            + _png_chunk(b"IEND", b"")
        )
    obj = tmp_path / "box.obj"
    _write_cube_obj(obj, mtl=_write_mtl(tmp_path, "tex.png"))
    look = inspect_mesh_file(obj)  # no exception
    assert look.texture is None, f"{corruption} PNG accepted as a texture"
    assert len(look.warnings) == 1 and "tex.png" in look.warnings[0] and "cannot be read" in look.warnings[0]
    # the object is still usable: cleaned, and its render mesh falls back to no own texture
    src = ObjectSource("box", "user", str(obj), (1.0, 1.0, 1.0), texture=look.texture, has_uv=look.has_uv)
    rm = write_render_mesh(clean_mesh(src), tmp_path / "out" / "000.obj")
    assert rm.texture is None and Path(rm.obj).is_file()


def test_texture_without_uvs_warns_no_uv(tmp_path):
    Image.fromarray(np.full((8, 8, 3), 200, np.uint8)).save(tmp_path / "tex.png")
    obj = tmp_path / "box.obj"
    _write_cube_obj(obj, uv=False, mtl=_write_mtl(tmp_path, "tex.png"))
    look = inspect_mesh_file(obj)
    assert look.texture is None and not look.has_uv
    assert len(look.warnings) == 1 and "no UV" in look.warnings[0] and "box.obj" in look.warnings[0]


def test_good_texture_with_uvs_is_found_and_its_uvs_kept_in_the_render_mesh(tmp_path):
    Image.fromarray(np.full((8, 8, 3), 200, np.uint8)).save(tmp_path / "tex.png")
    obj = tmp_path / "box.obj"
    raw = _write_cube_obj(obj, half=0.02, mtl=_write_mtl(tmp_path, "tex.png"), offset=(0.1, 0.0, 0.0))
    look = inspect_mesh_file(obj)
    assert look.texture == str(tmp_path / "tex.png") and look.has_uv and look.warnings == ()
    scale = 0.5
    src = ObjectSource("box", "user", str(obj), (scale,) * 3, texture=look.texture, has_uv=True)
    clean = clean_mesh(src)
    np.testing.assert_allclose(clean.com, [0.05, 0.0, 0.0], atol=1e-9)  # (0.1, 0, 0) × 0.5
    rm = write_render_mesh(clean, tmp_path / "out" / "000.obj")
    assert rm.texture == look.texture
    v, vt, fv, ft = _read_obj(Path(rm.obj))
    # same surface, same model frame: scaled, centred at the centre of mass
    np.testing.assert_allclose(v, raw.vertices * scale - clean.com, atol=1e-6)
    np.testing.assert_allclose(np.abs(v).max(axis=0), [0.01, 0.01, 0.01], atol=1e-6)
    # the file's own UVs, corner by corner
    _, src_vt, src_fv, src_ft = _read_obj(obj)
    np.testing.assert_array_equal(fv, src_fv)
    np.testing.assert_allclose(vt[ft], src_vt[src_ft], atol=1e-6)


# --------------------------------------------------------------------------- vertex-colour atlas
RED, BLUE = (255, 0, 0), (0, 0, 255)


def _two_colour_box_ply(path: Path, offset=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A box with unshared vertices: faces facing +x red, the rest blue. Returns (F, 3) face colours."""
    box = trimesh.creation.box(extents=(0.04, 0.06, 0.08))
    tri = box.vertices[box.faces].reshape(-1, 3) + np.asarray(offset)
    faces = np.arange(len(tri)).reshape(-1, 3)
    red = box.face_normals[:, 0] > 0.5
    face_rgb = np.where(red[:, None], RED, BLUE).astype(np.uint8)
    vertex_rgba = np.concatenate([np.repeat(face_rgb, 3, axis=0), np.full((len(tri), 1), 255, np.uint8)], 1)
    trimesh.Trimesh(tri, faces, vertex_colors=vertex_rgba, process=False).export(path)
    return face_rgb


def test_vertex_coloured_ply_gets_an_atlas_holding_its_face_colours(tmp_path):
    ply = tmp_path / "two.ply"
    face_rgb = _two_colour_box_ply(ply, offset=(0.0, 0.05, 0.0))
    look = inspect_mesh_file(ply)
    assert look.vertex_colors and look.texture is None and look.warnings == ()
    clean = clean_mesh(ObjectSource("two", "user", str(ply), (1.0, 1.0, 1.0)))
    np.testing.assert_allclose(clean.com, [0.0, 0.05, 0.0], atol=1e-9)
    rm = write_render_mesh(clean, tmp_path / "visual" / "003.obj")
    assert rm.texture is not None and Path(rm.texture).name == "003_atlas.png"
    atlas = np.asarray(Image.open(rm.texture).convert("RGB"))
    side = atlas.shape[0]
    assert atlas.shape == (side, side, 3) and side == int(np.ceil(np.sqrt(len(face_rgb))))  # 12 faces -> 4
    v, vt, fv, ft = _read_obj(Path(rm.obj))
    assert len(fv) == len(face_rgb)
    np.testing.assert_allclose(np.abs(v).max(axis=0), [0.02, 0.03, 0.04], atol=1e-6)  # centred
    for f, rgb in enumerate(face_rgb):
        corner_uv = vt[ft[f]]
        np.testing.assert_allclose(corner_uv, corner_uv[:1].repeat(3, 0))  # one texel per face
        u, w = corner_uv[0]
        col, row = int(np.floor(u * side)), int(np.floor((1.0 - w) * side))  # OBJ v points up
        np.testing.assert_array_equal(atlas[row, col], rgb, err_msg=f"face {f}")
    # the atlas holds both colours, and only them (plus the unused black texels)
    used = {tuple(c) for c in atlas.reshape(-1, 3)}
    assert {RED, BLUE} <= used <= {RED, BLUE, (0, 0, 0)}


def test_atlas_colours_come_out_of_pybullets_renderer_on_the_right_faces(tmp_path):
    """End to end through TinyRenderer: the +x side looks red, the -x side blue (UV convention)."""
    import pybullet

    ply = tmp_path / "two.ply"
    _two_colour_box_ply(ply)
    rm = write_render_mesh(
        clean_mesh(ObjectSource("two", "user", str(ply), (1.0, 1.0, 1.0))), tmp_path / "v.obj"
    )
    client = pybullet.connect(pybullet.DIRECT)
    try:
        vis = pybullet.createVisualShape(pybullet.GEOM_MESH, fileName=rm.obj, physicsClientId=client)
        body = pybullet.createMultiBody(baseMass=0, baseVisualShapeIndex=vis, physicsClientId=client)
        tex = pybullet.loadTexture(rm.texture, physicsClientId=client)
        pybullet.changeVisualShape(
            body, -1, textureUniqueId=tex, rgbaColor=[1, 1, 1, 1], physicsClientId=client
        )
        proj = pybullet.computeProjectionMatrixFOV(40, 1.0, 0.05, 4.0)
        for eye, want in (((0.3, 0.0, 0.0), 0), ((-0.3, 0.0, 0.0), 2)):
            view = pybullet.computeViewMatrix(eye, (0, 0, 0), (0, 0, 1))
            _, _, rgba, _, seg = pybullet.getCameraImage(
                48,
                48,
                view,
                proj,
                renderer=pybullet.ER_TINY_RENDERER,
                lightDirection=list(eye),
                physicsClientId=client,
            )
            rgb = np.asarray(rgba, np.uint8).reshape(48, 48, 4)[..., :3].astype(int)
            pix = rgb[np.asarray(seg).reshape(48, 48) == body]
            assert len(pix) > 100
            other = 2 - want
            assert np.median(pix[:, want]) > 100 and np.median(pix[:, other]) < 30, (
                f"eye {eye}: {pix.mean(0)}"
            )
    finally:
        pybullet.disconnect(client)


# ---------------------------------------------------------------------------------- objects: units
def test_a_millimetre_mesh_is_skipped_with_a_mesh_scale_hint(tmp_path):
    trimesh.creation.box((40.0, 60.0, 80.0)).export(tmp_path / "brick.stl")  # 8 cm box, in millimetres
    src = ObjectSource("brick", "user", str(tmp_path / "brick.stl"), (1.0, 1.0, 1.0))
    with pytest.raises(SkippedObject, match=r"--mesh-scale 0\.001") as exc:
        clean_mesh(src)
    assert "brick" in str(exc.value) and "80 m" in str(exc.value)
    # at the right scale it is an ordinary 8 cm object
    ok = clean_mesh(ObjectSource("brick", "user", str(tmp_path / "brick.stl"), (0.001,) * 3))
    np.testing.assert_allclose(np.sort(ok.mesh.extents), [0.04, 0.06, 0.08], atol=1e-9)
    # through the library: skipped with the hint, nothing usable left
    trimesh.creation.box((0.05, 0.05, 0.05)).export(tmp_path / "cube_m.stl")  # already metres
    entries, skipped = build_library(LibraryRequest(mesh_dir=str(tmp_path), mesh_scale=1.0), seed=0)
    assert [e.source.name for e in entries] == ["cube_m"]
    assert len(skipped) == 1 and "brick" in skipped[0] and "--mesh-scale 0.001" in skipped[0]


def test_an_object_just_under_the_extent_limit_is_kept(tmp_path):
    trimesh.creation.box((0.1, 0.1, MAX_OBJECT_EXTENT_M * 0.99)).export(tmp_path / "pole.stl")
    clean = clean_mesh(ObjectSource("pole", "user", str(tmp_path / "pole.stl"), (1.0, 1.0, 1.0)))
    assert clean.mesh.extents.max() == pytest.approx(MAX_OBJECT_EXTENT_M * 0.99)


# --------------------------------------------------------------------- objects: per-object folders
def _object_folder(root: Path, name: str, files: dict[str, float]) -> None:
    """A folder holding one object: file name -> cube side, m (different sides tell the files apart)."""
    folder = root / name
    folder.mkdir(parents=True)
    for fname, side in files.items():
        trimesh.creation.box((side, side, side)).export(folder / fname)


def test_user_sources_picks_the_visual_mesh_of_each_object_folder(tmp_path):
    _object_folder(
        tmp_path, "mug", {"collision_vhacd.obj": 0.03, "textured_simple.obj": 0.05, "aaa.obj": 0.04}
    )
    _object_folder(tmp_path, "can", {"collision.obj": 0.03, "model.ply": 0.06})
    _object_folder(tmp_path, "only_collision", {"collision_vhacd.obj": 0.03})
    _object_folder(tmp_path, "plain", {"zzz.stl": 0.07, "bbb.stl": 0.045})
    trimesh.creation.box((0.02, 0.02, 0.02)).export(tmp_path / "loose.stl")
    (tmp_path / "notes.txt").write_text("not a mesh")
    out = user_sources(tmp_path, 1.0)
    assert out["similar"] == [] and out["novel"] == []
    by_name = {s.name: Path(s.path) for s in out["seen"]}
    # a folder with only collision meshes is no object
    assert set(by_name) == {"mug", "can", "plain", "loose"}
    assert by_name["mug"].name == "textured_simple.obj"
    assert by_name["can"].name == "model.ply"
    assert by_name["plain"].name == "bbb.stl"  # no preferred prefix: the first file by name
    assert all(s.family == "user" and s.scale == (1.0, 1.0, 1.0) for s in out["seen"])
    # the chosen files are the ones built
    side = {s.name: clean_mesh(s).mesh.extents.max() for s in out["seen"]}
    assert side == pytest.approx({"mug": 0.05, "can": 0.06, "plain": 0.045, "loose": 0.02})


def test_user_sources_split_folders_hold_object_folders_too(tmp_path):
    _object_folder(tmp_path / "novel", "drill", {"collision.obj": 0.03, "textured.obj": 0.05})
    _object_folder(tmp_path, "mug", {"textured.obj": 0.05})
    out = user_sources(tmp_path, 1.0)
    assert [s.name for s in out["seen"]] == ["mug"]
    assert [(s.name, Path(s.path).name) for s in out["novel"]] == [("drill", "textured.obj")]


def _names(out: dict) -> dict[str, list[str]]:
    return {split: [s.name for s in sources] for split, sources in out.items()}


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 10, 17])
def test_auto_split_puts_every_object_in_exactly_one_split_deterministically(tmp_path, n):
    names = [f"obj{k:02d}" for k in range(n)]
    for name in names:
        trimesh.creation.box((0.03, 0.03, 0.03)).export(tmp_path / f"{name}.stl")
    out = user_sources(tmp_path, 1.0, "household", auto_split=True)
    got = [s.name for split in ("seen", "similar", "novel") for s in out[split]]
    assert sorted(got) == names  # each exactly once
    assert all(s.family == "household" for split in out.values() for s in split)
    assert _names(user_sources(tmp_path, 1.0, "household", auto_split=True)) == _names(out)
    n_seen = max(1, round(n * HOUSEHOLD_SPLIT_FRACTIONS[0]))
    assert len(out["seen"]) == n_seen
    if n >= 5:
        assert len(out["similar"]) >= 1 and len(out["novel"]) >= 1
    # without auto_split every top-level object is seen
    assert len(user_sources(tmp_path, 1.0)["seen"]) == n


def test_auto_split_does_not_depend_on_the_folder_path(tmp_path):
    for root in (tmp_path / "a", tmp_path / "b" / "deeper"):
        root.mkdir(parents=True)
        for k in range(6):
            trimesh.creation.box((0.03, 0.03, 0.03)).export(root / f"thing{k}.stl")
    a = user_sources(tmp_path / "a", 1.0, auto_split=True)
    b = user_sources(tmp_path / "b" / "deeper", 1.0, auto_split=True)
    assert _names(a) == _names(b)


def test_household_folder_is_added_beside_the_packaged_objects_split_aware(tmp_path):
    sizes = {"apple": 0.07, "book": 0.2, "cup": 0.09, "dice": 0.02, "egg": 0.05}
    for name, side in sizes.items():
        _object_folder(tmp_path, name, {"collision_vhacd.obj": side / 2, "textured.obj": side})
    _object_folder(tmp_path, "huge_mm", {"textured.obj": 80.0})  # millimetres: skipped with the hint
    req = LibraryRequest(num_seen=1, num_similar=0, num_novel=0, household_dir=str(tmp_path))
    entries, skipped = build_library(req, seed=0)
    household = [e for e in entries if e.source.family == "household"]
    assert sorted(e.source.name for e in household) == sorted(sizes)
    assert any("huge_mm" in s and "--mesh-scale 0.001" in s for s in skipped)
    want = _names(user_sources(tmp_path, 1.0, "household", auto_split=True))
    for split in ("seen", "similar", "novel"):
        got = [e.source.name for e in household if e.split == split]
        assert got == [n for n in want[split] if n != "huge_mm"]
    # ids: seen first (the packaged shape, then the household ones), then similar, then novel
    assert [e.obj_id for e in entries] == list(range(len(entries)))
    order = {"seen": 0, "similar": 1, "novel": 2}
    assert [order[e.split] for e in entries] == sorted(order[e.split] for e in entries)
    assert entries[0].source.family in ("blocky", "blob") and entries[0].split == "seen"
    for e in household:  # the visual mesh, at its size in metres
        assert Path(e.source.path).name == "textured.obj"
        assert clean_mesh(e.source).mesh.extents.max() == pytest.approx(sizes[e.source.name])


def test_a_missing_household_folder_is_an_input_error(tmp_path):
    from edgegrasp.errors import InputError

    with pytest.raises(InputError, match="not a directory"):
        build_library(LibraryRequest(num_seen=1, household_dir=str(tmp_path / "nope")), seed=0)


# ----------------------------------------------------------------------------------------- YCB
ycb = pytest.mark.skipif(not YCB_DIR.is_dir(), reason=f"{YCB_DIR} not present")


@ycb
def test_ycb_folder_gives_ten_household_objects_two_with_a_texture():
    t0 = time.perf_counter()
    out = user_sources(YCB_DIR, 1.0, "household", auto_split=True)
    assert time.perf_counter() - t0 < 10.0
    sources = [s for split in out.values() for s in split]
    assert len(sources) == YCB_OBJECTS and len({s.name for s in sources}) == YCB_OBJECTS
    assert {s.name for s in sources if s.texture is not None} == YCB_TEXTURED
    for s in sources:
        assert Path(s.path).name == "textured_simple_reoriented.obj", s.path  # never collision_vhacd.obj
        assert s.has_uv and s.family == "household"
        if s.texture is not None:
            assert Path(s.texture).name == "texture_map.png" and Path(s.texture).parent.name == s.name
    assert [len(out[k]) for k in ("seen", "similar", "novel")] == [6, 2, 2]
    again = user_sources(YCB_DIR, 1.0, "household", auto_split=True)
    assert _names(again) == _names(out)


@ycb
def test_ycb_tomato_soup_can_cleans_to_one_watertight_body_quickly():
    src = next(
        s
        for split in user_sources(YCB_DIR, 1.0, "household", auto_split=True).values()
        for s in split
        if s.name == "YcbTomatoSoupCan"
    )
    t0 = time.perf_counter()
    clean = clean_mesh(src)
    elapsed = time.perf_counter() - t0
    mesh = clean.mesh
    assert mesh.is_watertight and mesh.is_volume
    assert len(mesh.split(only_watertight=False)) == 1  # on the merged, cleaned mesh (small)
    # a soup can: about 6.8 cm across, 10.2 cm tall, metres already
    np.testing.assert_allclose(np.sort(mesh.extents), [0.0677, 0.0679, 0.102], atol=2e-3)
    np.testing.assert_allclose(mesh.center_mass, 0.0, atol=1e-6)
    assert elapsed < 5.0, f"clean_mesh took {elapsed:.1f} s"


@ycb
def test_ycb_banana_render_mesh_keeps_its_texture_and_uvs(tmp_path):
    src = next(
        s
        for split in user_sources(YCB_DIR, 1.0, "household", auto_split=True).values()
        for s in split
        if s.name == "YcbBanana"
    )
    clean = clean_mesh(src)
    rm = write_render_mesh(clean, tmp_path / "000.obj")
    assert rm.texture == src.texture
    v, vt, fv, ft = _read_obj(Path(rm.obj))
    assert vt.min() >= -1e-6 and vt.max() <= 1 + 1e-6
    # the render surface is the cleaned surface (same model frame)
    lo, hi = v.min(axis=0), v.max(axis=0)
    np.testing.assert_allclose(lo, clean.mesh.bounds[0], atol=1e-5)
    np.testing.assert_allclose(hi, clean.mesh.bounds[1], atol=1e-5)


# ------------------------------------------------------------------------------------ GLB / glTF
def _textured_glb(path: Path, image: np.ndarray) -> trimesh.Trimesh:
    """A 5 x 4 x 6 cm box with random UVs and ``image`` embedded as its base-colour texture."""
    box = trimesh.creation.box((0.05, 0.04, 0.06))
    uv = np.random.default_rng(1).uniform(0.0, 1.0, (len(box.vertices), 2))
    box.visual = trimesh.visual.TextureVisuals(uv=uv, image=Image.fromarray(image))
    box.export(path)
    return box


def test_textured_glb_builds_a_library_and_renders_with_its_embedded_texture(tmp_path):
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    image = np.random.default_rng(0).integers(0, 255, (16, 16, 3), dtype=np.uint8)
    _textured_glb(meshes / "crate.glb", image)
    look = inspect_mesh_file(meshes / "crate.glb")
    assert look.has_uv and look.warnings == ()
    assert look.texture == f"{meshes / 'crate.glb'}{EMBEDDED_TEXTURE_TAG}"
    entries, skipped = build_library(LibraryRequest(mesh_dir=str(meshes)), seed=0)
    assert skipped == [] and [e.source.name for e in entries] == ["crate"]
    src = entries[0].source
    assert src.texture == look.texture and src.has_uv
    clean = clean_mesh(src)
    np.testing.assert_allclose(np.sort(clean.mesh.extents), [0.04, 0.05, 0.06], atol=1e-6)
    root = tmp_path / "ds"
    rm = write_or_reuse_render_mesh(root, 0, clean)  # written by the first scene
    assert rm.texture is not None and Path(rm.texture).name == "000_texture.png"
    np.testing.assert_array_equal(np.asarray(Image.open(rm.texture).convert("RGB")), image)
    v, vt, fv, ft = _read_obj(Path(rm.obj))
    assert len(fv) == 12 and vt.min() >= 0.0 and vt.max() <= 1.0
    np.testing.assert_allclose(v.min(axis=0), clean.mesh.bounds[0], atol=1e-6)
    assert write_or_reuse_render_mesh(root, 0, clean) == rm  # reused by later scenes: the same look


def test_vertex_coloured_glb_gets_an_atlas_like_a_ply(tmp_path):
    ply = tmp_path / "two.ply"
    face_rgb = _two_colour_box_ply(ply)
    (tmp_path / "glb").mkdir()
    glb = tmp_path / "glb" / "two.glb"
    trimesh.load(ply, process=False).export(glb)
    look = inspect_mesh_file(glb)
    assert look.vertex_colors and look.texture is None
    (src,) = user_sources(tmp_path / "glb", 1.0)["seen"]
    assert src.path == str(glb)
    rm = write_render_mesh(clean_mesh(src), tmp_path / "visual" / "001.obj")
    assert rm.texture is not None and Path(rm.texture).name == "001_atlas.png"
    used = {tuple(c) for c in np.asarray(Image.open(rm.texture).convert("RGB")).reshape(-1, 3)}
    assert {tuple(c) for c in face_rgb} <= used


@pytest.mark.parametrize("kind", ["obj_texture", "ply_colours", "glb_texture", "plain_stl"])
def test_render_texture_is_one_rule_when_written_and_when_reused(tmp_path, kind):
    if kind == "obj_texture":
        Image.fromarray(np.full((8, 8, 3), 200, np.uint8)).save(tmp_path / "tex.png")
        path = tmp_path / "box.obj"
        _write_cube_obj(path, mtl=_write_mtl(tmp_path, "tex.png"))
    elif kind == "ply_colours":
        path = tmp_path / "box.ply"
        _two_colour_box_ply(path)
    elif kind == "glb_texture":
        path = tmp_path / "box.glb"
        _textured_glb(path, np.full((4, 4, 3), 90, np.uint8))
    else:
        path = tmp_path / "box.stl"
        trimesh.creation.box((0.04, 0.05, 0.06)).export(path)
    (src,) = user_sources(tmp_path, 1.0)["seen"]
    clean = clean_mesh(src)
    written = write_or_reuse_render_mesh(tmp_path / "ds", 3, clean)
    reused = write_or_reuse_render_mesh(tmp_path / "ds", 3, clean)
    assert written == reused
    assert render_texture(src, written.obj) == written.texture
    assert (written.texture is None) == (kind == "plain_stl")
