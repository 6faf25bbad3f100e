"""Ship a pretrained image encoder (``edgegrasp pretrain train``'s ``image_encoder.pt``) with the package,
as ``edgegrasp/assets/encoders/NAME.pt``, so that any installation's config can name it
``model.image.pretrained=edgegrasp:NAME``.

    python scripts/ship_encoder.py RUN/image_encoder.pt --name encoder_small_plane [--data-note TEXT]

The file is checked (kind, format; it must build into the model it was pretrained for, loading strictly),
its provenance is added (the source path and SHA-256; the pretraining's step, metrics and code version are
already in it), and it must stay within the package budget. Written atomically; an existing name is
replaced only with ``--replace``.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import torch

from edgegrasp.models.image_checkpoint import (
    IMAGE_CHECKPOINT_SUFFIX,
    SHIPPED_ENCODER_PREFIX,
    read_image_checkpoint,
    shipped_encoder_dir,
)
from edgegrasp.utils.atomic import atomic_write

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling script's file hash, not a copy
from ship_checkpoint import sha256  # noqa: E402

MAX_BYTES = 12_000_000
"""Size budget of one shipped encoder (the `small` ViT + its Graspable Head is about 8.5 MB)."""
NAME_PATTERN = re.compile(r"^[a-z0-9][a-z0-9_]*$")
"""Shipped names: lower-case letters, digits and underscores (they become a file name and a config value)."""


def ship(source: Path, name: str, dest_dir: Path | None = None, data_note: str | None = None,
         replace: bool = False) -> dict:
    if not NAME_PATTERN.match(name):
        raise SystemExit(f"--name {name!r}: use lower-case letters, digits and underscores")
    payload = read_image_checkpoint(source)
    dest = (dest_dir or shipped_encoder_dir()) / (name + IMAGE_CHECKPOINT_SUFFIX)
    if dest.exists() and not replace:
        raise SystemExit(f"{dest} exists (pass --replace to ship over it)")
    payload["provenance"] = {"source": str(source), "source_sha256": sha256(source)}
    if data_note:
        payload["provenance"]["data"] = data_note
    dest.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(dest, "wb") as f:
        torch.save(payload, f)
    size = dest.stat().st_size
    if size > MAX_BYTES:
        dest.unlink()
        raise SystemExit(f"{dest}: {size} bytes, over the budget of {MAX_BYTES}; not shipped")
    read_image_checkpoint(dest)  # reads back as an encoder file
    return {"name": SHIPPED_ENCODER_PREFIX + name, "dest": str(dest), "bytes": size, "sha256": sha256(dest),
            "step": payload.get("step"), "channels": payload["input"]["image_channels"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("source", type=Path, help="RUN/image_encoder.pt of `edgegrasp pretrain train`")
    parser.add_argument("--name", required=True, help="shipped name: edgegrasp:NAME")
    parser.add_argument("--dest-dir", type=Path, default=None, help="default: the package's assets/encoders")
    parser.add_argument("--data-note", help="what it was pretrained on, stored in the provenance")
    parser.add_argument("--replace", action="store_true", help="ship over an existing name")
    args = parser.parse_args()
    print(json.dumps(ship(args.source, args.name, args.dest_dir, args.data_note, args.replace), indent=1))


if __name__ == "__main__":
    main()
