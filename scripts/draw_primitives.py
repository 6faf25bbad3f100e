"""Draw each family of ``edgegrasp primitives`` as it comes out of its seeded generator (a PNG).

    python scripts/draw_primitives.py --seed 0 --draws 2 --out docs/images/primitives_families.png

Row r, column k: the r-th draw of family k (drawn row by row from one generator, so a column shows the
spread of one family's sizes; these are not the files ``write_primitives`` makes); titles give extents.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib
import numpy as np

from edgegrasp.synth.primitives import FAMILIES, make_primitive

LIGHT = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
"""Direction of the one light that shades the faces (camera frame of the plot)."""
HALF_RANGE_CM = 8.0
"""Every subplot spans ± this many cm on each axis, so sizes compare across the sheet."""


def draw(seed: int, draws: int, out: Path) -> Path:
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    rng = np.random.default_rng(seed)
    fig = plt.figure(figsize=(1.5 * len(FAMILIES), 3.2 * draws))
    for row in range(draws):
        for k, family in enumerate(FAMILIES):
            mesh, _ = make_primitive(family, rng)
            ax = fig.add_subplot(draws, len(FAMILIES), row * len(FAMILIES) + k + 1, projection="3d")
            shade = 0.35 + 0.65 * np.clip(mesh.face_normals @ LIGHT, 0, 1)
            colors = np.c_[np.outer(shade, [0.35, 0.55, 0.85]), np.ones(len(shade))]
            faces_cm = mesh.vertices[mesh.faces] * 100
            ax.add_collection3d(Poly3DCollection(faces_cm, facecolors=colors, linewidths=0))
            for setter in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
                setter(-HALF_RANGE_CM, HALF_RANGE_CM)
            ax.set_box_aspect((1, 1, 1))
            ax.view_init(elev=25, azim=-60)
            ax.set_axis_off()
            e = sorted(mesh.extents * 100)
            ax.set_title(f"{family}\n{e[0]:.1f}×{e[1]:.1f}×{e[2]:.1f} cm", fontsize=8)
    title = f"edgegrasp primitives families, seed {seed}: {draws} draws each (axes ±{HALF_RANGE_CM:g} cm)"
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--draws", type=int, default=2, help="rows: draws of each family")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    print(f"wrote {draw(args.seed, args.draws, args.out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
