"""Score a synthetic dataset's ground-truth grasps (and random poses) with graspnetAPI's own evaluator.

    EDGEGRASP_ORACLE_PYTHON=/work/gn_oracle_venv/bin/python \\
        python benchmarks/synth_oracle_ap.py ROOT --scenes 0-1 [--max-grasps 1000] [--out result.json]

Uses the oracle tools (``EDGEGRASP_ORACLE_TOOLS``, default ``<repo>/../shared/tools/graspnet_oracle``):
``make_label_dump.py`` builds per-frame dumps from the labels exactly as graspnetAPI's ``loadGrasp``
does (μ ≤ 0.4, scene-collision-free), or random poses at model points (``--mode random``), and
``graspnet_oracle.py`` runs graspnetAPI's ``eval_grasp`` on them (poses from the XML annotations, as
``eval_scene`` reads them; the dex-net models from the dataset's ``textured.obj`` / ``textured.sdf``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_TOOLS = REPO.parent / "shared" / "tools" / "graspnet_oracle"


def oracle_paths() -> tuple[str, Path]:
    python = os.environ.get("EDGEGRASP_ORACLE_PYTHON")
    if not python:
        raise SystemExit("set EDGEGRASP_ORACLE_PYTHON to an interpreter with graspnetAPI")
    tools = Path(os.environ.get("EDGEGRASP_ORACLE_TOOLS", DEFAULT_TOOLS))
    if not (tools / "graspnet_oracle.py").is_file():
        raise SystemExit(f"oracle tools not found in {tools} (set EDGEGRASP_ORACLE_TOOLS)")
    return python, tools


def score(
    root: Path,
    scenes: str,
    mode: str,
    max_grasps: int,
    work: Path,
    camera: str = "realsense",
    anns: str | None = None,
) -> dict:
    """Dump ``mode`` grasps ("label" or "random") for ``scenes``: oracle summary (AP, %) and per-scene AP.

    ``anns`` (e.g. '0,8') limits the scored frames of every scene.
    """
    python, tools = oracle_paths()
    dump, result = work / f"dump_{mode}", work / f"result_{mode}.json"
    env = {**os.environ, "GN_ORACLE_CACHE": str(work / "dexnet_cache")}
    subprocess.run(
        [
            python,
            str(tools / "make_label_dump.py"),
            "--root",
            str(root),
            "--out",
            str(dump),
            "--scenes",
            scenes,
            "--mode",
            mode,
            "--max-grasps",
            str(max_grasps),
        ],
        check=True,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    subprocess.run(
        [
            python,
            str(tools / "graspnet_oracle.py"),
            "--root",
            str(root),
            "--dump",
            str(dump),
            "--camera",
            camera,
            "--scenes",
            scenes,
            "--poses",
            "xml",
            "--out",
            str(result),
            "--quiet",
            *(["--anns", anns] if anns else []),
        ],
        check=True,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    data = json.loads(result.read_text())
    return {**data["summary"], "scenes": data["scenes"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("root", type=Path)
    ap.add_argument("--scenes", default="0", help="scene ids, e.g. '0,1' or '95-99'")
    ap.add_argument("--anns", help="frames to score in every scene, e.g. '0,8' (default: all)")
    ap.add_argument("--max-grasps", type=int, default=1000, help="grasps per frame in each dump")
    ap.add_argument("--out", type=Path, help="write both summaries as JSON")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        results = {
            mode: score(args.root, args.scenes, mode, args.max_grasps, Path(tmp), anns=args.anns)
            for mode in ("label", "random")
        }
    for mode, s in results.items():
        print(f"{mode:7s} AP {s['AP']:6.2f}  AP0.8 {s['AP0.8']:6.2f}  AP0.4 {s['AP0.4']:6.2f}")
        print(f"        per scene: {json.dumps(s['scenes'])}")
    if args.out:
        args.out.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    sys.exit(main())
