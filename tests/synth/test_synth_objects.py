"""Object library: cleaning, skipping with reasons, families, sizes, user meshes, SDF grids."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from edgegrasp.synth.objects import (
    NAMED_MESHES,
    LibraryRequest,
    SkippedObject,
    build_library,
    clean_mesh,
    dense_mesh,
    named_source,
    random_urdf_source,
    shape_family,
    user_sources,
)
from edgegrasp.synth.sdf import signed_distance_grid

NAN_URDF = 168
"""random_urdfs/168.obj has NaN vertices (synthetic data study)."""


def test_random_urdf_becomes_one_watertight_outer_surface():
    src = random_urdf_source(0)
    raw = trimesh.load(src.path, force="mesh", process=False)
    clean = clean_mesh(src)
    mesh = clean.mesh
    assert mesh.is_watertight and mesh.is_volume and len(mesh.split(only_watertight=False)) == 1
    # the raw V-HACD pieces carry coincident internal faces; the union removes them
    assert mesh.area < raw.area * np.prod(src.scale) ** (2 / 3) * 0.97
    np.testing.assert_allclose(mesh.center_mass, 0.0, atol=1e-6)  # model frame: origin at the centre of mass
    assert 0.02 < mesh.extents.min() and mesh.extents.max() < 0.25  # household size, metres


def test_nan_mesh_is_skipped_with_a_reason():
    with pytest.raises(SkippedObject, match="NaN"):
        clean_mesh(random_urdf_source(NAN_URDF))


def test_named_meshes_get_household_sizes_and_open_ones_are_skipped():
    by_name = {n.name: n for n in NAMED_MESHES}
    duck = clean_mesh(named_source(by_name["duck"]))
    assert duck.mesh.extents.max() == pytest.approx(0.10, rel=1e-3)
    jenga = clean_mesh(named_source(by_name["jenga"]))
    np.testing.assert_allclose(np.sort(jenga.mesh.extents), [0.03, 0.05, 0.15], atol=1e-6)
    with pytest.raises(SkippedObject, match="not watertight"):
        clean_mesh(named_source(by_name["mug"]))


def test_families():
    assert shape_family(trimesh.creation.box((0.05, 0.06, 0.07))) == "blocky"
    assert shape_family(trimesh.creation.icosphere(3, 0.04)) == "blob"


def test_dense_ply_has_a_vertex_every_two_millimetres():
    box = trimesh.creation.box((0.04, 0.06, 0.08))
    dense = dense_mesh(box)
    assert dense.edges_unique_length.max() <= 0.002 + 1e-9
    assert dense.is_watertight
    assert len(dense.vertices) > box.area / 0.002**2 / 2


def test_user_mesh_folder_with_splits_and_a_bad_mesh(tmp_path):
    (tmp_path / "novel").mkdir()
    trimesh.creation.box((40, 50, 60)).export(tmp_path / "brick.stl")  # millimetres
    trimesh.creation.icosphere(2, 30).export(tmp_path / "novel" / "ball.ply")
    open_shell = trimesh.creation.box((40, 40, 40))
    open_shell.faces = open_shell.faces[2:]
    open_shell.export(tmp_path / "broken.obj")
    sources = user_sources(tmp_path, scale=0.001)
    assert sorted(s.name for s in sources["seen"]) == ["brick", "broken"]
    assert [s.name for s in sources["novel"]] == ["ball"]
    report = []
    entries, skipped = build_library(
        LibraryRequest(mesh_dir=str(tmp_path), mesh_scale=0.001), seed=0, report=report
    )
    # the box with a missing side is repaired (its quad hole filled), not dropped
    assert [(e.obj_id, e.split, e.source.name) for e in entries] == [
        (0, "seen", "brick"),
        (1, "seen", "broken"),
        (2, "novel", "ball"),
    ]
    assert skipped == []
    assert [(r.name, r.status) for r in report] == [
        ("brick", "used"),
        ("broken", "repaired"),
        ("ball", "used"),
    ]
    assert "repaired (not watertight: small holes filled)" in report[1].note
    np.testing.assert_allclose(np.sort(clean_mesh(entries[0].source).mesh.extents), [0.04, 0.05, 0.06])


def test_library_is_deterministic_and_balanced():
    req = LibraryRequest(num_seen=4, num_similar=2, num_novel=2)
    a, _ = build_library(req, seed=3)
    b, _ = build_library(req, seed=3)
    assert a == b
    assert [e.split for e in a] == ["seen"] * 4 + ["similar"] * 2 + ["novel"] * 2
    fams = [e.source.family for e in a[:6]]
    assert fams.count("blob") == 3 and fams.count("blocky") == 3
    assert {e.source.family for e in a[6:]} == {"named"}


def test_sdf_of_a_sphere_is_the_signed_distance():
    r = 0.03
    sphere = trimesh.creation.icosphere(5, r)
    grid = signed_distance_grid(sphere)
    assert grid.voxel_size == pytest.approx(2 * r / 100, rel=1e-2)
    idx = np.indices(grid.values.shape).reshape(3, -1).T
    pts = grid.origin + grid.voxel_size * idx
    exact = np.linalg.norm(pts, axis=1) - r
    err = np.abs(grid.values.reshape(-1) - exact)
    near = np.abs(exact) < 2 * grid.voxel_size
    assert np.median(err[near]) < 0.05 * grid.voxel_size  # exact band (up to the tessellation)
    assert err.max() < 1.0 * grid.voxel_size  # voxel-accurate everywhere
    assert (
        np.sign(grid.values.reshape(-1)[np.abs(exact) > grid.voxel_size])
        == np.sign(exact[np.abs(exact) > grid.voxel_size])
    ).all()  # negative inside
    assert (grid.values[:5] > 0).all()  # padding is outside
