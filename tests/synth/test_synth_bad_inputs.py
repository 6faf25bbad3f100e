"""Bad inputs to ``edgegrasp synth`` (issue 11, defects 5, 7 and 12): unreadable and mis-sized meshes,
open meshes repaired or refused with the deviation, the end-of-run mesh table, ``--mesh-scale`` and
``OUT_DIR`` checks, Ctrl-C, worker failures and a killed run's temporary files."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from edgegrasp.cli.main import main
from edgegrasp.errors import InputError
from edgegrasp.synth.objects import (
    REPAIR_MAX_DEVIATION_M,
    LibraryRequest,
    MeshReport,
    ObjectSource,
    SkippedObject,
    build_library,
    clean_mesh,
)
from edgegrasp.synth.pipeline import (
    SynthItemError,
    _claim_dataset,
    remove_stale_temp_files,
    run_synth,
    run_synth_items,
)
from edgegrasp.synth.presets import get_preset

FAST = ["--scenes", "1", "--views", "1", "--resolution", "160x90", "--points-per-object", "16", "--quiet"]
"""CLI options of a run that takes seconds."""


# ---------------------------------------------------------------------------------------- helpers
def _open_box(path: Path) -> None:
    """A 5 cm box with one side missing (two triangles: a quad hole)."""
    box = trimesh.creation.box((0.05, 0.05, 0.05))
    trimesh.Trimesh(box.vertices, box.faces[2:], process=False).export(path)


def _open_bottle(path: Path) -> None:
    """Three open pieces, as robosuite's bottle.stl: a tube without caps, a cone open at its base above
    it, and a thin disc below it."""
    tube = trimesh.creation.cylinder(0.03, 0.1, sections=32)
    tube = trimesh.Trimesh(tube.vertices, tube.faces[np.abs(tube.face_normals[:, 2]) < 0.5])
    cap = trimesh.creation.cone(0.03, 0.03, sections=32)
    cap.apply_translation([0, 0, 0.05])
    cap = trimesh.Trimesh(cap.vertices, cap.faces[cap.face_normals[:, 2] > -0.5])
    bottom = trimesh.creation.cylinder(0.03, 0.004, sections=32)
    bottom.apply_translation([0, 0, -0.052])
    trimesh.util.concatenate([tube, cap, bottom]).export(path)


def _open_ring(path: Path) -> None:
    """A torus with a patch of faces cut out: its convex hull would fill the 6 cm hole in the middle."""
    ring = trimesh.creation.torus(major_radius=0.04, minor_radius=0.008)
    centre = ring.triangles_center
    keep = np.linalg.norm(centre - centre[0], axis=1) > 0.012
    trimesh.Trimesh(ring.vertices, ring.faces[keep]).export(path)


def _user(path: Path, scale: float = 1.0) -> ObjectSource:
    return ObjectSource(path.stem, "user", str(path), (scale,) * 3)


# -------------------------------------------------------------------------- unreadable and mis-sized
def test_unreadable_files_are_skipped_with_their_reason_and_the_rest_is_used(tmp_path):
    trimesh.creation.box((0.05, 0.04, 0.03)).export(tmp_path / "good.obj")
    (tmp_path / "notes.ply").write_text("this is a text file, not a PLY\n")
    text = (tmp_path / "good.obj").read_text()
    (tmp_path / "cut.obj").write_text(text[: len(text) // 2])  # truncated in the face list
    (tmp_path / "empty.stl").write_bytes(b"")
    report: list[MeshReport] = []
    entries, skipped = build_library(LibraryRequest(mesh_dir=str(tmp_path)), seed=0, report=report)
    assert [e.source.name for e in entries] == ["good"]
    status = {r.name: (r.status, r.note) for r in report}
    assert set(status) == {"good", "notes", "cut", "empty"}
    assert status["good"] == ("used", "")
    for name in ("notes", "cut", "empty"):
        assert status[name][0] == "skipped"
        assert name in status[name][1]  # the reason names the file
    assert "cannot be read as a mesh" in status["notes"][1]
    assert len(skipped) == 3


def test_a_tiny_mesh_is_skipped_early_with_a_mesh_scale_hint(tmp_path):
    trimesh.creation.box((0.05, 0.04, 0.03)).export(tmp_path / "cube.stl")  # metres
    src = _user(tmp_path / "cube.stl", scale=0.01)  # 0.5 mm: --mesh-scale given for a cm file
    t0 = time.perf_counter()
    with pytest.raises(SkippedObject, match=r"0\.5 mm long .*--mesh-scale 1\b"):
        clean_mesh(src)
    assert time.perf_counter() - t0 < 2.0
    # a metre mesh given the millimetre scale: 0.05 mm, the hint undoes the factor
    with pytest.raises(SkippedObject, match=r"--mesh-scale 1\)"):
        clean_mesh(_user(tmp_path / "cube.stl", scale=0.001))


@pytest.mark.parametrize("value", ["-1", "0", "nan", "inf", "abc"])
def test_mesh_scale_must_be_a_positive_number(tmp_path, value, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["synth", str(tmp_path / "out"), "--mesh-scale", value])
    assert exc.value.code == 2
    assert "--mesh-scale" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_library_request_refuses_a_non_positive_mesh_scale():
    with pytest.raises(InputError, match="--mesh-scale must be a positive"):
        LibraryRequest(mesh_dir="x", mesh_scale=-0.001)
    with pytest.raises(InputError, match="--mesh-scale"):
        get_preset("tiny").with_overrides(mesh_dir="x", mesh_scale=0.0)


# ------------------------------------------------------------------------------------ open meshes
def test_a_box_with_a_missing_side_is_repaired_by_filling_the_hole(tmp_path):
    _open_box(tmp_path / "box.obj")
    clean = clean_mesh(_user(tmp_path / "box.obj"))
    assert clean.mesh.is_watertight and clean.mesh.is_volume
    assert "small holes filled" in clean.repair
    np.testing.assert_allclose(np.sort(clean.mesh.extents), [0.05, 0.05, 0.05], atol=1e-6)


def test_three_open_pieces_are_repaired_by_their_hulls_with_the_deviation_reported(tmp_path):
    _open_bottle(tmp_path / "bottle.stl")
    clean = clean_mesh(_user(tmp_path / "bottle.stl"))
    assert clean.mesh.is_watertight and clean.mesh.is_volume
    assert len(clean.mesh.split(only_watertight=False)) == 1
    assert "not watertight: 3 of 3 pieces open" in clean.repair and "convex hulls" in clean.repair
    worst_mm = float(clean.repair.split("within ")[1].split(" mm")[0])
    assert 0 <= worst_mm <= REPAIR_MAX_DEVIATION_M * 1000
    np.testing.assert_allclose(clean.mesh.extents[2], 0.134, atol=0.002)  # -0.054 .. 0.08


def test_an_open_mesh_whose_hull_would_change_its_shape_is_skipped_with_the_deviation(tmp_path):
    _open_ring(tmp_path / "ring.obj")
    with pytest.raises(SkippedObject, match=r"repaired \(not watertight: .* mm allowed"):
        clean_mesh(_user(tmp_path / "ring.obj"))


def test_packaged_open_meshes_are_still_skipped_not_repaired():
    from edgegrasp.synth.objects import NAMED_MESHES, named_source

    mug = named_source(next(n for n in NAMED_MESHES if n.name == "mug"))
    with pytest.raises(SkippedObject, match="pieces are not watertight"):
        clean_mesh(mug)


def test_vhacd_prints_nothing(tmp_path, capfd):
    from edgegrasp.synth.scene import physics_object_for

    box = tmp_path / "box.obj"
    trimesh.creation.box((0.05, 0.04, 0.03)).export(box)
    clean = clean_mesh(_user(box))
    capfd.readouterr()
    physics_object_for(clean, 0, box, tmp_path / "vhacd")
    out, err = capfd.readouterr()
    assert "V-HACD" not in out and "argv[0]" not in out and "pybullet build time" not in out
    assert (tmp_path / "vhacd" / "000_vhacd.obj").is_file()
    # beside it only the decomposition kept by the file's hash (``synth.vhacd``), no temporary files
    others = [p.name for p in (tmp_path / "vhacd").iterdir() if p.name != "000_vhacd.obj"]
    assert len(others) == 1 and others[0].endswith(".obj") and not others[0].startswith("."), others


# --------------------------------------------------------------------------- the run, end to end
def test_a_mesh_dir_run_ends_with_a_table_of_every_mesh_and_warns_without_test_scenes(tmp_path, capfd):
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    trimesh.creation.box((0.05, 0.04, 0.03)).export(meshes / "brick.obj")
    _open_box(meshes / "openbox.obj")
    (meshes / "notes.ply").write_text("not a mesh\n")
    trimesh.creation.box((50.0, 40.0, 30.0)).export(meshes / "mm_part.stl")
    out = tmp_path / "ds"
    assert main(["synth", str(out), "--mesh-dir", str(meshes), *FAST]) == 0
    stdout, stderr = capfd.readouterr()
    assert "V-HACD" not in stdout and "argv[0]" not in stdout
    assert "meshes: 1 used, 1 repaired, 2 skipped (of 4)" in stdout
    rows = {line.split()[1]: line for line in stdout.splitlines() if line.startswith("  seen ")}
    assert set(rows) == {"brick", "openbox", "notes", "mm_part"}
    assert " used " in rows["brick"] + " " and "repaired" in rows["openbox"]
    assert "cannot be read as a mesh" in rows["notes"] and "--mesh-scale 0.001" in rows["mm_part"]
    assert "warning: no test scenes" in stderr and "Traceback" not in stderr
    library = (out / "object_library.json").read_text()
    assert '"meshes"' in library and '"repaired"' in library


def test_help_says_mesh_dir_replaces_the_packaged_objects_and_how_files_map_to_splits(capsys):
    with pytest.raises(SystemExit):
        main(["synth", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "INSTEAD of the packaged objects" in text
    assert "DIR/similar/ and DIR/novel/" in text and "seen objects" in text


def test_missing_similar_objects_are_a_named_error_that_says_where_to_put_them(tmp_path):
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    trimesh.creation.box((0.05, 0.04, 0.03)).export(meshes / "brick.obj")
    config = get_preset("small").with_overrides(mesh_dir=str(meshes), scenes=20, views=1)
    with pytest.raises(InputError, match=r"no similar objects .*similar/ subfolder"):
        run_synth(tmp_path / "ds", config, progress=False)


# ----------------------------------------------------------------------------------------- OUT_DIR
def test_out_dir_that_is_a_file_or_under_a_file_is_a_named_error(tmp_path, capfd):
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    for out in (a_file, a_file / "sub"):
        assert main(["synth", str(out), "--quiet"]) == 2
        err = capfd.readouterr().err
        assert "Traceback" not in err and "OUT_DIR" in err and str(a_file) in err
    assert a_file.read_text() == "x"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_out_dir_is_a_named_error(tmp_path, capfd):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        assert main(["synth", str(ro / "ds"), "--quiet"]) == 2
        err = capfd.readouterr().err
        assert "not writable" in err and "Traceback" not in err
    finally:
        ro.chmod(0o755)


# ------------------------------------------------------------------- interrupts and worker failures
def test_an_item_that_fails_unexpectedly_is_one_named_error_naming_it(tmp_path):
    for workers in (1, 2):
        with pytest.raises(SynthItemError, match=r"object 007 \(sqrt\): ValueError: math domain error"):
            run_synth_items(math.sqrt, [-1.0], lambda x: "object 007 (sqrt)", tmp_path, workers, "x", "x",
                            False)
        assert "Traceback" in (tmp_path / ".synth" / "errors" / "object_007.txt").read_text()


def test_an_unexpected_item_failure_through_the_cli_is_one_line_and_exit_2(tmp_path, capfd, monkeypatch):
    import edgegrasp.synth.pipeline as pipeline

    def broken(*args):
        raise ZeroDivisionError("boom")

    monkeypatch.setattr(pipeline, "make_object", broken)
    assert main(["synth", str(tmp_path / "ds"), *FAST]) == 2
    err = capfd.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.startswith("edgegrasp synth: error:")]
    assert len(lines) == 1 and "object 000" in lines[0] and "ZeroDivisionError: boom" in lines[0]


def test_ctrl_c_prints_one_line_exits_130_and_the_run_resumes(tmp_path):
    out = tmp_path / "ds"
    # enough label work (3 scenes of objects, 48 label points each) that the run is still busy when the
    # first object is done, however fast the machine: the interrupt lands in the object stage
    slower = [*FAST, "--scenes", "3", "--points-per-object", "48"]
    cmd = [sys.executable, "-m", "edgegrasp.cli.main", "synth", str(out), "--workers", "2", *slower]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        start_new_session=True,
        # a job started in the background by a non-interactive shell (nohup, CI) inherits SIGINT ignored,
        # and Python then installs no KeyboardInterrupt handler: give the child Ctrl-C's default back
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.time() + 120
    objects_done = out / ".synth" / "objects"
    while time.time() < deadline and proc.poll() is None and not list(objects_done.glob("*.json")):
        time.sleep(0.05)
    assert proc.poll() is None, "the run finished before it could be interrupted"
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C reaches the whole foreground process group
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr
    assert "interrupted" in stderr and "rerun the same command" in stderr
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    assert (out / ".synth" / "scenes" / "scene_0000.json").is_file()
    assert not list(out.rglob(".*.tmp*"))  # terminated workers' files: removed at the restart


def test_a_killed_runs_temporary_files_are_removed_at_the_next_start(tmp_path):
    root = tmp_path / "ds"
    stale = [
        root / "grasp_label" / ".000_labels.npz.k2j3h4.tmp",  # utils.atomic
        root / ".synth" / "vhacd" / ".001_vhacd.obj.abc123.tmp.obj",  # V-HACD output in progress
        root / ".synth" / "vhacd" / ".001_vhacd.obj.abc123.tmp.obj.log",
        root / ".synth" / "vhacd" / "tmpq1w2e3.obj",  # V-HACD files of older versions
        root / ".synth" / "vhacd" / "tmpq1w2e3.obj.log",
    ]
    keep = [root / "grasp_label" / "000_labels.npz", root / ".synth" / "config.json", root / "notes.tmp"]
    with _claim_dataset(root):  # a run in progress, whose files these are: another start leaves them
        for path in stale + keep:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(b"x")
        with _claim_dataset(root):
            assert all(p.is_file() for p in stale)
    # the next start after it (killed: the lock is gone with it) removes them
    with _claim_dataset(root):
        pass
    assert not any(p.exists() for p in stale)
    assert all(p.is_file() for p in keep)
    assert remove_stale_temp_files(root) == []


# ---------------------------------------------------------------- bounded V-HACD (issue 25, flat meshes)
def _flat_square(path: Path) -> None:
    """A 10 cm square of zero thickness: the repair makes it a 0.4 mm slab, on which V-HACD asked for
    ~20 GB and aborted the whole run with ``std::bad_alloc``."""
    v = np.array([[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0]], float)
    trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False).export(path)


def _limit_memory(limit: int) -> None:
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def _synth_cli(out: Path, meshes: Path) -> subprocess.CompletedProcess:
    """The issue's command in a child process held to 6 GB (the unbounded V-HACD aborts it instead of
    taking the machine's memory)."""
    cmd = [sys.executable, "-m", "edgegrasp.cli.main", "synth", str(out), "--preset", "tiny", "--views", "1"]
    cmd += ["--points-per-object", "32", "--mesh-dir", str(meshes), "--resolution", "160x90", "--quiet"]
    return subprocess.run(
        cmd, capture_output=True, text=True, timeout=300, preexec_fn=lambda: _limit_memory(6 * 1024**3)
    )


def test_a_flat_mesh_alone_is_a_named_error_naming_vhacd_and_leaves_no_folder(tmp_path):
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    _flat_square(meshes / "square.obj")
    out = tmp_path / "ds"
    t0 = time.perf_counter()
    done = _synth_cli(out, meshes)
    assert done.returncode == 2, done.stderr[-2000:]
    assert "Traceback" not in done.stderr and "bad_alloc" not in done.stderr
    assert "no usable objects" in done.stderr and "square" in done.stderr and "V-HACD" in done.stderr
    assert "GB" in done.stderr and "thinnest" in done.stderr
    assert not out.exists()  # refused before the dataset began: no half-built folder
    assert time.perf_counter() - t0 < 60
    out.mkdir()  # an empty folder given: left empty
    done = _synth_cli(out, meshes)
    assert done.returncode == 2 and "no usable objects" in done.stderr
    assert out.is_dir() and not list(out.iterdir())


def test_a_flat_mesh_beside_a_good_one_is_skipped_in_the_table_and_the_run_finishes(tmp_path, capfd):
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    _flat_square(meshes / "square.obj")
    trimesh.creation.box((0.05, 0.04, 0.03)).export(meshes / "brick.obj")
    out = tmp_path / "ds"
    assert main(["synth", str(out), "--mesh-dir", str(meshes), *FAST]) == 0
    stdout = capfd.readouterr().out
    rows = {line.split()[1]: line for line in stdout.splitlines() if line.startswith("  seen ")}
    assert "skipped" in rows["square"] and "V-HACD" in rows["square"], rows
    assert " used " in rows["brick"] + " "
    vhacd = out / ".synth" / "vhacd"
    assert (vhacd / "000_vhacd.obj").is_file()  # the brick: copied from the vetting's decomposition
    assert len(list(vhacd.glob("*.failed.txt"))) == 1  # the square's reason, not tried again on resume
    assert not list(vhacd.glob(".*"))  # no temporary files left


def test_vhacd_runs_bounded_in_a_child_and_a_limit_is_a_named_error(tmp_path):
    from edgegrasp.synth.vhacd import PhysicsShapeError, run_vhacd

    plate = tmp_path / "plate.obj"  # 10 x 10 x 1 cm: V-HACD peaks at 0.4 GB, pybullet alone at 0.18 GB
    trimesh.creation.box((0.1, 0.1, 0.01)).export(plate)
    with pytest.raises(PhysicsShapeError, match=r"V-HACD .*more than 0\.3 GB of memory"):
        run_vhacd(plate, tmp_path / "a.obj", memory_limit=int(0.3 * 1024**3))
    with pytest.raises(PhysicsShapeError, match=r"V-HACD .*more than 0\.01 s"):
        run_vhacd(plate, tmp_path / "b.obj", time_limit=0.01)
    box = tmp_path / "box.obj"
    trimesh.creation.box((0.05, 0.04, 0.03)).export(box)
    assert run_vhacd(box, tmp_path / "c.obj").stat().st_size > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["box.obj", "c.obj", "plate.obj"]  # no temp files


# ------------------------------------------------------------- scene counts (issue 25, silent or unnamed)
def test_a_scene_range_beyond_the_recipe_is_a_named_error_before_any_work(tmp_path, capfd):
    out = tmp_path / "ds"
    assert main(["synth", str(out), "--preset", "tiny", "--scene-range", "5:9", "--quiet"]) == 2
    err = capfd.readouterr().err
    assert "--scene-range 5:9" in err and "2 scene(s), ids 0:2" in err and "Traceback" not in err
    assert not out.exists()


def test_the_no_test_scenes_warning_names_the_least_scene_count_that_gives_every_split_a_scene():
    from edgegrasp.synth.pipeline import _split_warnings, least_scenes_for_every_split
    from edgegrasp.synth.presets import SCENE_SPLITS

    assert least_scenes_for_every_split("tiny") == 2
    least = least_scenes_for_every_split("small")
    assert least == 11  # 5 % of 10 rounds to 0 (half to even)
    for n, has_all in ((least - 1, False), (least, True)):
        counts = get_preset("small").with_overrides(scenes=n).scenes
        assert all(getattr(counts, s) > 0 for s in SCENE_SPLITS) == has_all
    (warning,) = _split_warnings(get_preset("small").with_overrides(scenes=2, views=2))
    assert "all 2 scenes are train scenes" in warning and "use --scenes 11 or more" in warning
    (warning,) = _split_warnings(get_preset("tiny").with_overrides(scenes=1))
    assert "use --scenes 2 or more" in warning


def test_a_user_mesh_with_too_many_faces_is_skipped_before_any_repair(tmp_path, monkeypatch):
    import edgegrasp.synth.objects as objects

    ball = trimesh.creation.icosphere(3, 0.04)  # 1,280 faces, open
    trimesh.Trimesh(ball.vertices, ball.faces[1:]).export(tmp_path / "scan.ply")
    monkeypatch.setattr(objects, "MAX_USER_MESH_FACES", 1000)

    def no_repair(*args, **kwargs):
        raise AssertionError("repaired a mesh over the face limit")

    monkeypatch.setattr(objects, "repair_open_pieces", no_repair)
    with pytest.raises(SkippedObject, match=r"scan .*1,279 faces, more than the 1,000 .*simplify it"):
        clean_mesh(_user(tmp_path / "scan.ply"))


def test_sigterm_is_the_interrupted_line_and_exit_143(tmp_path, capfd, monkeypatch):
    """A scheduler's SIGTERM stops a run as Ctrl-C does (runtime.Interrupted), with its own exit code."""
    import edgegrasp.synth.pipeline as pipeline
    from edgegrasp.runtime import Interrupted

    def stopped(*args, **kwargs):
        raise Interrupted(signal.SIGTERM)

    monkeypatch.setattr(pipeline, "run_synth", stopped)
    assert main(["synth", str(tmp_path / "ds"), *FAST]) == 143
    err = capfd.readouterr().err
    assert "interrupted" in err and "rerun the same command" in err and "Traceback" not in err
    monkeypatch.setattr(pipeline, "run_synth", lambda *a, **k: (_ for _ in ()).throw(KeyboardInterrupt()))
    assert main(["synth", str(tmp_path / "ds"), *FAST]) == 130  # a plain Ctrl-C, as before
