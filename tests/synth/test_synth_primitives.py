"""Procedural primitives (``synth.primitives``, ``edgegrasp primitives``): watertight, gripper-sized,
the shape each family names, seeded, and read by ``synth`` as household meshes of the split asked for."""

from __future__ import annotations

import json

import numpy as np
import pytest

from edgegrasp.cli.main import main
from edgegrasp.errors import InputError
from edgegrasp.synth.objects import clean_mesh, user_sources
from edgegrasp.synth.primitives import (
    FAMILIES,
    MAX_GRASP_EXTENT_M,
    MIN_EXTENT_M,
    make_primitive,
    write_primitives,
)


@pytest.mark.parametrize("family", FAMILIES)
def test_every_family_is_a_watertight_gripper_sized_solid_centred_at_its_centroid(family):
    rng = np.random.default_rng(3)
    for _ in range(25):
        mesh, params = make_primitive(family, rng)
        assert mesh.is_watertight and mesh.is_volume, params
        ext = np.asarray(mesh.extents)
        assert ext.min() <= MAX_GRASP_EXTENT_M + 1e-9 and ext.max() >= MIN_EXTENT_M
        assert np.allclose(mesh.centroid, 0.0, atol=1e-9)
        assert mesh.volume > 0


def test_shapes_are_what_their_parameters_say():
    rng = np.random.default_rng(0)
    box, p = make_primitive("box", rng)
    assert np.allclose(sorted(box.extents), p["extents"], atol=1e-12)
    assert box.volume == pytest.approx(np.prod(p["extents"]), rel=1e-9)
    cyl, p = make_primitive("cylinder", rng)  # a 48-gon section: area (n/2) r^2 sin(2 pi / n)
    area = 0.5 * 48 * p["radius"] ** 2 * np.sin(2 * np.pi / 48)
    assert cyl.volume == pytest.approx(area * p["height"], rel=1e-9)
    torus, p = make_primitive("torus", rng)  # Pappus: 2 pi R * pi r^2, within the facets' error
    pappus = 2 * np.pi * p["major_radius"] * np.pi * p["minor_radius"] ** 2
    assert torus.volume == pytest.approx(pappus, rel=0.05)
    assert torus.extents[2] == pytest.approx(2 * p["minor_radius"], rel=1e-6)  # a ring lying in z = 0
    assert torus.euler_number == 0  # one hole: genus 1
    wedge, p = make_primitive("wedge", rng)  # a triangle of base b and rise h, extruded by L
    assert wedge.volume == pytest.approx(0.5 * p["base"] * p["rise"] * p["length"], rel=1e-9)
    block, _ = make_primitive("block2", rng)
    assert block.convex_hull.volume > block.volume * 1.05  # an L or a T is not convex
    prism, p = make_primitive("prism", rng)
    assert len({tuple(np.round(n, 6)) for n in prism.face_normals}) == p["sides"] + 2


def test_write_is_seeded_round_robin_and_recorded(tmp_path):
    made = write_primitives(tmp_path / "a", 12, seed=5)
    again = write_primitives(tmp_path / "b", 12, seed=5)
    other = write_primitives(tmp_path / "c", 12, seed=6)
    files = sorted((tmp_path / "a" / "seen").glob("*.obj"))
    assert [f.name for f in files] == sorted(f"{p.name}.obj" for p in made)
    assert [p.family for p in made] == [FAMILIES[k % len(FAMILIES)] for k in range(12)]
    for f in files:
        assert f.read_bytes() == (tmp_path / "b" / "seen" / f.name).read_bytes()
    assert made == again and made != other
    manifest = json.loads((tmp_path / "a" / "primitives.json").read_text())
    assert manifest["seed"] == 5 and [o["name"] for o in manifest["objects"]] == [p.name for p in made]


def test_synth_reads_them_as_household_meshes_of_their_split(tmp_path):
    write_primitives(tmp_path, 4, seed=1, split="novel", families=("torus", "wedge"))
    sources = user_sources(tmp_path, 1.0, "household", auto_split=True, option="--household-dir")
    assert sources["seen"] == [] and sources["similar"] == []
    assert [s.name for s in sources["novel"]] == ["prim_000_torus", "prim_001_wedge", "prim_002_torus",
                                                  "prim_003_wedge"]
    for src in sources["novel"]:
        obj = clean_mesh(src)  # what synth does to every mesh: one watertight body at its COM
        assert obj.mesh.is_watertight and obj.repair is None


def test_bad_arguments_are_named(tmp_path):
    with pytest.raises(InputError, match="--count"):
        write_primitives(tmp_path, 0)
    with pytest.raises(InputError, match="unknown families"):
        write_primitives(tmp_path, 2, families=("box", "teapot"))
    with pytest.raises(InputError, match="--split"):
        write_primitives(tmp_path, 2, split="train")
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="not a directory"):
        write_primitives(tmp_path / "file", 2)


def test_cli_writes_the_folder(tmp_path, capsys):
    assert main(["primitives", str(tmp_path / "p"), "--count", "3", "--families", "box,capsule"]) == 0
    assert "3 objects" in capsys.readouterr().out
    assert len(list((tmp_path / "p" / "seen").glob("*.obj"))) == 3
    assert main(["primitives", str(tmp_path / "q"), "--families", "teapot"]) != 0
