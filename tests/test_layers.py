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
BELOW_PREDICT = ("models", "grasp", "geometry", "data", "labels", "eval", "synth", "runtime", "utils",
                 "errors.py")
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


RUNTIME_MAY_IMPORT = ("edgegrasp.errors", "edgegrasp.utils", "edgegrasp.runtime")
"""The runtime layer (work items, pools, signals) sits on the base only."""


def _package_imports(path: Path) -> set[str]:
    return {n for n in _imports(path) if n == "edgegrasp" or n.startswith("edgegrasp.")}


def test_runtime_is_a_low_layer():
    """``edgegrasp/runtime/`` is used by every job (synth, graspness, eval, dump, train, study) and
    imports nothing of the package but ``errors`` and ``utils``; the base does not import it."""
    offenders = {
        str(p.relative_to(PACKAGE)): sorted(n for n in _package_imports(p)
                                            if not n.startswith(RUNTIME_MAY_IMPORT))
        for p in sorted((PACKAGE / "runtime").rglob("*.py"))
    }
    assert (PACKAGE / "runtime" / "items.py").is_file() and (PACKAGE / "runtime" / "signals.py").is_file()
    assert not {k: v for k, v in offenders.items() if v}
    base = [PACKAGE / "errors.py", *sorted((PACKAGE / "utils").rglob("*.py"))]
    assert not [str(p) for p in base if any(n.startswith("edgegrasp.runtime") for n in _imports(p))]


def test_no_job_starts_its_own_processes_or_signal_handlers():
    """Process pools, child processes and SIGINT / SIGTERM handlers live in ``edgegrasp.runtime`` only."""
    pools = re.compile(r"ProcessPoolExecutor|multiprocessing\.Pool\(|get_context\(|signal\.signal\(")
    offenders = [
        str(p.relative_to(PACKAGE))
        for p in PACKAGE.rglob("*.py")
        if "runtime" not in p.relative_to(PACKAGE).parts and pools.search(p.read_text(encoding="utf-8"))
    ]
    assert not offenders
