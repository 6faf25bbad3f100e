"""``read_json``: one reader for every JSON file, a named error naming the file for each way it is bad."""

from __future__ import annotations

import json

import pytest

from edgegrasp.errors import DatasetError, InputError, OutputError
from edgegrasp.utils.jsonfile import read_json


def test_reads_an_object_and_checks_the_top_level_type(tmp_path):
    path = tmp_path / "a.json"
    path.write_text(json.dumps({"x": [1, 2]}))
    assert read_json(path, "a thing") == {"x": [1, 2]}
    path.write_text("[1, 2]")
    assert read_json(path, "a list", expected=list) == [1, 2]
    with pytest.raises(InputError, match=r"a.json: expected a thing, got a list \(JSON array\)"):
        read_json(path, "a thing")


@pytest.mark.parametrize(
    "content, words",
    [
        (b"{oops", "not valid JSON"),
        (b"", "not valid JSON"),
        (json.dumps({"a": 1}).encode("utf-16"), "not UTF-8"),
        (b"[" * 100_000, "nest too deep"),  # json raised RecursionError
        (b'"text"', r"got a str \(JSON string\)"),
        (b"null", r"got a NoneType \(JSON null\)"),
    ],
)
def test_bad_files_are_the_callers_error_naming_the_file(tmp_path, content, words):
    path = tmp_path / "bad.json"
    path.write_bytes(content)
    with pytest.raises(OutputError, match=f"bad.json.*{words}.*; fix it"):
        read_json(path, "an object", error=OutputError, hint="fix it")


def test_missing_file_and_a_folder(tmp_path):
    with pytest.raises(DatasetError, match="file not found: .*absent.json") as info:
        read_json(tmp_path / "absent.json", "an object")
    assert isinstance(info.value, FileNotFoundError)
    (tmp_path / "folder.json").mkdir()
    with pytest.raises(InputError, match="folder.json: cannot be read as an object"):
        read_json(tmp_path / "folder.json", "an object")
