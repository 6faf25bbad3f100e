"""Seeded fuzzing of a ``--mesh-dir`` folder (issue 11): random corruptions of a small mesh folder —
truncated files, garbage bytes, wrong extensions, empty files, NaN vertices, huge or tiny scales — never
make building the library raise anything but the project's named errors, and every mesh file gets a
row (used / repaired / skipped with a reason)."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh
from PIL import Image

from edgegrasp.errors import EdgeGraspError
from edgegrasp.synth.objects import USER_MESH_SUFFIXES, LibraryRequest, MeshReport, build_library

ROUNDS = 14
SEED = 20261216
TIME_LIMIT_S = 20.0


def _base_folder(folder: Path) -> None:
    """Four small good meshes: a textured OBJ (+ MTL + PNG), a vertex-coloured PLY, an STL, a GLB."""
    folder.mkdir()
    box = trimesh.creation.box((0.05, 0.04, 0.03))
    uv = np.random.default_rng(0).uniform(0, 1, (len(box.vertices), 2))
    image = Image.fromarray(np.random.default_rng(1).integers(0, 255, (8, 8, 3), dtype=np.uint8))
    box.visual = trimesh.visual.TextureVisuals(uv=uv, image=image)
    box.export(folder / "crate.obj")
    ball = trimesh.creation.icosphere(2, 0.03)
    ball.visual.vertex_colors = np.random.default_rng(2).integers(0, 255, (len(ball.vertices), 4), np.uint8)
    ball.export(folder / "ball.ply")
    trimesh.creation.cylinder(0.02, 0.08, sections=16).export(folder / "can.stl")
    trimesh.creation.capsule(0.05, 0.02).export(folder / "pill.glb")


def _corrupt(folder: Path, rng: np.random.Generator) -> str:
    """Apply one random corruption to one random file of ``folder``; returns what was done."""
    files = sorted(p for p in folder.iterdir() if p.is_file())
    f = files[rng.integers(len(files))]
    data = f.read_bytes()
    kind = rng.choice(["truncate", "garbage", "extension", "empty", "nan", "huge", "flip_bytes"])
    if kind == "truncate":
        f.write_bytes(data[: int(rng.integers(0, max(len(data), 1)))])
    elif kind == "garbage":
        f.write_bytes(rng.integers(0, 256, int(rng.integers(1, 2000)), dtype=np.uint8).tobytes())
    elif kind == "extension":
        suffixes = [s for s in USER_MESH_SUFFIXES if s != f.suffix.lower()]
        f.rename(f.with_suffix(suffixes[rng.integers(len(suffixes))]))
    elif kind == "empty":
        f.write_bytes(b"")
    elif kind == "nan":
        mesh = trimesh.creation.box((0.04, 0.04, 0.04))
        lines = [f"v {x} {y} {z}" for x, y, z in mesh.vertices]
        lines[int(rng.integers(len(lines)))] = "v nan 0.0 inf"
        lines += ["f " + " ".join(str(i + 1) for i in face) for face in mesh.faces]
        (folder / f"nan_{rng.integers(1000)}.obj").write_text("\n".join(lines) + "\n")
    elif kind == "huge":
        trimesh.creation.box((80.0, 60.0, 40.0)).export(folder / f"huge_{rng.integers(1000)}.stl")
    else:  # flip some bytes in place
        buf = bytearray(data)
        for k in rng.integers(0, max(len(buf), 1), 20):
            if buf:
                buf[k] ^= 0xFF
        f.write_bytes(bytes(buf))
    return f"{kind} {f.name}"


def test_corrupted_mesh_folders_give_named_errors_or_skips_never_a_traceback(tmp_path):
    base = tmp_path / "base"
    _base_folder(base)
    rng = np.random.default_rng(SEED)
    t0 = time.perf_counter()
    outcomes = []
    for round_ in range(ROUNDS):
        folder = tmp_path / f"round_{round_:02d}"
        shutil.copytree(base, folder)
        done = [_corrupt(folder, rng) for _ in range(int(rng.integers(1, 4)))]
        scale = float(rng.choice([1.0, 1.0, 1.0, 1000.0, 1e-5]))
        report: list[MeshReport] = []
        try:
            entries, skipped = build_library(
                LibraryRequest(mesh_dir=str(folder), mesh_scale=scale), seed=0, report=report
            )
        except EdgeGraspError as exc:  # e.g. nothing usable left: one named message
            outcomes.append((round_, done, f"error: {exc}"))
            assert str(exc)
            continue
        except Exception as exc:  # pragma: no cover - the point of the test
            pytest.fail(f"round {round_} ({done}, scale {scale}): {type(exc).__name__}: {exc}")
        mesh_files = sorted(p.stem for p in folder.iterdir() if p.suffix.lower() in USER_MESH_SUFFIXES)
        assert sorted(r.name for r in report) == mesh_files, done
        for r in report:
            assert r.status in ("used", "repaired", "skipped")
            assert (r.status == "used") == (r.note == ""), r
        assert len(entries) == sum(r.status != "skipped" for r in report)
        assert len(skipped) == sum(r.status == "skipped" for r in report)
        outcomes.append((round_, done, f"{len(entries)} used"))
    elapsed = time.perf_counter() - t0
    assert elapsed < TIME_LIMIT_S, f"{elapsed:.1f} s"
    # the corruptions did bite: some meshes were skipped in some rounds
    assert any("error" in o[2] or int(o[2].split()[0]) < 4 for o in outcomes)
