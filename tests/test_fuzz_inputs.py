"""Seeded random corruption of a frame folder and of a dump folder: a named error or a result, never a
traceback (issue 11).

Frame folder (``color.png``, ``depth.png`` / ``depth.npy``, ``meta.mat``, ``K.json``): each case draws
one corruption — of the bytes (truncated at a random length, random bits flipped, a random span
overwritten, all garbage, empty) or of the content (depth of another dtype, shape or size, NaN / inf /
negative / all-zero / complex depth; grey, 16-bit or other-size colour; a ``meta.mat`` without K, with
a NaN / string / matrix ``factor_depth`` or a bad K; intrinsics JSON that is a list, nested too deep,
not UTF-8, or has fields of the wrong type) — and runs ``GraspPredictor.predict`` with a ``tiny``
network (its seed gates opened, so the network and post-processing run whenever the inputs pass).

Dump folder (``scene_0000/realsense/0000.npy`` + ``dump_info.json``): byte corruptions, an ``.npz`` under
the ``.npy`` name, wrong shapes and dtypes, NaN / inf rows, rotations that are not rotations; a
``dump_info.json`` that is garbage, truncated, not an object or holds entries of the wrong type. They go
through ``load_dump``, ``GraspSet.load_npy``, ``read_dump_info`` and ``dump_split``'s resume check.

A few cases run through the command line (``edgegrasp predict --threads 1``): exit code 0 or 2, no
traceback. Anything but success or an :class:`~edgegrasp.errors.EdgeGraspError` fails, with the case
and its seed.

Output paths (issue 25): every command that writes (``predict``, ``--watch``, ``dump``, ``eval``,
``synth``, ``primitives``, ``simgrasp``, ``train``, ``study``, ``demo``) and the API's ``GraspSet.save_npy`` /
``save_json`` get an output that is a file (a folder, for file outputs), lies under a file, or is in a
read-only folder: exit 2 with one line naming the path, nothing created, no temporary or staging file
left; ``graspness`` a cache path that is a file and a read-only dataset; ``predict`` writes beside
unrelated files and over its own earlier outputs; and a watcher restarted after its failed frames were
fixed answers them without their stale ``error.txt``, while a frame whose output name is a file is an
error of its own and the watcher goes on.
"""

from __future__ import annotations

import functools
import io
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from PIL import Image

from edgegrasp.cli.main import main
from edgegrasp.data.graspnet import GraspNetDataset, dump_path
from edgegrasp.errors import EdgeGraspError
from edgegrasp.eval.runner import load_dump
from edgegrasp.geometry.camera import CameraIntrinsics
from edgegrasp.grasp.grasp_set import GRASP_ARRAY_LEN, GraspSet
from edgegrasp.models.checkpoint import save_checkpoint
from edgegrasp.predict.config import PredictorConfig
from edgegrasp.predict.demo import DEMO_CAMERA, demo_sample_root
from edgegrasp.predict.dump import DUMP_INFO, dump_split, read_dump_info
from edgegrasp.predict.predictor import GraspPredictor
from helpers.models import fallback_model

SEED = 11
"""Seed of the case generator: the same cases on every run."""
FRAME_CASES = 400
"""Random frame-folder corruptions (0.01–0.05 s each with the tiny network)."""
DUMP_CASES = 300
"""Random dump-folder corruptions."""
CLI_CASES = 4
"""Frame corruptions run through ``edgegrasp predict`` (each loads the checkpoint: ~1 s)."""
EVAL_CLI_CASES = 4
"""Dump-file corruptions run through ``edgegrasp eval`` on the demo sample."""
W, H = 160, 120
TABLE_MM, BOX_MM = 600, 540
K = CameraIntrinsics(fx=150.0, fy=150.0, cx=79.5, cy=59.5, width=W, height=H)
K_FIELDS = {"fx": K.fx, "fy": K.fy, "cx": K.cx, "cy": K.cy, "width": W, "height": H}
RGB, DEPTH, DEPTH_NPY, META, K_JSON = "color.png", "depth.png", "depth.npy", "meta.mat", "K.json"
MASK = "workspace_mask.png"


# ---------------------------------------------------------------------------------------------- bytes
def corrupt_bytes(data: bytes, rng: np.random.Generator) -> bytes:
    """One of: truncate, flip bits, overwrite a span with random bytes, all garbage, empty."""
    b = bytearray(data)
    kind = int(rng.integers(5))
    if kind == 0:
        return bytes(b[: rng.integers(0, len(b))])
    if kind == 1:
        for i in rng.integers(0, len(b), rng.integers(1, 16)):
            b[i] ^= 1 << int(rng.integers(8))
        return bytes(b)
    if kind == 2:
        start, span = int(rng.integers(0, len(b))), int(rng.integers(1, 64))
        b[start : start + span] = rng.integers(0, 256, min(span, len(b) - start), dtype=np.uint8).tobytes()
        return bytes(b)
    if kind == 3:
        return rng.integers(0, 256, int(rng.integers(1, 2048)), dtype=np.uint8).tobytes()
    return b""


def png(array: np.ndarray, mode: str | None = None) -> bytes:
    buf = io.BytesIO()
    (Image.fromarray(array, mode) if mode else Image.fromarray(array)).save(buf, format="PNG")
    return buf.getvalue()


def npy(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array, allow_pickle=True)
    return buf.getvalue()


def mat(content: dict) -> bytes:
    buf = io.BytesIO()
    scipy.io.savemat(buf, content)
    return buf.getvalue()


# ---------------------------------------------------------------------------------------------- frame
def clean_frame() -> tuple[np.ndarray, np.ndarray]:
    """A table at 0.60 m with a box top at 0.54 m: (rgb uint8, depth uint16 mm)."""
    rgb = np.full((H, W, 3), 120, np.uint8)
    depth = np.full((H, W), TABLE_MM, np.uint16)
    depth[40:80, 60:110] = BOX_MM
    rgb[40:80, 60:110] = (200, 40, 30)
    return rgb, depth


def clean_files() -> dict[str, bytes]:
    rgb, depth = clean_frame()
    return {
        RGB: png(rgb),
        DEPTH: png(depth),
        DEPTH_NPY: npy(depth.astype(np.float32) / 1000),
        META: mat({"intrinsic_matrix": K.matrix, "factor_depth": np.array([[1000.0]])}),
        K_JSON: json.dumps(K_FIELDS).encode(),
        MASK: png(np.full((H, W), 255, np.uint8)),
    }


def some_pixels(rng: np.random.Generator, shape: tuple[int, int] = (H, W)) -> tuple[np.ndarray, np.ndarray]:
    n = int(rng.integers(1, 50))
    return rng.integers(0, shape[0], n), rng.integers(0, shape[1], n)


def depth_float(rng: np.random.Generator, value: float) -> bytes:
    d = clean_frame()[1].astype(np.float32) / 1000
    d[some_pixels(rng)] = value
    return npy(d)


def depth_content(rng: np.random.Generator) -> tuple[str, bytes]:
    """(file name, bytes) of a depth image of the wrong kind."""
    _, d = clean_frame()
    options: list[Callable[[], tuple[str, bytes]]] = [
        lambda: (DEPTH, png((d // 4).astype(np.uint8))),  # 8-bit PNG
        lambda: (DEPTH, png(np.stack([(d // 4).astype(np.uint8)] * 3, -1))),  # RGB PNG
        lambda: (DEPTH, png(np.full_like(d, int(rng.choice([1, 65535]))))),  # 1 mm or 65.5 m everywhere
        lambda: (DEPTH, png(d > 550)),  # 1-bit
        lambda: (DEPTH, png(np.zeros_like(d))),  # all zero
        lambda: (DEPTH, png(d[: int(rng.integers(1, H)), : int(rng.integers(1, W))])),  # another size
        lambda: (DEPTH, png((d * 10).astype(np.uint16))),  # 0.1 mm given as mm
        lambda: (DEPTH_NPY, depth_float(rng, np.nan)),
        lambda: (DEPTH_NPY, depth_float(rng, np.inf)),
        lambda: (DEPTH_NPY, depth_float(rng, -1.0)),
        lambda: (DEPTH_NPY, npy(d.astype(np.complex64))),
        lambda: (DEPTH_NPY, npy(d > 550)),
        lambda: (DEPTH_NPY, npy(np.stack([d, d], -1))),
        lambda: (DEPTH_NPY, npy(np.zeros((0, 0), np.float32))),
        lambda: (DEPTH_NPY, npy(np.array(["a"] * W * H).reshape(H, W))),
        lambda: (DEPTH_NPY, npy(np.array([{"depth": 1}], dtype=object))),  # a pickle
        lambda: (DEPTH_NPY, npy(d.astype(np.float64) * float(rng.choice([1e-6, 1e6])))),
        lambda: (DEPTH_NPY, npy(np.full((H, W), np.finfo(np.float32).max, np.float32))),
    ]
    return options[int(rng.integers(len(options)))]()


def rgb_content(rng: np.random.Generator) -> bytes:
    rgb, d = clean_frame()
    options: list[Callable[[], bytes]] = [
        lambda: png(rgb[..., 0]),  # grey: expanded to RGB
        lambda: png(np.concatenate([rgb, np.full((H, W, 1), 255, np.uint8)], -1)),  # RGBA
        lambda: png(d),  # 16-bit
        lambda: png(rgb[: int(rng.integers(1, H))]),  # another size
        lambda: png(np.zeros((1, 1, 3), np.uint8)),
    ]
    return options[int(rng.integers(len(options)))]()


def meta_content(rng: np.random.Generator) -> bytes:
    k = K.matrix
    bad_k = k.copy()
    bad_k[int(rng.integers(3)), int(rng.integers(3))] = rng.choice([np.nan, np.inf, 0.0, -1.0, 1e-6, 1e9])
    factors: list[object] = [
        0.0,
        -1000.0,
        np.nan,
        np.inf,
        "mm",
        np.zeros((2, 2)),
        np.zeros((0, 0)),
        4000.0,
        1.0,
        1e9,
        np.array([[1000.0 + 1j]]),
        True,
    ]
    options: list[Callable[[], dict]] = [
        lambda: {"factor_depth": np.array([[1000.0]])},  # no intrinsic_matrix
        lambda: {"intrinsic_matrix": k},  # no factor_depth
        lambda: {"intrinsic_matrix": k, "factor_depth": factors[int(rng.integers(len(factors)))]},
        lambda: {"intrinsic_matrix": bad_k, "factor_depth": np.array([[1000.0]])},
        lambda: {"intrinsic_matrix": k[:2], "factor_depth": np.array([[1000.0]])},
        lambda: {"intrinsic_matrix": "K", "factor_depth": np.array([[1000.0]])},
        lambda: {"intrinsic_matrix": k.astype(np.complex128), "factor_depth": np.array([[1000.0]])},
        lambda: {"intrinsic_matrix": {"fx": 1.0}, "factor_depth": np.array([[1000.0]])},
    ]
    return mat(options[int(rng.integers(len(options)))]())


def json_content(rng: np.random.Generator) -> bytes:
    good = K_FIELDS
    rows = int(rng.integers(0, 4))
    values: list[object] = [None, "600", True, [1, 2], {}, -1, 0, 1e400, float("nan"), 1e-6, 2**70, 640.5]
    field = str(rng.choice(list(good)))
    options: list[Callable[[], bytes]] = [
        lambda: json.dumps([good]).encode(),
        lambda: json.dumps({**good, field: values[int(rng.integers(len(values)))]}).encode(),
        lambda: json.dumps({k: v for k, v in good.items() if k != field}).encode(),
        lambda: json.dumps({"K": K.matrix.tolist()[:rows], "width": W, "height": H}).encode(),
        lambda: json.dumps({"K": [["a"] * 3] * 3, "width": W, "height": H}).encode(),
        lambda: b"[" * 100_000,  # deeper than the parser's recursion limit
        lambda: json.dumps(good).encode("utf-16"),  # not UTF-8
        lambda: b"\xff\xfe" + bytes(rng.integers(0, 256, 64, dtype=np.uint8)),
        lambda: json.dumps(good).replace("150.0", "NaN", 1).encode(),
    ]
    return options[int(rng.integers(len(options)))]()


def mask_content(rng: np.random.Generator) -> bytes:
    options: list[Callable[[], bytes]] = [
        lambda: png(np.zeros((H, W), np.uint8)),  # empty
        lambda: png(np.full((H // 2, W), 255, np.uint8)),  # another size
        lambda: png(np.full((H, W, 3), 255, np.uint8)),  # RGB: any channel
        lambda: png(np.full((H, W), 65535, np.uint16)),  # 16-bit
    ]
    return options[int(rng.integers(len(options)))]()


def frame_case(rng: np.random.Generator) -> tuple[str, dict[str, bytes], str, str]:
    """(description, files, depth file, intrinsics file) of one corrupted frame folder."""
    files = clean_files()
    depth_file, k_file = DEPTH, str(rng.choice([META, K_JSON]))
    target = str(rng.choice([RGB, DEPTH, DEPTH_NPY, META, K_JSON, MASK]))
    if target in (DEPTH, DEPTH_NPY):
        depth_file = target
    if target == META:
        k_file = META
    if target == K_JSON:
        k_file = K_JSON
    if rng.random() < 0.5:
        files[target] = corrupt_bytes(files[target], rng)
        return f"{target} bytes", files, depth_file, k_file
    if target in (DEPTH, DEPTH_NPY):
        depth_file, files[depth_file] = depth_content(rng)
    elif target == RGB:
        files[RGB] = rgb_content(rng)
    elif target == META:
        files[META] = meta_content(rng)
    elif target == MASK:
        files[MASK] = mask_content(rng)
    else:
        files[K_JSON] = json_content(rng)
    return f"{target} content", files, depth_file, k_file


@pytest.fixture(scope="module")
def tiny_predictor() -> GraspPredictor:
    # the collision filter on: it drops most of an untrained model's grasps, but its code runs on every frame
    return GraspPredictor(fallback_model(), config=PredictorConfig())


def write_files(folder: Path, files: dict[str, bytes]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        (folder / name).write_bytes(data)
    return folder


def fail(what: str, seed: int, exc: BaseException) -> None:
    pytest.fail(f"{what} (case seed {seed}): {type(exc).__name__}: {exc}")


def case_seeds(count: int, stream: int) -> list[int]:
    return np.random.default_rng([SEED, stream]).integers(0, 2**31, count).tolist()


@pytest.mark.filterwarnings("error::RuntimeWarning")  # numpy's "invalid value": a bad value let through
def test_corrupt_frame_folders_give_a_named_error_or_grasps(tiny_predictor, tmp_path):
    outcomes = {"grasps": 0, "named error": 0}
    for seed in case_seeds(FRAME_CASES, 0):
        what, files, depth_file, k_file = frame_case(np.random.default_rng(seed))
        folder = write_files(tmp_path / str(seed), files)
        try:
            grasps = tiny_predictor.predict(folder / RGB, folder / depth_file, folder / k_file, folder / MASK)
        except EdgeGraspError:
            outcomes["named error"] += 1
            continue
        except Exception as exc:  # noqa: BLE001 - the point of the test
            fail(what, seed, exc)
        assert isinstance(grasps, GraspSet)
        assert np.isfinite(grasps.to_array()).all(), (what, seed)
        outcomes["grasps"] += 1
    assert min(outcomes.values()) > 0, outcomes  # the cases are neither all fatal nor all harmless


def test_corrupt_frame_folders_on_the_command_line_exit_0_or_2(tmp_path, capsys):
    checkpoint = save_checkpoint(tmp_path / "tiny.pt", fallback_model())
    for seed in case_seeds(CLI_CASES, 1):
        what, files, depth_file, k_file = frame_case(np.random.default_rng(seed))
        folder = write_files(tmp_path / str(seed), files)
        args = [
            "predict",
            "--rgb",
            str(folder / RGB),
            "--depth",
            str(folder / depth_file),
            "--intrinsics",
            str(folder / k_file),
            "--mask",
            str(folder / MASK),
            "--checkpoint",
            str(checkpoint),
            "--collision-thresh",
            "-1",
            "--threads",
            "1",
            "--out",
            str(folder / "out"),
        ]
        try:
            code = main(args)
        except Exception as exc:  # noqa: BLE001
            fail(what, seed, exc)
        err = capsys.readouterr().err
        assert code in (0, 2) and "Traceback" not in err, (what, seed, code, err)
        assert code == 0 or "edgegrasp predict: error:" in err, (what, seed, err)


# ---------------------------------------------------------------------------------------------- dump
def good_rows(rng: np.random.Generator, n: int = 5) -> np.ndarray:
    rows = np.zeros((n, GRASP_ARRAY_LEN), np.float32)
    rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3] = rng.uniform(size=n), 0.05, 0.02, 0.02
    rows[:, 4:13] = np.eye(3).ravel()
    rows[:, 13:16] = rng.uniform(-0.1, 0.1, (n, 3))
    rows[:, 16] = -1
    return rows


def dump_array(rng: np.random.Generator) -> bytes:
    rows = good_rows(rng)
    r = int(rng.integers(len(rows)))
    edits: list[Callable[[], object]] = [
        lambda: rows[:, :16],
        lambda: rows[0],
        lambda: rows[..., None],
        lambda: np.float32(1.0),
        lambda: np.zeros((0,), np.float32),
        lambda: np.where(np.arange(len(rows))[:, None] == r, np.nan, rows),
        lambda: np.where(np.arange(len(rows))[:, None] == r, np.inf, rows),
        lambda: rows.astype(np.complex64),
        lambda: rows.astype(str),
        lambda: np.array([{"grasps": 1}], dtype=object),  # a pickle
        lambda: rows > 0,
        lambda: np.asfortranarray(rows.astype(np.float64)),
        lambda: rows.astype(np.float16),
        lambda: rows * np.r_[1, -1, np.ones(15)].astype(np.float32),  # negative widths: clipped
        lambda: rows * np.r_[np.ones(4), 2 * np.ones(9), np.ones(4)].astype(np.float32),  # not a rotation
        lambda: np.c_[rows[:, :16], np.full(len(rows), 1e30, np.float32)],  # object id out of range
        lambda: np.c_[rows[:, :16], np.full(len(rows), 0.5, np.float32)],  # fractional object id
    ]
    value = edits[int(rng.integers(len(edits)))]()
    buf = io.BytesIO()
    if rng.random() < 0.15:
        np.savez(buf, grasps=np.asarray(value))  # an .npz under the .npy name
    else:
        np.save(buf, np.asarray(value), allow_pickle=True)
    return buf.getvalue()


def dump_info_content(rng: np.random.Generator) -> bytes:
    good = {
        "format": 2,
        "model": "edgegrasp_tiny",
        "weights_sha256": "0" * 64,
        "checkpoint": None,
        "predictor": {"top_k": 50},
        "workspace": True,
        "dataset": "/data",
        "splits": ["all"],
        "cameras": ["realsense"],
    }
    values: list[object] = [None, "x", 5, 1.5, True, [], [1, [2]], {}, {"a": {"b": None}}, ["realsense", 3]]
    key = str(rng.choice(list(good)))
    options: list[Callable[[], bytes]] = [
        lambda: json.dumps({**good, key: values[int(rng.integers(len(values)))]}).encode(),
        lambda: json.dumps(list(good)).encode(),
        lambda: json.dumps("dump").encode(),
        lambda: b"[" * 100_000,
        lambda: json.dumps(good).encode("utf-16"),
        lambda: corrupt_bytes(json.dumps(good).encode(), rng),
    ]
    return options[int(rng.integers(len(options)))]()


@pytest.fixture(scope="module")
def sample() -> GraspNetDataset:
    return GraspNetDataset(demo_sample_root(), camera=DEMO_CAMERA)


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_corrupt_dump_folders_give_a_named_error_or_grasps(tiny_predictor, sample, tmp_path):
    outcomes = {"grasps": 0, "named error": 0}
    for seed in case_seeds(DUMP_CASES, 2):
        rng = np.random.default_rng(seed)
        root = tmp_path / str(seed)
        path = root / "scene_0000" / "realsense" / "0000.npy"
        path.parent.mkdir(parents=True)
        clean = GraspSet.from_array(good_rows(rng)).save_npy(path).read_bytes()
        path.write_bytes(dump_array(rng) if rng.random() < 0.5 else corrupt_bytes(clean, rng))
        for read in (load_dump, GraspSet.load_npy):
            try:
                grasps = read(path)
            except EdgeGraspError:
                outcomes["named error"] += 1
                continue
            except Exception as exc:  # noqa: BLE001
                fail(f"{read.__qualname__} of a corrupt dump file", seed, exc)
            assert isinstance(grasps, GraspSet)
            outcomes["grasps"] += 1
        info = root / DUMP_INFO
        info.write_bytes(dump_info_content(rng))
        resume = functools.partial(dump_split, tiny_predictor, sample, root, scene_ids=[], progress=False)
        for step, call in (("read_dump_info", functools.partial(read_dump_info, info)), ("resume", resume)):
            try:
                call()
            except EdgeGraspError:
                pass
            except Exception as exc:  # noqa: BLE001
                fail(f"{step} with a corrupt {DUMP_INFO}", seed, exc)
    assert min(outcomes.values()) > 0, outcomes


def test_corrupt_dump_files_in_eval_exit_0_or_2(sample, tmp_path, capsys):
    (scene,) = sample.scenes_on_disk()
    ann = sample.ann_ids(scene)[0]
    for seed in case_seeds(EVAL_CLI_CASES, 3):
        rng = np.random.default_rng(seed)
        dump = tmp_path / str(seed)
        path = dump_path(dump, scene, DEMO_CAMERA, ann)
        path.parent.mkdir(parents=True)
        path.write_bytes(dump_array(rng))
        args = ["eval", "--dataset", str(sample.root), "--dump", str(dump), "--split", "all", "--no-progress"]
        try:
            code = main(args)
        except Exception as exc:  # noqa: BLE001
            fail("eval of a corrupt dump file", seed, exc)
        err = capsys.readouterr().err
        assert code in (0, 2) and "Traceback" not in err, (seed, code, err)
        assert code == 0 or "edgegrasp eval: error:" in err, (seed, err)


# ------------------------------------------------------------------------- output paths (issue 25)
FOLDER_FAULTS = ("a file", "under a file", "read-only")
"""What is wrong with an output folder: a file in its place, a file above it, a read-only parent."""
FILE_FAULTS = ("a folder", "under a file", "read-only")
"""What is wrong with an output file: a folder in its place, a file above it, a read-only folder."""
API_SAVERS = ("GraspSet.save_npy", "save_json")
"""Entries of ``_output_commands`` that are API calls, not command lines."""


def _blocked(tmp_path: Path, fault: str, name: str) -> Path:
    """An output path under ``tmp_path`` with ``fault`` (the blocker and the locked folder exist)."""
    if fault == "a file":
        path = tmp_path / "blocker" / name
        path.parent.mkdir(exist_ok=True)
        path.write_text("a file in the way")
        return path
    if fault == "a folder":
        path = tmp_path / "folders" / name
        path.mkdir(parents=True)
        return path
    if fault == "under a file":
        return tmp_path / "blocker_file" / name
    return tmp_path / "locked" / name


def _output_commands(tmp_path: Path, sample_root: Path, checkpoint: Path) -> list[tuple[str, str, Callable]]:
    """(name, kind, make) of every command that writes, and of the API's savers: ``make(out)`` is the
    command line for an output path (a list) or, for the API, a call that writes there."""
    frame = write_files(tmp_path / "frame", clean_files())
    (tmp_path / "watch").mkdir()
    (tmp_path / "dump_in").mkdir()
    ckpt = ["--checkpoint", str(checkpoint), "--threads", "1"]
    inputs = ["--rgb", str(frame / RGB), "--depth", str(frame / DEPTH), "--intrinsics", str(frame / K_JSON)]
    grasps = GraspSet.from_array(good_rows(np.random.default_rng(0)))
    from edgegrasp.grasp.export import save_json

    return [
        ("predict", "folder", lambda out: ["predict", *inputs, *ckpt, "--out", str(out)]),
        ("predict --watch", "folder",
         lambda out: ["predict", "--watch", str(tmp_path / "watch"), *ckpt, "--out", str(out)]),
        ("dump", "folder", lambda out: ["dump", "--dataset", str(sample_root), *ckpt, "--out", str(out)]),
        ("eval --out", "file", lambda out: ["eval", "--dataset", str(sample_root), "--dump",
                                            str(tmp_path / "dump_in"), "--out", str(out)]),
        ("eval --dump", "folder", lambda out: ["eval", "--dataset", str(sample_root), "--dump", str(out)]),
        ("synth", "folder", lambda out: ["synth", str(out), "--quiet"]),
        ("primitives", "folder", lambda out: ["primitives", str(out), "--count", "1"]),
        ("simgrasp", "folder", lambda out: ["simgrasp", "--dataset", str(sample_root), "--out", str(out)]),
        ("train", "folder", lambda out: ["train", "--dataset", str(sample_root), "--out", str(out)]),
        ("study", "folder", lambda out: ["study", "small", "--dataset", str(sample_root), "--out", str(out)]),
        ("demo", "folder", lambda out: ["demo", *ckpt, "--out", str(out)]),
        ("GraspSet.save_npy", "file", grasps.save_npy),
        ("save_json", "file", lambda out: save_json(grasps, out)),
    ]


def _run_output_case(name: str, make: Callable, out: Path, what: str, capsys) -> None:
    """A named error (CLI: exit 2, one ``error:`` line naming ``out``, no traceback), nothing else."""
    try:
        if name not in API_SAVERS:
            code = main(make(out))
            err = capsys.readouterr().err
            assert code == 2 and "Traceback" not in err, (what, code, err)
            assert "error:" in err and str(out) in err, (what, err)
            return
        with pytest.raises(EdgeGraspError) as exc:
            make(out)
        assert str(out) in str(exc.value) and ".tmp" not in str(exc.value), (what, exc.value)
    except AssertionError:
        raise
    except pytest.fail.Exception:
        raise
    except Exception as exc:  # noqa: BLE001 - the point of the test
        fail(what, 0, exc)


def test_every_command_refuses_a_bad_output_path_with_a_named_error(tmp_path, capsys, monkeypatch):
    import os
    import shutil

    sample_copy = tmp_path / "sample"
    shutil.copytree(demo_sample_root(), sample_copy)
    checkpoint = save_checkpoint(tmp_path / "tiny.pt", fallback_model())
    (tmp_path / "blocker_file").write_text("a file above the output")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    real_access = os.access  # root ignores the mode bits: report the folder read-only, as its mode says
    monkeypatch.setattr(os, "access", lambda p, mode: str(p) != str(locked) and real_access(p, mode))
    cases = 0
    try:
        for name, kind, make in _output_commands(tmp_path, sample_copy, checkpoint):
            for fault in FOLDER_FAULTS if kind == "folder" else FILE_FAULTS:
                out = _blocked(tmp_path, fault, name.replace(" ", "_").replace("-", ""))
                _run_output_case(name, make, out, f"{name} with an output that is {fault}", capsys)
                cases += 1
    finally:
        locked.chmod(0o755)
    assert not list(locked.iterdir()) and (tmp_path / "blocker_file").read_text() == "a file above the output"
    assert not list(tmp_path.rglob(".*tmp*")) and not list(tmp_path.rglob(".edgegrasp-staging-*"))
    assert cases == 13 * 3


def test_graspness_on_a_dataset_whose_cache_cannot_be_written_is_a_named_error(tmp_path, capsys, monkeypatch):
    import os
    import shutil

    root = tmp_path / "sample"
    shutil.copytree(demo_sample_root(), root)
    argv = ["graspness", "--dataset", str(root), "--split", "all", "--camera", DEMO_CAMERA, "--no-progress"]
    (root / "graspness").write_text("a file where the cache goes")
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "the graspness cache" in err and "Traceback" not in err
    (root / "graspness").unlink()
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: str(p) != str(root) and real_access(p, mode))
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "not writable" in err and "Traceback" not in err


def test_outputs_beside_unrelated_files_leave_them_and_no_staging_folder(tmp_path, capsys):
    checkpoint = save_checkpoint(tmp_path / "tiny.pt", fallback_model())
    frame = write_files(tmp_path / "frame", clean_files())
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("the user's own file")
    (out / "grasps.json.bak").write_text("another")
    args = ["predict", "--rgb", str(frame / RGB), "--depth", str(frame / DEPTH), "--intrinsics",
            str(frame / K_JSON), "--checkpoint", str(checkpoint), "--threads", "1",
            "--collision-thresh", "-1"]
    for _ in range(2):  # a first prediction, then one over it
        assert main([*args, "--out", str(out)]) == 0, capsys.readouterr().err
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(["notes.txt", "grasps.json.bak", "grasps.npy", "grasps.json", "overlay.png",
                            "scene.glb"])
    assert (out / "notes.txt").read_text() == "the user's own file"


def test_watch_restarts_answer_fixed_frames_without_their_old_errors(tiny_predictor, tmp_path):
    """Corrupt frames dropped into a watched folder, the failed ones fixed, the watcher restarted: every
    frame ends with outputs and no stale error.txt; a frame whose output name is a file is its own error."""
    from edgegrasp.predict.watch import DONE_FILE, ERROR_FILE, READY_MARKER, watch_folder

    watch_dir, out = tmp_path / "frames", tmp_path / "out"
    seeds = case_seeds(12, 4)
    for seed in seeds:
        _, files, depth_file, k_file = frame_case(np.random.default_rng(seed))
        files = {n: files[n] for n in (RGB, depth_file, k_file) if n in files}
        folder = write_files(watch_dir / f"f{seed}", files)
        (folder / READY_MARKER).touch()
    out.mkdir()
    (out / "blocked").write_text("a file where a frame's outputs go")
    write_files(watch_dir / "blocked", {RGB: clean_files()[RGB], DEPTH: clean_files()[DEPTH],
                                        K_JSON: clean_files()[K_JSON], READY_MARKER: b""})
    first = watch_folder(tiny_predictor, watch_dir, out, max_frames=len(seeds) + 1, poll_s=0.01)
    assert len(first) == len(seeds) + 1  # the watcher never died
    failed = [r.frame for r in first if r.error is not None]
    assert "blocked" in failed and 0 < len(failed) < len(first), failed
    blocked = next(r for r in first if r.frame == "blocked")
    assert blocked.error_file is None and "is a file" in blocked.error
    for name in failed:  # fix the inputs (and clear the way) and restart the watcher
        if name == "blocked":
            (out / "blocked").unlink()
        folder = watch_dir / name
        for p in folder.iterdir():
            p.unlink()
        write_files(folder, {RGB: clean_files()[RGB], DEPTH: clean_files()[DEPTH],
                             K_JSON: clean_files()[K_JSON], READY_MARKER: b""})
    again = watch_folder(tiny_predictor, watch_dir, out, max_frames=len(failed), poll_s=0.01)
    assert sorted(r.frame for r in again) == sorted(failed) and all(r.error is None for r in again)
    for folder in watch_dir.iterdir():
        assert (out / folder.name / DONE_FILE).is_file() and not (out / folder.name / ERROR_FILE).exists()
