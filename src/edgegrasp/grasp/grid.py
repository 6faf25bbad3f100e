"""The grasp grid: the one (view, in-plane angle, depth) lattice and largest opening of the project.

GraspNet-1Billion labels every grasp point on 300 approach views × 12 in-plane angles × 4 depths, with
widths up to the gripper's 0.10 m opening (reference B.3). The same grid is what the network's heads
predict on (GSNet's 300-view approach head, 12 × 4 score/width bins), what the label generator writes
(:mod:`edgegrasp.labels.antipodal`), what the label reader accepts (:mod:`edgegrasp.data.grasp_labels`)
and what the evaluator clips widths to (:mod:`edgegrasp.eval.protocol`). Each of them takes its numbers
from a :class:`GraspGrid` and checks, when it is built, that its grid is :data:`GRASPNET_GRID`, the grid
of the label files: a mismatch is one :class:`GridMismatchError` at construction, not a shape error
deep in training or evaluation.

Widths are regressed, not binned (the label stores the width of each (view, angle, depth) entry); the
grid holds their upper bound only.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from edgegrasp.errors import ConfigError, InputError
from edgegrasp.geometry.views import grasp_views
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER

GRASPNET_NUM_VIEWS = 300
"""Approach views (Fibonacci lattice, ``approach = -grasp_views()[v]``)."""
GRASPNET_NUM_ANGLES = 12
"""In-plane angles ``a·π/12``, a = 0 … 11."""
GRASPNET_DEPTHS = (0.01, 0.02, 0.03, 0.04)
"""Approach depths, m."""
GRASPNET_MAX_WIDTH = GRASPNET_GRIPPER.max_width
"""Largest opening of GraspNet's gripper (0.10 m, ``configs/gripper/graspnet.yaml``): label widths above
it collide, predicted and evaluated widths are clipped to it."""
PAPER_DEPTH_PREFERENCE = 1.0
"""Decode each seed to its highest-scoring (angle, depth) bin of the grid, as GSNet and the paper do
(``PredictorConfig.depth_preference``; below it, a deeper bin scoring at least that share of the best)."""
DEPTH_TOL = 1e-9
"""Two grids' depths agree to this, m (depths built as ``min + j·step`` round differently)."""


class GridMismatchError(InputError):
    """Two components that must share the grasp grid were given different ones."""


@dataclass(frozen=True)
class GraspGrid:
    """A (view, angle, depth) grasp lattice and the largest opening.

    Attributes:
        num_views: V approach views on the Fibonacci sphere.
        num_angles: A in-plane angles over [0, π), bin a ↦ a·π/A.
        depths: D approach depths, m, ascending.
        max_width: largest opening, m.
    """

    num_views: int = GRASPNET_NUM_VIEWS
    num_angles: int = GRASPNET_NUM_ANGLES
    depths: tuple[float, ...] = GRASPNET_DEPTHS
    max_width: float = GRASPNET_MAX_WIDTH

    def __post_init__(self) -> None:
        object.__setattr__(self, "depths", tuple(float(d) for d in self.depths))
        if self.num_views < 1 or self.num_angles < 1:
            raise ConfigError(f"GraspGrid: num_views and num_angles must be ≥ 1, got {self.num_views}, "
                             f"{self.num_angles}")
        d = self.depths
        if not d or d[0] <= 0 or any(b <= a for a, b in zip(d, d[1:])):
            raise ConfigError(f"GraspGrid.depths must be positive and ascending, got {d}")
        if not self.max_width > 0:
            raise ConfigError(f"GraspGrid.max_width must be > 0 m, got {self.max_width}")

    @property
    def num_depths(self) -> int:
        return len(self.depths)

    @property
    def shape(self) -> tuple[int, int, int]:
        """(V, A, D) of a label array per grasp point."""
        return self.num_views, self.num_angles, self.num_depths

    def angles(self) -> np.ndarray:
        """(A,) in-plane angles of the bins, radians: a·π/A."""
        return np.arange(self.num_angles) * np.pi / self.num_angles

    def depth_bins(self) -> np.ndarray:
        """(D,) approach depths, m."""
        return np.asarray(self.depths, dtype=np.float64)

    def views(self) -> np.ndarray:
        """(V, 3) the view directions (read-only; ``approach = -view``)."""
        return _views(self.num_views)

    def same_as(self, other: GraspGrid) -> bool:
        return (
            self.shape == other.shape
            and np.allclose(self.depths, other.depths, rtol=0.0, atol=DEPTH_TOL)
            and abs(self.max_width - other.max_width) <= DEPTH_TOL
        )

    def require(self, expected: GraspGrid, what: str, expected_what: str = "the label grid") -> None:
        """Raise :class:`GridMismatchError` naming both unless this grid is ``expected``."""
        if not self.same_as(expected):
            raise GridMismatchError(
                f"{what} is {self.describe()}, but {expected_what} is {expected.describe()}; they must be "
                "the same grid (edgegrasp.grasp.grid.GRASPNET_GRID)"
            )

    def describe(self) -> str:
        depths = ", ".join(f"{d:g}" for d in self.depths)
        return (f"{self.num_views} views × {self.num_angles} angles × depths ({depths}) m, "
                f"max width {self.max_width:g} m")


@functools.lru_cache(maxsize=4)
def _views(num_views: int) -> np.ndarray:
    views = grasp_views(num_views)
    views.setflags(write=False)
    return views


GRASPNET_GRID = GraspGrid()
"""The grid of GraspNet-1Billion's labels, of this project's label files, heads and evaluator."""
