"""Grasp non-maximum suppression, with GraspNet's semantics (reference E.3a).

Grasps are visited greedily in descending score order. A grasp is dropped when some already *kept*
grasp is closer than ``translation_thresh`` in translation **and** closer than ``rotation_thresh``
in geodesic rotation angle ``arccos((tr(R1 R2ᵀ) − 1) / 2)``. As in graspnetAPI's ``grasp_nms``
there is no gripper-symmetry handling (a grasp and its 180°-flipped twin are not duplicates).

Implementation (vectorised; exact, not approximate): each grasp becomes a 7-D point
``(t / translation_thresh, q / chord_thresh)`` with ``q`` its unit quaternion (and a second copy with
``−q``, the same rotation) and ``chord_thresh = 2 sin(rotation_thresh / 4)``, the quaternion chord of
the rotation threshold. Two grasps that pass BOTH tests are then closer than √2 in that space, so a
KD-tree radius query gives a small superset of the duplicate pairs, which the exact tests
(distance, trace of ``R1 R2ᵀ``) then filter. Candidates are processed in rank blocks sized to a
pair budget (memory stays bounded for dense clusters), and the greedy pass only visits candidates
that have at least one duplicate.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from edgegrasp.errors import InputError
from edgegrasp.geometry.neighbours import radius_pairs
from edgegrasp.geometry.rotations import matrix_to_quaternion
from edgegrasp.grasp.grasp_set import GraspSet

NMS_TRANSLATION_THRESH = 0.03
"""GraspNet's NMS translation threshold, metres (3 cm)."""
NMS_ROTATION_THRESH = float(np.deg2rad(30.0))
"""GraspNet's NMS rotation threshold, radians (30°)."""
NMS_PAIR_BUDGET = 1_000_000
"""Largest number of candidate pairs gathered in one block (about 30 MB); bounds memory for dense clusters."""
NMS_MIN_BLOCK, NMS_MAX_BLOCK = 16, 256
"""Smallest / largest number of candidates per block (small blocks waste little work on candidates
that an earlier one in the same block suppresses; 256 measured best on clustered and uniform sets)."""
NMS_KDTREE_LEAF_SIZE = 64
"""KD-tree leaf size for the 7-D NMS features (measured faster than scipy's 16 here)."""
_QUERY_MARGIN = 1e-4
"""Relative growth of the 7-D query radius so that rounding never loses a pair at the border."""


def nms_indices(
    translations: np.ndarray,
    rotations: np.ndarray,
    scores: np.ndarray,
    translation_thresh: float = NMS_TRANSLATION_THRESH,
    rotation_thresh: float = NMS_ROTATION_THRESH,
) -> np.ndarray:
    """Indices of the grasps that survive NMS, in descending score order.

    Args:
        translations: (N, 3) grasp centres, metres.
        rotations: (N, 3, 3) rotation matrices (columns approach, closing, height axes).
        scores: (N,) higher is better; ties keep the input order.
        translation_thresh: metres; pairs at distance ``< translation_thresh`` may suppress.
        rotation_thresh: radians; pairs at angle ``< rotation_thresh`` may suppress.
    Returns:
        (K,) int64 indices into the inputs, sorted by descending score.
    """
    t = np.asarray(translations, dtype=np.float64)
    r = np.asarray(rotations, dtype=np.float64)
    s = np.asarray(scores, dtype=np.float64)
    n = s.shape[0] if s.ndim == 1 else -1
    if n < 0 or t.shape != (n, 3) or r.shape != (n, 3, 3):
        raise InputError(
            f"nms_indices: expected translations (N, 3), rotations (N, 3, 3), scores (N,); "
            f"got {t.shape}, {r.shape}, {s.shape}"
        )
    for name, value in (("translation_thresh", translation_thresh), ("rotation_thresh", rotation_thresh)):
        if not np.isfinite(value) or value < 0:
            raise InputError(f"nms_indices: {name} must be a finite value ≥ 0, got {value}")
    order = np.argsort(-s, kind="stable")
    if n == 0 or translation_thresh == 0 or rotation_thresh == 0:
        return order.astype(np.int64)
    t_sorted, r_sorted = t[order], r[order]
    # angle < thresh  <=>  tr(R1 R2ᵀ) > 1 + 2 cos(thresh)   (arccos is decreasing on [-1, 1])
    min_trace = 1.0 + 2.0 * np.cos(rotation_thresh) if rotation_thresh <= np.pi else -np.inf
    features = _nms_features(t_sorted, r_sorted, translation_thresh, rotation_thresh)  # (N, 7)
    tree = cKDTree(np.concatenate([features, features * _QUAT_FLIP]), leafsize=NMS_KDTREE_LEAF_SIZE)
    radius = np.sqrt(2.0) * (1.0 + _QUERY_MARGIN)
    removed = np.zeros(n, dtype=bool)
    start, block_size = 0, NMS_MIN_BLOCK
    while start < n:
        block = np.arange(start, min(start + block_size, n))
        start = int(block[-1]) + 1
        block = block[~removed[block]]  # suppressed candidates can no longer suppress anything
        if block.size == 0:
            continue
        src, dst = radius_pairs(tree, features[block], radius)
        n_pairs = src.size
        src, dst = _exact_duplicates(block[src], dst % n, t_sorted, r_sorted, translation_thresh, min_trace)
        _greedy_pass(src, dst, removed)
        per_candidate = max(n_pairs / block.size, 1.0)
        block_size = int(np.clip(NMS_PAIR_BUDGET / per_candidate, NMS_MIN_BLOCK, NMS_MAX_BLOCK))
    return order[~removed].astype(np.int64)


_QUAT_FLIP = np.array([1.0, 1.0, 1.0, -1.0, -1.0, -1.0, -1.0])
"""Negates the quaternion part of a 7-D NMS feature (q and −q are the same rotation)."""


def _nms_features(
    translations: np.ndarray, rotations: np.ndarray, translation_thresh: float, rotation_thresh: float
) -> np.ndarray:
    """(N, 7) ``[t / translation_thresh, q / chord_thresh]``; duplicates lie within √2 of each other.

    For unit quaternions ``min(|q1 − q2|, |q1 + q2|) = 2 sin(angle / 4)``, increasing in the angle.
    """
    chord_thresh = 2.0 * np.sin(min(rotation_thresh, np.pi) / 4.0)
    quats = matrix_to_quaternion(rotations)  # (N, 4)
    return np.concatenate([translations / translation_thresh, quats / chord_thresh], axis=1)


def _exact_duplicates(
    src: np.ndarray,
    dst: np.ndarray,
    translations: np.ndarray,
    rotations: np.ndarray,
    translation_thresh: float,
    min_trace: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Keep the candidate (src, dst) rank pairs with ``dst > src`` that pass both exact tests."""
    later = dst > src
    src, dst = src[later], dst[later]
    dist2 = np.sum((translations[src] - translations[dst]) ** 2, axis=1)
    trace = np.einsum("nij,nij->n", rotations[src], rotations[dst])  # tr(R1 R2ᵀ)
    duplicate = (dist2 < translation_thresh**2) & (trace > min_trace)
    return src[duplicate], dst[duplicate]


def _greedy_pass(src: np.ndarray, dst: np.ndarray, removed: np.ndarray) -> None:
    """Visit sources in rank order; a source still alive is kept and removes its later duplicates."""
    if src.size == 0:
        return
    order = np.argsort(src, kind="stable")
    src, dst = src[order], dst[order]
    starts = np.flatnonzero(np.r_[True, src[1:] != src[:-1]])
    ends = np.r_[starts[1:], src.size]
    # Python loop over candidates that have duplicates (not over points or pairs): each step is
    # sequentially dependent on the previous ones, which is what makes NMS greedy.
    for first, last in zip(starts.tolist(), ends.tolist()):
        if not removed[src[first]]:
            removed[dst[first:last]] = True


def grasp_nms(
    grasps: GraspSet,
    translation_thresh: float = NMS_TRANSLATION_THRESH,
    rotation_thresh: float = NMS_ROTATION_THRESH,
) -> GraspSet:
    """GraspNet NMS (3 cm AND 30° by default) -> the surviving grasps sorted by descending score."""
    keep = nms_indices(
        grasps.translations, grasps.rotations, grasps.scores, translation_thresh, rotation_thresh
    )
    return grasps[keep]
