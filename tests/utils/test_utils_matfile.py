"""Corrupt ``.mat`` files are refused with a named error before scipy's reader can crash the process."""

from __future__ import annotations

import io
import struct
import subprocess
import sys

import numpy as np
import pytest
import scipy.io

from edgegrasp.data.meta import write_meta
from edgegrasp.errors import DatasetError
from edgegrasp.utils.matfile import load_mat

HEADER = 128
FLAGS_AT = HEADER + 8  # the first variable's flags sub-element tag


def meta_bytes(tmp_path) -> bytes:
    k = np.array([[600.0, 0, 320], [0, 600, 240], [0, 0, 1]])
    return write_meta(tmp_path / "meta.mat", {3: np.eye(4)}, k).read_bytes()


def with_word(data: bytes, offset: int, value: int) -> bytes:
    return data[:offset] + struct.pack("<I", value) + data[offset + 4:]


CORRUPTIONS = {
    "flags claim 512 kB": lambda b: with_word(b, FLAGS_AT + 4, 524296),  # scipy: segmentation fault
    "complex flag without an imaginary part": lambda b: with_word(b, FLAGS_AT + 8, 0x0807),  # segfault
    "unknown data type": lambda b: with_word(b, FLAGS_AT + 8 + 16 + 16, 137),
    "variable runs past the file": lambda b: with_word(b, HEADER + 4, 1 << 20),
}


@pytest.mark.parametrize("name", sorted(CORRUPTIONS))
def test_corrupt_mat_is_a_named_error_not_a_crash(tmp_path, name):
    bad = tmp_path / "bad.mat"
    bad.write_bytes(CORRUPTIONS[name](meta_bytes(tmp_path)))
    code = ("from edgegrasp.data.meta import read_meta\nfrom edgegrasp.errors import DatasetError\n"
            f"try:\n    read_meta({str(bad)!r})\nexcept DatasetError as exc:\n    print('named:', exc)\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, f"crashed with {run.returncode}: {run.stderr[-500:]}"
    assert "named:" in run.stdout and "bad.mat" in run.stdout


def test_valid_files_of_every_kind_still_load(tmp_path):
    content = {"a": np.arange(10), "s": {"x": 1, "y": "héllo"}, "e": np.zeros((0, 3)),
               "z": np.array([1 + 2j]), "c": np.array([np.arange(3), "ab"], dtype=object),
               "b": np.array([True, False]), "u": "ünï"}
    for compress in (False, True):
        buffer = io.BytesIO()
        scipy.io.savemat(buffer, content, do_compression=compress)
        (tmp_path / "x.mat").write_bytes(buffer.getvalue())
        assert set(content) <= set(load_mat(tmp_path / "x.mat"))
    buffer = io.BytesIO()
    scipy.io.savemat(buffer, {"a": np.arange(3.0)}, format="4")
    (tmp_path / "v4.mat").write_bytes(buffer.getvalue())
    assert "a" in load_mat(tmp_path / "v4.mat")
    (tmp_path / "meta.mat").write_bytes(meta_bytes(tmp_path))
    assert "intrinsic_matrix" in load_mat(tmp_path / "meta.mat")
    (tmp_path / "text.mat").write_text("not a mat file")
    with pytest.raises(DatasetError, match="text.mat"):
        load_mat(tmp_path / "text.mat")
