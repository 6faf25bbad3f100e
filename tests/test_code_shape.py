"""Code shape (issue 23's floor): no function of the package is longer than
:data:`MAX_FUNCTION_LINES` unless its docstring says why in a line that starts with
:data:`LONG_REASON_PREFIX`."""

from __future__ import annotations

import ast
from pathlib import Path

import edgegrasp

PACKAGE = Path(edgegrasp.__file__).resolve().parent
MAX_FUNCTION_LINES = 60
"""Longest function (``def`` line to last line, docstring included) allowed without a stated reason."""
LONG_REASON_PREFIX = "Long because"
"""A docstring line starting with this states why a function is longer than the limit."""


def _long_functions(source: str, filename: str) -> list[tuple[str, int]]:
    long = []
    for node in ast.walk(ast.parse(source, filename=filename)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            length = node.end_lineno - node.lineno + 1
            doc = ast.get_docstring(node) or ""
            has_reason = any(line.strip().startswith(LONG_REASON_PREFIX) for line in doc.splitlines())
            if length > MAX_FUNCTION_LINES and not has_reason:
                long.append((node.name, length))
    return long


def test_the_length_rule_sees_a_long_function_and_its_reason():
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES))
    assert _long_functions(f"def f():\n{body}\n", "f.py") == [("f", MAX_FUNCTION_LINES + 1)]
    reasoned = f'def f():\n    """{LONG_REASON_PREFIX} it is a table."""\n{body}\n'
    assert _long_functions(reasoned, "f.py") == []
    short = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES - 1))
    assert _long_functions(f"def f():\n{short}\n", "f.py") == []


def test_no_function_is_longer_than_the_limit_without_a_reason():
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for name, length in _long_functions(path.read_text(encoding="utf-8"), str(path)):
            offenders.append(f"{path.relative_to(PACKAGE)}:{name} ({length} lines)")
    assert not offenders, f"functions over {MAX_FUNCTION_LINES} lines without a reason: {offenders}"
