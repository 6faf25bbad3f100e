"""Install a trained checkpoint as the package's default (``assets/checkpoints/edgegrasp_small.pt``).

    python scripts/ship_checkpoint.py RUN/checkpoints/last.pt [--dest PATH] [--allow-model NAME]
        [--data-note TEXT] [--depth-preference R]

A training checkpoint (``edgegrasp train``) also holds the optimiser, scheduler and RNG states (Adam
alone doubles the size); the shipped file keeps only what inference needs — the resolved model config
and the weights (``edgegrasp.models.checkpoint`` layout, with the shipping code's git SHA) — plus
provenance: the training config, the train state (epoch, step), the source file, its SHA-256 and the
git SHA of the code that trained it; and the decode it is meant to be used with (``--depth-preference``,
stored as ``predictor_defaults``: what a predictor given no ``--depth-preference`` uses for this file;
the source's own entry is kept when none is given). The model is rebuilt from the result and
checked to load strictly, and the file must stay within the package budget.
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

from edgegrasp.models.checkpoint import (
    CODE_VERSION_KEY,
    RESERVED_KEYS,
    load_checkpoint,
    model_from_checkpoint,
    read_checkpoint,
    save_checkpoint,
)
from edgegrasp.predict.config import PREDICTOR_DEFAULTS_KEY, check_recommended

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DEST = REPO / "src" / "edgegrasp" / "assets" / "checkpoints" / "edgegrasp_small.pt"
SHIPPED_MODEL = "edgegrasp_small"
"""The registry model the default checkpoint must be (``--allow-model`` to ship another)."""
MAX_BYTES = 25_000_000
"""Size budget of the shipped checkpoint (issue 6: ≤ 25 MB)."""
PROVENANCE_KEYS = ("train_config", "state")
"""Training-checkpoint entries kept for provenance (small); everything else but the model is dropped."""
HASH_CHUNK = 1 << 20


def sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(HASH_CHUNK), b""):
            digest.update(block)
    return digest.hexdigest()


def ship(source: Path, dest: Path, model_name: str = SHIPPED_MODEL, data_note: str | None = None,
         depth_preference: float | None = None) -> dict:
    payload = read_checkpoint(source)
    model = model_from_checkpoint(payload)
    name = f"{model.cfg.variant}_{model.cfg.size}"
    if name != model_name:
        raise SystemExit(f"{source} holds {name}, not {model_name} (pass --allow-model {name} to ship it)")
    extra = {key: payload[key] for key in PROVENANCE_KEYS if key in payload}
    extra["provenance"] = {"source": str(source), "source_sha256": sha256(source),
                           "source_code_version": payload.get(CODE_VERSION_KEY)}  # the training code's
    if data_note:
        extra["provenance"]["data"] = data_note  # what it was trained on (licences of third-party meshes)
    recommended = check_recommended(payload.get(PREDICTOR_DEFAULTS_KEY), str(source))
    if depth_preference is not None:
        recommended = check_recommended({**recommended, "depth_preference": depth_preference},
                                        "--depth-preference")
    if recommended:
        extra[PREDICTOR_DEFAULTS_KEY] = recommended
    save_checkpoint(dest, model, extra=extra)
    load_checkpoint(dest)  # strict reload: the file is self-contained
    size = dest.stat().st_size
    if size > MAX_BYTES:
        dest.unlink()
        raise SystemExit(f"{dest}: {size} bytes, over the budget of {MAX_BYTES}; not shipped")
    return {"model": name, "dest": str(dest), "bytes": size, "kept": sorted(extra),
            "dropped": sorted(set(payload) - set(extra) - {*RESERVED_KEYS, CODE_VERSION_KEY})}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("source", type=Path, help="training checkpoint (RUN/checkpoints/last.pt, ...)")
    parser.add_argument("--dest", type=Path, default=DEFAULT_DEST, help=f"default: {DEFAULT_DEST}")
    parser.add_argument("--allow-model", default=SHIPPED_MODEL,
                        help=f"model to expect (default {SHIPPED_MODEL})")
    parser.add_argument("--data-note", help="what the model was trained on, stored in the provenance")
    parser.add_argument("--depth-preference", type=float, default=None, metavar="R",
                        help="the decode this model is meant for: what predictors use when given none "
                             "(default: the source's own recommendation, else none)")
    args = parser.parse_args()
    print(json.dumps(ship(args.source, args.dest, args.allow_model, args.data_note, args.depth_preference),
                     indent=1))


if __name__ == "__main__":
    main()
