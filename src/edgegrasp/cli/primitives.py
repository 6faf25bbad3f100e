"""``edgegrasp primitives OUT_DIR``: a folder of procedural training objects for ``synth``.

Example::

    edgegrasp primitives /data/prims --count 40 --seed 0
    edgegrasp synth /data/synth_prim --preset small --household-dir /data/prims --scene-range 0:60
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

from edgegrasp.synth.primitives import FAMILIES, SPLITS, write_primitives
from edgegrasp.utils.outputs import check_output_dir, output_errors

HELP = "write procedural primitive meshes (a --household-dir / --mesh-dir for synth)"
DESCRIPTION = (
    "Boxes, cylinders, prisms, frustums, capsules, ellipsoids, tori, wedges, irregular convex hulls and "
    "two-box blocks of random gripper-sized proportions, as OUT_DIR/<split>/prim_NNN_<family>.obj with "
    "OUT_DIR/primitives.json (each object's family and parameters, metres). Seeded: the same arguments "
    "write the same files."
)


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("primitives", help=HELP, description=DESCRIPTION)
    p.add_argument("out_dir", type=Path, help="folder to write (created)")
    p.add_argument("--count", type=int, default=40, help="objects to write (default 40)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sizes (default 0)")
    p.add_argument("--split", choices=SPLITS, default="seen",
                   help="the split folder they go into, as synth reads it (default seen: training objects)")
    p.add_argument("--families", default=",".join(FAMILIES),
                   help=f"comma-separated families, dealt round-robin (default all: {','.join(FAMILIES)})")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    families = tuple(f.strip() for f in args.families.split(",") if f.strip())
    out = check_output_dir(args.out_dir, "the primitives folder")
    with output_errors(out):
        made = write_primitives(out, args.count, args.seed, args.split, families)
    counts = Counter(p.family for p in made)
    print(f"primitives: {len(made)} objects in {out / args.split} ("
          + ", ".join(f"{n} {f}" for f, n in counts.items()) + f"); parameters in {out / 'primitives.json'}")
    return 0
