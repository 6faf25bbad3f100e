"""Output-path checks (a file in the way, under a file, read-only); atomic writes respect the umask."""

from __future__ import annotations

import os

import pytest

from edgegrasp.errors import OutputError
from edgegrasp.utils.atomic import current_umask, write_text_atomic
from edgegrasp.utils.outputs import check_output_dir, check_output_file, output_errors
from helpers.outputs import read_only_folder


def test_output_dir_checks_create_nothing(tmp_path):
    assert check_output_dir(tmp_path / "a" / "b") == tmp_path / "a" / "b"
    assert not (tmp_path / "a").exists()
    blocker = tmp_path / "blocker"
    blocker.write_text("x")
    with pytest.raises(OutputError, match="is a file, not a folder"):
        check_output_dir(blocker, "--out")
    with pytest.raises(OutputError, match=f"cannot be created: {blocker} is a file"):
        check_output_dir(blocker / "sub" / "deeper", "--out")
    with pytest.raises(OutputError, match="is a folder; give a file name"):
        check_output_file(tmp_path, "--out")
    with pytest.raises(OutputError, match="is a file"):
        check_output_file(blocker / "r.json", "--out")


def test_read_only_folder(tmp_path, monkeypatch):
    locked = read_only_folder(tmp_path / "locked", monkeypatch)
    try:
        with pytest.raises(OutputError, match="not writable"):
            check_output_dir(locked / "new", "--out")
    finally:
        locked.chmod(0o755)


def test_write_failures_become_output_errors(tmp_path):
    with pytest.raises(OutputError, match="no space left on device"), output_errors(tmp_path / "x"):
        raise OSError(28, "No space left on device")
    with pytest.raises(OutputError, match="permission denied"), output_errors(tmp_path / "y"):
        raise PermissionError(13, "Permission denied", str(tmp_path / "y"))


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o002, 0o664), (0o077, 0o600)])
def test_atomic_writes_respect_the_umask(tmp_path, mask, mode):
    old = os.umask(mask)
    try:
        assert current_umask() == mask
        path = write_text_atomic(tmp_path / "f.txt", "hello")
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == mode
