"""GraspSet: 17-column array / .npy round trips, selection, sorting, transforms and validation errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from edgegrasp.errors import DatasetError, InputError
from edgegrasp.grasp.grasp_set import GRASP_ARRAY_LEN, GraspSet


def random_array(n: int, seed: int = 0) -> np.ndarray:
    """(n, 17) float32 graspnetAPI array with valid rotations, widths and object ids."""
    rng = np.random.default_rng(seed)
    a = np.zeros((n, GRASP_ARRAY_LEN), dtype=np.float32)
    a[:, 0] = rng.uniform(0, 1, n)
    a[:, 1] = rng.uniform(0, 0.1, n)
    a[:, 2] = 0.02
    a[:, 3] = rng.choice([0.01, 0.02, 0.03, 0.04], n)
    a[:, 4:13] = Rotation.random(n, random_state=rng).as_matrix().reshape(n, 9)
    a[:, 13:16] = rng.uniform(-0.3, 0.3, (n, 3))
    a[:, 16] = rng.integers(-1, 88, n)
    return a


def test_array_round_trip_is_exact_for_float32():
    a = random_array(50)
    g = GraspSet.from_array(a)
    assert len(g) == 50
    out = g.to_array()
    assert out.dtype == np.float32 and out.shape == (50, GRASP_ARRAY_LEN)
    np.testing.assert_array_equal(out, a)
    # column meaning (reference B.1)
    np.testing.assert_array_equal(g.scores, a[:, 0])
    np.testing.assert_array_equal(g.widths, a[:, 1])
    np.testing.assert_array_equal(g.rotations[3], a[3, 4:13].reshape(3, 3))  # row-major
    np.testing.assert_array_equal(g.translations, a[:, 13:16])
    assert g.object_ids.dtype == np.int64
    np.testing.assert_array_equal(g.object_ids, a[:, 16].astype(np.int64))


def test_npy_round_trip(tmp_path):
    a = random_array(20, seed=1)
    path = GraspSet.from_array(a).save_npy(tmp_path / "scene_0100" / "realsense" / "0000.npy")
    assert path.is_file()
    assert not list(path.parent.glob("*.tmp"))  # atomic write left no temp file behind
    raw = np.load(path)
    assert raw.dtype == np.float32
    np.testing.assert_array_equal(raw, a)
    np.testing.assert_array_equal(GraspSet.load_npy(path).to_array(), a)


def test_load_npy_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        GraspSet.load_npy(tmp_path / "missing.npy")
    bad = tmp_path / "bad.npy"
    np.save(bad, np.zeros((3, 16)))
    with pytest.raises(InputError, match="bad.npy"):
        GraspSet.load_npy(bad)


def test_float64_values_survive_construction():
    a = random_array(5).astype(np.float64)
    a[:, 13] += 1e-9  # below float32 resolution at 0.3 m
    g = GraspSet.from_array(a)
    np.testing.assert_array_equal(g.to_array(np.float64), a)


def test_construction_copies_and_freezes():
    a = random_array(4)
    g = GraspSet.from_array(a)
    scores = np.array(g.scores)  # a writable float64 array owned by the caller
    h = GraspSet(scores, g.widths, g.heights, g.depths, g.rotations, g.translations, g.object_ids)
    assert scores.flags.writeable  # the caller's array is left alone
    scores[0] = 123.0
    assert h.scores[0] != 123.0
    with pytest.raises(ValueError):
        h.scores[0] = 1.0  # read-only inside the set


def test_sort_by_score_and_top_k():
    a = random_array(30, seed=2)
    g = GraspSet.from_array(a)
    s = g.sort_by_score()
    assert np.all(np.diff(s.scores) <= 0)
    assert np.all(np.diff(g.sort_by_score(descending=False).scores) >= 0)
    order = np.argsort(-a[:, 0])
    np.testing.assert_array_equal(s.to_array(), a[order])
    top = g.top_k(5)
    assert len(top) == 5
    np.testing.assert_array_equal(top.scores, np.sort(a[:, 0])[::-1][:5])
    assert len(g.top_k(0)) == 0
    assert len(g.top_k(100)) == 30
    with pytest.raises(InputError, match="k must be"):
        g.top_k(-1)


def test_sort_is_stable_for_ties():
    a = random_array(4)
    a[:, 0] = [0.5, 0.9, 0.5, 0.9]
    s = GraspSet.from_array(a).sort_by_score()
    np.testing.assert_array_equal(s.to_array(), a[[1, 3, 0, 2]])


def test_selection():
    a = random_array(10, seed=3)
    g = GraspSet.from_array(a)
    mask = a[:, 0] > 0.5
    np.testing.assert_array_equal(g[mask].to_array(), a[mask])
    np.testing.assert_array_equal(g[np.array([7, 2, 2])].to_array(), a[[7, 2, 2]])
    np.testing.assert_array_equal(g[[1, 4]].to_array(), a[[1, 4]])
    np.testing.assert_array_equal(g[2:5].to_array(), a[2:5])
    one = g[3]
    assert isinstance(one, GraspSet) and len(one) == 1
    np.testing.assert_array_equal(one.to_array(), a[3:4])
    np.testing.assert_array_equal(g[-1].to_array(), a[9:10])
    assert len(g[[]]) == 0
    assert len(g[np.array([], dtype=np.int64)]) == 0
    assert len(g[np.zeros(10, dtype=bool)]) == 0
    with pytest.raises(InputError, match="boolean mask"):
        g[np.ones(3, dtype=bool)]


def test_concatenate_and_empty():
    a, b = random_array(6, seed=4), random_array(3, seed=5)
    c = GraspSet.concatenate([GraspSet.from_array(a), GraspSet.from_array(b)])
    np.testing.assert_array_equal(c.to_array(), np.concatenate([a, b]))
    e = GraspSet.empty()
    assert len(e) == 0
    assert e.to_array().shape == (0, GRASP_ARRAY_LEN)
    assert e.rotations.shape == (0, 3, 3)
    assert len(e.sort_by_score()) == 0 and len(e.top_k(3)) == 0
    assert len(GraspSet.concatenate([])) == 0
    np.testing.assert_array_equal(GraspSet.concatenate([e, GraspSet.from_array(b), e]).to_array(), b)
    assert "0 grasps" in repr(e)


def test_concatenate_keeps_float64_precision():
    a = random_array(3).astype(np.float64)
    a[:, 13] += 1e-9
    c = GraspSet.concatenate([GraspSet.from_array(a), GraspSet.from_array(a)])
    np.testing.assert_array_equal(c.to_array(np.float64), np.concatenate([a, a]))


def test_axes():
    g = GraspSet.from_array(random_array(5))
    np.testing.assert_array_equal(g.approaches, g.rotations[:, :, 0])
    np.testing.assert_array_equal(g.closing_axes, g.rotations[:, :, 1])


def test_transformed_round_trip_with_inverse():
    g = GraspSet.from_array(random_array(25, seed=6))
    t = np.eye(4)
    t[:3, :3] = Rotation.from_euler("xyz", [0.3, -1.1, 2.0]).as_matrix()
    t[:3, 3] = [0.5, -0.2, 1.0]
    moved = g.transformed(t)
    np.testing.assert_allclose(moved.translations, g.translations @ t[:3, :3].T + t[:3, 3], atol=1e-12)
    np.testing.assert_allclose(moved.rotations[0], t[:3, :3] @ g.rotations[0], atol=1e-12)
    np.testing.assert_array_equal(moved.scores, g.scores)
    back = moved.transformed(np.linalg.inv(t))
    np.testing.assert_allclose(back.to_array(np.float64), g.to_array(np.float64), atol=1e-12)
    with pytest.raises(InputError, match="4x4"):
        g.transformed(np.eye(3))


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda a: a[:, :16], r"expected shape \(N, 17\)"),
        (lambda a: np.concatenate([a, a[:, :1]], axis=1), r"expected shape \(N, 17\)"),
        (lambda a: a[0], r"expected shape \(N, 17\)"),
    ],
)
def test_wrong_column_count(edit, match):
    with pytest.raises(InputError, match=match):
        GraspSet.from_array(edit(random_array(4)))


def _with(a: np.ndarray, col, value) -> np.ndarray:
    a = a.copy()
    a[1, col] = value
    return a


@pytest.mark.parametrize(
    ("col", "value", "match"),
    [
        (0, np.nan, r"scores: NaN or inf at grasp\(s\) \[1\]"),
        (14, np.inf, r"translations: NaN or inf at grasp\(s\) \[1\]"),
        (5, np.nan, r"rotations: NaN or inf"),
        (1, -0.01, r"widths: negative width at grasp\(s\) \[1\]"),
        (16, 2.5, r"object_ids: must be finite integers"),
        (16, np.nan, r"object_ids: must be finite integers"),
        (4, 1.5, r"rotations: not a proper orthonormal rotation at grasp\(s\) \[1\]"),
    ],
)
def test_named_errors(col, value, match):
    with pytest.raises(InputError, match=match):
        GraspSet.from_array(_with(random_array(4), col, value))


def test_reflection_is_not_a_rotation():
    a = random_array(3)
    a[2, 4:13] = np.diag([1.0, 1.0, -1.0]).reshape(9)
    with pytest.raises(InputError, match="orthonormal rotation"):
        GraspSet.from_array(a)


def test_non_numeric_array():
    with pytest.raises(InputError, match="numeric"):
        GraspSet.from_array(np.full((2, GRASP_ARRAY_LEN), "x"))


# ---------------------------------------------------------------------------------------------- issue 11
def test_load_npy_of_empty_truncated_or_npz_files_is_a_named_error(tmp_path):
    empty = tmp_path / "empty.npy"
    empty.write_bytes(b"")
    with pytest.raises(InputError, match="empty.npy"):
        GraspSet.load_npy(empty)
    whole = GraspSet.from_array(random_array(4)).save_npy(tmp_path / "whole.npy")
    truncated = tmp_path / "truncated.npy"
    truncated.write_bytes(whole.read_bytes()[:-10])
    with pytest.raises(InputError, match="truncated.npy"):
        GraspSet.load_npy(truncated)
    archive = tmp_path / "archive.npy"
    with archive.open("wb") as f:
        np.savez(f, grasps=random_array(2))
    with pytest.raises(InputError, match="archive.npy: holds an .npz archive"):
        GraspSet.load_npy(archive)


def test_load_json_errors_are_named(tmp_path):
    from edgegrasp.grasp.export import load_json, save_json

    good = save_json(GraspSet.from_array(random_array(3)), tmp_path / "good.json")
    assert len(load_json(good)) == 3
    record = json.loads(good.read_text())
    del record["grasps"][1]["rotation"]
    cases = {
        "not_json.json": ("{oops", "not valid JSON"),
        "no_list.json": (json.dumps({"format_version": 1}), "'grasps' list"),
        "a_list.json": (json.dumps([1, 2]), "'grasps' list"),
        "no_key.json": (json.dumps(record), r"record 1 lacks \['rotation'\]"),
        "bad_value.json": (good.read_text().replace('"width": ', '"width": -', 1), "negative width"),
    }
    for name, (text, words) in cases.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(InputError, match=f"{name}.*{words}"):
            load_json(tmp_path / name)
    with pytest.raises(FileNotFoundError):
        load_json(tmp_path / "absent.json")


@pytest.mark.parametrize("edit, words", [
    (lambda t: t.__setitem__(3, [5.0, 5.0, 5.0, 5.0]), "bottom row"),
    (lambda t: t.__setitem__((0, 1), np.nan), "NaN"),
    (lambda t: t.__setitem__((slice(0, 3), slice(0, 3)), 2 * np.eye(3)), "orthonormal"),
])
def test_transformed_refuses_a_transform_that_is_not_rigid(edit, words):
    g = GraspSet.from_array(random_array(3))
    t = np.eye(4)
    edit(t)
    with pytest.raises(InputError, match=words):
        g.transformed(t)


def test_saved_files_respect_the_umask(tmp_path):
    import os

    from edgegrasp.grasp.export import save_json

    g = GraspSet.from_array(random_array(2))
    for mask, mode in ((0o022, 0o644), (0o002, 0o664)):
        old = os.umask(mask)
        try:
            paths = [g.save_npy(tmp_path / f"{mask}.npy"), save_json(g, tmp_path / f"{mask}.json")]
        finally:
            os.umask(old)
        assert [p.stat().st_mode & 0o777 for p in paths] == [mode, mode]


def test_object_id_too_large_for_an_integer_is_refused():
    a = random_array(2).astype(np.float64)
    a[1, 16] = 1e30  # a corrupt dump: integral, but no int64 holds it
    with pytest.raises(InputError, match="object_ids"):
        GraspSet.from_array(a)


def _with_signalling_nan(array: np.ndarray) -> np.ndarray:
    out = np.ascontiguousarray(array, np.float32).copy()
    out.view(np.uint32).reshape(-1)[5] = 0x7FA00000  # a signalling NaN, as random bytes make them
    return out


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_signalling_nan_is_refused_without_a_numpy_warning(tmp_path):
    # casting a signalling NaN to float64 warned "invalid value encountered in cast" (found by the fuzz test)
    path = tmp_path / "snan.npy"
    np.save(path, _with_signalling_nan(random_array(2)))
    with pytest.raises(InputError, match="snan.npy: .*NaN or inf"):
        GraspSet.load_npy(path)


def test_load_dump_is_load_npy_with_dump_error_and_clipped_widths(tmp_path):
    from edgegrasp.eval.runner import DumpError, load_dump

    rows = random_array(3)
    rows[0, 1] = -0.01
    np.save(tmp_path / "neg.npy", rows)
    with pytest.raises(InputError, match="negative width"):
        GraspSet.load_npy(tmp_path / "neg.npy")
    assert load_dump(tmp_path / "neg.npy").widths[0] == 0.0
    assert GraspSet.load_npy(tmp_path / "neg.npy", clip_negative_widths=True).widths[0] == 0.0
    np.save(tmp_path / "cols.npy", rows[:, :16])
    with pytest.raises(InputError) as plain:
        GraspSet.load_npy(tmp_path / "cols.npy")
    with pytest.raises(DumpError) as dump:
        load_dump(tmp_path / "cols.npy")
    assert str(plain.value) == str(dump.value)  # one implementation: the same checks and words
    with pytest.raises(DatasetError, match="absent.npy"):  # a FileNotFoundError too
        load_dump(tmp_path / "absent.npy")


@pytest.mark.parametrize("saver", ["save_npy", "save_json"])
def test_saving_onto_a_folder_under_a_file_or_into_a_read_only_folder_is_a_named_error(
    tmp_path, monkeypatch, saver
):
    from edgegrasp.errors import OutputError
    from edgegrasp.grasp.export import save_json
    from helpers.outputs import read_only_folder

    grasps = GraspSet.from_array(random_array(3))
    save = grasps.save_npy if saver == "save_npy" else lambda p: save_json(grasps, p)
    blocker = tmp_path / "blocker"
    blocker.write_text("a file")
    (tmp_path / "folder").mkdir()
    locked = read_only_folder(tmp_path / "locked", monkeypatch)
    try:
        for path, says in (
            (tmp_path / "folder", "is a folder; give a file name"),
            (blocker / "g.out", f"{blocker} is a file"),
            (locked / "g.out", "not writable"),
        ):
            with pytest.raises(OutputError, match=says) as exc:
                save(path)
            assert ".tmp" not in str(exc.value)  # the target is named, not the temporary file
        assert blocker.read_text() == "a file" and not list(tmp_path.rglob(".*tmp"))
    finally:
        locked.chmod(0o755)
