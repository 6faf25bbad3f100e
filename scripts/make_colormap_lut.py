"""Write the score colour map's lookup table shipped with the package
(``src/edgegrasp/assets/colormaps/plasma_rgb.npy``), so that drawing scores needs no matplotlib import.

    python scripts/make_colormap_lut.py [--check]

The table is matplotlib's ``plasma`` colour map (by Stéfan van der Walt and Nathaniel Smith, released
under CC0 — public domain — so it may be shipped as data): its 256 RGB entries as float64, exactly
matplotlib's own values. ``edgegrasp.viz.overlay.score_colors`` indexes it the way matplotlib's
``Colormap.__call__`` does. Run once; ``--check`` only compares the shipped file with matplotlib.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from matplotlib import colormaps

REPO = Path(__file__).resolve().parents[1]
NAME = "plasma"
DEST = REPO / "src" / "edgegrasp" / "assets" / "colormaps" / f"{NAME}_rgb.npy"


def lut(name: str = NAME) -> np.ndarray:
    """(N, 3) float64 RGB entries of a matplotlib colour map (integer indexing returns them unchanged)."""
    cmap = colormaps[name]
    return np.ascontiguousarray(cmap(np.arange(cmap.N))[:, :3], dtype=np.float64)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare the shipped file, write nothing")
    args = parser.parse_args(argv)
    table = lut()
    if args.check:
        same = DEST.is_file() and np.array_equal(np.load(DEST), table)
        print(f"{DEST}: {'matches' if same else 'DIFFERS from'} matplotlib's {NAME}")
        return 0 if same else 1
    DEST.parent.mkdir(parents=True, exist_ok=True)
    np.save(DEST, table)
    print(f"wrote {DEST} ({table.shape[0]} × 3 float64)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
