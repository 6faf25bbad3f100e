"""Seeded random corruption of a frame's files and of a dump: a named error or a result, never a traceback.

Each case truncates a file at a random length, flips random bytes, or overwrites a random span with
random bytes, then reads it the way ``predict`` (``GraspPredictor.make_frame``, no network) and ``eval``
(``load_dump``) do. Anything but success or an :class:`~edgegrasp.errors.EdgeGraspError` fails.
"""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from edgegrasp.data.meta import write_meta
from edgegrasp.errors import EdgeGraspError
from edgegrasp.eval.runner import load_dump
from edgegrasp.grasp.grasp_set import GraspSet

CASES = 40
"""Corruptions per target (seeded): a few seconds in all."""
FRAME_FILES = ("rgb.png", "depth.png", "meta.mat", "K.json")


def corrupt(data: bytes, rng: np.random.Generator) -> bytes:
    """One of: truncate, flip bytes, overwrite a span with random bytes."""
    b = bytearray(data)
    kind = rng.integers(3)
    if kind == 0:
        return bytes(b[: rng.integers(0, len(b))])
    if kind == 1:
        for i in rng.integers(0, len(b), rng.integers(1, 16)):
            b[i] ^= 1 << int(rng.integers(8))
        return bytes(b)
    start = int(rng.integers(0, len(b)))
    span = int(rng.integers(1, 64))
    b[start:start + span] = rng.integers(0, 256, min(span, len(b) - start), dtype=np.uint8).tobytes()
    return bytes(b)


@pytest.fixture()
def frame_files(small_frame, tmp_path):
    Image.fromarray(small_frame.rgb).save(tmp_path / "rgb.png")
    Image.fromarray(small_frame.depth_mm).save(tmp_path / "depth.png")
    write_meta(tmp_path / "meta.mat", {}, small_frame.intrinsics.matrix)
    small_frame.intrinsics.to_json(tmp_path / "K.json")
    return tmp_path


@pytest.mark.filterwarnings("error::RuntimeWarning")  # numpy's "invalid value": a value let through
@pytest.mark.parametrize("target", FRAME_FILES)
def test_corrupt_frame_files_give_named_errors(predictor, frame_files, target):
    original = (frame_files / target).read_bytes()
    intrinsics = "K.json" if target == "K.json" else "meta.mat"
    for seed in range(CASES):
        (frame_files / target).write_bytes(corrupt(original, np.random.default_rng(seed)))
        try:
            predictor.make_frame(frame_files / "rgb.png", frame_files / "depth.png", frame_files / intrinsics)
        except EdgeGraspError:
            pass
        except Exception as exc:  # noqa: BLE001 - the point of the test
            pytest.fail(f"{target}, seed {seed}: {type(exc).__name__}: {exc}")


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_corrupt_dump_files_give_named_errors(tmp_path):
    rng = np.random.default_rng(0)
    rows = np.zeros((5, 17), np.float32)
    rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3] = rng.uniform(size=5), 0.05, 0.02, 0.02
    rows[:, 4:13] = np.eye(3).ravel()
    rows[:, 13:16] = rng.uniform(-0.1, 0.1, (5, 3))
    path = GraspSet.from_array(rows).save_npy(tmp_path / "0000.npy")
    original = path.read_bytes()
    for seed in range(CASES):
        path.write_bytes(corrupt(original, np.random.default_rng(seed)))
        for read in (load_dump, GraspSet.load_npy):
            try:
                read(path)
            except EdgeGraspError:
                pass
            except Exception as exc:  # noqa: BLE001 - the point of the test
                pytest.fail(f"{read.__qualname__}, seed {seed}: {type(exc).__name__}: {exc}")
