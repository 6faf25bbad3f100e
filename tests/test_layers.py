"""Layers point one way: the library never imports the command line (``edgegrasp.cli``)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import edgegrasp

PACKAGE = Path(edgegrasp.__file__).resolve().parent
CLI_NAME = re.compile(r"edgegrasp\.cli(?![A-Za-z0-9_])")
"""``edgegrasp.cli`` or ``edgegrasp.cli.main``, not ``edgegrasp.client``."""


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return names


def test_no_library_module_imports_the_cli():
    offenders = {
        str(p.relative_to(PACKAGE)): sorted(n for n in _imports(p) if n == "edgegrasp.cli" or
                                            n.startswith("edgegrasp.cli."))
        for p in PACKAGE.rglob("*.py")
        if "cli" not in p.relative_to(PACKAGE).parts
    }
    assert not {k: v for k, v in offenders.items() if v}


def test_no_library_module_names_the_cli_even_in_a_string():
    """An ``edgegrasp.cli`` in a string (``python -m edgegrasp.cli.main`` run as a child, say) is a
    dependency on the command line that no import shows; the library calls typed functions instead."""
    offenders = [
        str(p.relative_to(PACKAGE))
        for p in PACKAGE.rglob("*.py")
        if "cli" not in p.relative_to(PACKAGE).parts and CLI_NAME.search(p.read_text(encoding="utf-8"))
    ]
    assert not offenders


def test_the_cli_name_pattern():
    assert CLI_NAME.search("python -m edgegrasp.cli.main") and CLI_NAME.search("import edgegrasp.cli")
    assert not CLI_NAME.search("from edgegrasp.client import GraspClient")
