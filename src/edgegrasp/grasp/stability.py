"""Whether a grasp will hold, learned from grasps that were executed: features from one view, a
logistic model over them.

The network scores a grasp by its friction-cone labels on the mesh; whether the simulated gripper then
lifts the object also depends on what those labels do not see (wedging on sloped faces, a grasp high on a
tall object, a neighbour between the fingers). Here every candidate gets the features a robot can
compute from its one cloud and its calibrated camera (:data:`STABILITY_FEATURES`), and a logistic
regression fitted on candidates that were each executed from the same state (``sim.execution_labels``)
turns them into P(lifted). Logistic regression is fitted with scipy's L-BFGS (a well-kept optimiser; the
model is one weight per feature and a bias, no library for it is worth a dependency).

Frames and units: grasps in the camera frame (graspnetAPI's convention: ``R[:, 0]`` approach,
``R[:, 1]`` closing), metres, degrees; the camera pose is camera → world with the table at world z = 0.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from edgegrasp.errors import InputError
from edgegrasp.grasp.contacts import ContactMeasure, world_height
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.utils.atomic import write_text_atomic
from edgegrasp.utils.package_files import package_path

SHIPPED_STABILITY_MODEL_PARTS = ("assets", "stability", "v6_prims.json")
"""The stability model shipped with the package (relative to the installed ``edgegrasp``): fitted on the
execution labels of the shipped v6 checkpoint's candidates in 100 training scenes of primitives, YCB scans
and random_urdfs (its ``trained_on`` says how); ``simgrasp --rules recommended`` uses it. Its features
include the predictor's score and rank, so it belongs to the predictor it was fitted for: refit it
(``scripts/fit_stability.py``) for another checkpoint."""


def shipped_stability_model_path() -> Path:
    """Where :data:`SHIPPED_STABILITY_MODEL_PARTS` lives in this installation."""
    return package_path(*SHIPPED_STABILITY_MODEL_PARTS)


STABILITY_FEATURES = (
    "score",
    "candidate_position",
    "approach_from_down_deg",
    "contact_square_deg",
    "contact_square_seen",
    "contact_other_deg",
    "contact_other_seen",
    "clusters_between_fingers",
    "width_m",
    "depth_m",
    "width_minus_span_m",
    "log_points_between",
    "occupancy",
    "centre_height_m",
)
"""The columns of :func:`stability_features`, in order:

- ``score``: the predictor's score; ``candidate_position``: log(1 + the candidate's index in score order);
- ``approach_from_down_deg``: the approach's angle from straight down (gravity from the camera pose);
- ``contact_square_deg`` / ``contact_other_deg``: the smaller / larger observed contact angle of
  ``grasp.contacts`` (:data:`UNSEEN_CONTACT_DEG` where not observed), ``*_seen`` 1 where observed;
- ``clusters_between_fingers``: table-top clusters between the fingers;
- ``width_m``, ``depth_m``: the grasp's opening and depth;
- ``width_minus_span_m``: the opening minus the observed points' spread along the closing axis (how much
  of the opening the visible object fills);
- ``log_points_between``: log(1 + observed down-sampled points between the fingers);
- ``occupancy``: the cloud check's occupied share of the gripper's voxels (``global_iou``);
- ``centre_height_m``: the grasp centre's height above the table.
"""
UNSEEN_CONTACT_DEG = 90.0
"""Contact angle that stands in for a side with no observed point (a flag column says which)."""
STABILITY_L2 = 1e-2
"""L2 penalty of the fitted weights (standardised features), per labelled candidate."""
MIN_LABELS_PER_CLASS = 5
"""A fit needs at least this many lifted and this many failed candidates."""


def stability_features(grasps: GraspSet, measure: ContactMeasure, camera_pose: np.ndarray,
                       occupancy: np.ndarray) -> np.ndarray:
    """(N, len(STABILITY_FEATURES)) float64 features of N candidates in score order.

    Args:
        grasps: (N) camera-frame candidates, best first (their position is a feature).
        measure: their observed contacts (``ObservedContacts.measure``; with ``points`` and ``span``).
        camera_pose: (4, 4) camera → world, the table at world z = 0, z up.
        occupancy: (N,) the cloud check's ``global_iou`` of each candidate.
    """
    n = len(grasps)
    occupancy = np.asarray(occupancy, np.float64).reshape(-1)
    if measure.angles.shape != (n, 2) or occupancy.shape != (n,) or measure.points is None:
        raise InputError(f"stability_features: {n} grasps, contact angles {measure.angles.shape}, occupancy "
                         f"{occupancy.shape} (and the measure's points/span) must agree")
    pose = np.asarray(camera_pose, np.float64)
    up = pose[2, :3]  # world z in the camera frame
    approach_down = np.degrees(np.arccos(np.clip(-(grasps.approaches @ up), -1.0, 1.0)))
    square = np.fmin(measure.angles[:, 0], measure.angles[:, 1])
    other = np.fmax(measure.angles[:, 0], measure.angles[:, 1])
    both = np.isfinite(measure.angles).all(axis=1)
    other = np.where(both, other, np.nan)  # one side seen: it is the square one, the other is unseen
    columns = [
        grasps.scores.astype(np.float64),
        np.log1p(np.arange(n, dtype=np.float64)),
        approach_down,
        np.nan_to_num(square, nan=UNSEEN_CONTACT_DEG),
        np.isfinite(square).astype(np.float64),
        np.nan_to_num(other, nan=UNSEEN_CONTACT_DEG),
        np.isfinite(other).astype(np.float64),
        measure.clusters.astype(np.float64),
        grasps.widths.astype(np.float64),
        grasps.depths.astype(np.float64),
        grasps.widths.astype(np.float64) - measure.span,
        np.log1p(measure.points.astype(np.float64)),
        occupancy,
        world_height(grasps.translations, pose),
    ]
    return np.stack(columns, axis=1) if n else np.zeros((0, len(STABILITY_FEATURES)))


@dataclass(frozen=True)
class StabilityModel:
    """P(lifted) = σ(w · (x − mean) / scale + b) over :data:`STABILITY_FEATURES`.

    Attributes:
        features: the feature names it was fitted on (must be today's :data:`STABILITY_FEATURES`).
        mean, scale: per-feature standardisation of the training labels.
        weights, bias: the logistic regression.
        trained_on: provenance (label folders, counts), free-form.
    """

    features: tuple[str, ...]
    mean: tuple[float, ...]
    scale: tuple[float, ...]
    weights: tuple[float, ...]
    bias: float
    trained_on: dict

    def probability(self, x: np.ndarray) -> np.ndarray:
        """(N,) P(lifted) of (N, F) features."""
        x = np.asarray(x, np.float64)
        if x.ndim != 2 or x.shape[1] != len(self.features):
            raise InputError(f"StabilityModel: expected (N, {len(self.features)}) features, got {x.shape}")
        z = (x - np.asarray(self.mean)) / np.asarray(self.scale)
        return 1.0 / (1.0 + np.exp(-(z @ np.asarray(self.weights) + self.bias)))

    def save(self, path: str | Path) -> None:
        write_text_atomic(Path(path), json.dumps(asdict(self), indent=1))

    @classmethod
    def load(cls, path: str | Path) -> StabilityModel:
        path = Path(path)
        if not path.is_file():
            raise InputError(f"stability model {path}: no such file")
        try:
            data = json.loads(path.read_text())
            model = cls(tuple(data["features"]), tuple(data["mean"]), tuple(data["scale"]),
                        tuple(data["weights"]), float(data["bias"]), dict(data.get("trained_on", {})))
        except (ValueError, KeyError, TypeError) as e:
            raise InputError(f"stability model {path}: not a stability model file ({e})") from e
        if model.features != STABILITY_FEATURES:
            raise InputError(f"stability model {path}: fitted on features {list(model.features)}, this "
                             f"version computes {list(STABILITY_FEATURES)}; refit it")
        return model


def fit_stability(x: np.ndarray, lifted: np.ndarray, l2: float = STABILITY_L2,
                  trained_on: dict | None = None) -> StabilityModel:
    """Logistic regression of (N,) bool ``lifted`` on (N, F) features (standardised; L2 ``l2`` per
    label on the weights, not the bias)."""
    from scipy.optimize import minimize

    x = np.asarray(x, np.float64)
    y = np.asarray(lifted, bool).astype(np.float64)
    if x.ndim != 2 or x.shape != (len(y), len(STABILITY_FEATURES)):
        raise InputError(f"fit_stability: expected ({len(y)}, {len(STABILITY_FEATURES)}) features, got "
                         f"{x.shape}")
    if not np.isfinite(x).all():
        raise InputError("fit_stability: features contain NaN or inf")
    if min(y.sum(), len(y) - y.sum()) < MIN_LABELS_PER_CLASS:
        raise InputError(f"fit_stability: {int(y.sum())} lifted and {int(len(y) - y.sum())} failed "
                         f"candidates; each needs ≥ {MIN_LABELS_PER_CLASS}")
    mean = x.mean(axis=0)
    scale = x.std(axis=0)
    scale[scale < 1e-9] = 1.0  # a constant column: weight stays ~0
    z = (x - mean) / scale

    def loss(params: np.ndarray) -> tuple[float, np.ndarray]:
        w, b = params[:-1], params[-1]
        logits = z @ w + b
        p = 1.0 / (1.0 + np.exp(-logits))
        nll = np.mean(np.logaddexp(0.0, logits) - y * logits) + 0.5 * l2 * w @ w
        grad = np.append(z.T @ (p - y) / len(y) + l2 * w, np.mean(p - y))
        return float(nll), grad

    found = minimize(loss, np.zeros(z.shape[1] + 1), jac=True, method="L-BFGS-B")
    w, b = found.x[:-1], found.x[-1]
    return StabilityModel(STABILITY_FEATURES, tuple(mean.tolist()), tuple(scale.tolist()), tuple(w.tolist()),
                          float(b), dict(trained_on or {}, labels=int(len(y)), lifted=int(y.sum())))
