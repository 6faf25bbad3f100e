"""Layers point one way: the library never imports the command line (``edgegrasp.cli``), and nothing
below prediction (``edgegrasp.predict``: the network, grasp geometry, the data format, labels, the metric,
the data engine, the base) imports it (the layers whiteboard's Predict part and its "never" arrows)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import edgegrasp

PACKAGE = Path(edgegrasp.__file__).resolve().parent
CLI_NAME = re.compile(r"edgegrasp\.cli(?![A-Za-z0-9_])")
"""``edgegrasp.cli`` or ``edgegrasp.cli.main``, not ``edgegrasp.client``."""
PREDICT = "edgegrasp.predict"
"""The Predict layer: one package (frame → grasps → files)."""
BELOW_PREDICT = ("models", "grasp", "geometry", "data", "labels", "eval", "synth", "utils", "errors.py")
"""Parts of the package that prediction builds on, so that none of them may import it."""
OLD_PREDICT_MODULES = ("predictor.py", "predictor_config.py", "prediction_outputs.py", "dump.py", "demo.py")
"""The root modules that became ``edgegrasp/predict/``."""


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


def _names_predict(name: str) -> bool:
    return name == PREDICT or name.startswith(PREDICT + ".")


def test_nothing_below_predict_imports_it():
    offenders = {
        str(p.relative_to(PACKAGE)): sorted(n for n in _imports(p) if _names_predict(n))
        for part in BELOW_PREDICT
        for p in ([PACKAGE / part] if part.endswith(".py") else sorted((PACKAGE / part).rglob("*.py")))
    }
    assert all((PACKAGE / part).exists() for part in BELOW_PREDICT)
    assert not {k: v for k, v in offenders.items() if v}


def test_predict_is_one_package():
    assert (PACKAGE / "predict" / "__init__.py").is_file()
    assert not [name for name in OLD_PREDICT_MODULES if (PACKAGE / name).exists()]
    assert not (PACKAGE / "cli" / "watch.py").exists()  # the watch loop is prediction: predict/watch.py
