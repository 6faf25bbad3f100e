"""Grasps centred on what the cloud shows between their fingers (a refinement along the closing axis).

A parallel-jaw grasp whose centre lies off the object's middle along the closing axis closes on a chord:
one finger meets the object first and pushes it, and on a round or ring-shaped object the contacts lie
where the surface leans away from the closing axis, so squeezing wedges it out. In the simulated clutter
runs (docs/simgrasp.md, "Grasps centred between the fingers") grasps whose centre lies 1–2 cm off the
grasped object's centre of mass along the closing axis lifted 56–83 % of the time, beyond 2 cm 17–72 %,
against 81–95 % within 5 mm — the network's 5 mm-voxel seeds and its width decoding do not centre a
grasp. (As an episode rule it moved the simulated success rates by less than their intervals: the docs.)

From one view the object's extent along a roughly horizontal closing axis is what the camera sees of it
from above (its silhouette), so this moves each grasp along its closing axis until the observed points
between its fingers (``grasp.contacts.ObservedContacts.between_fingers``: the finger slab, the table's
excluded; of the table-top cluster with most points there, where the cloud is segmented) are centred:
the shift is the mean of their two outermost closing-axis coordinates, repeated (a moved grasp sees more
or less of the object) up to :data:`CENTRE_ITERATIONS` times or until it is under
:data:`CENTRE_TOLERANCE`, never more than ``max_shift`` in all. Orientation, width and depth are kept.

From an oblique camera the far side of an object below its top is hidden, so along a closing axis that
points into the view the observed extent is cut on the far side and the middle moves towards the camera
(docs/simgrasp.md measures it). ``across_view_within_deg`` limits the centring to grasps whose closing
axis lies within that angle of square to the camera ray through the grasp centre (the cloud's origin),
where both ends of the extent are the object's silhouette.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from edgegrasp.errors import InputError
from edgegrasp.grasp.contacts import ObservedContacts
from edgegrasp.grasp.grasp_set import GraspSet

CENTRE_ITERATIONS = 6
"""Most re-centring steps per grasp (each halves an offset on a round object)."""
CENTRE_TOLERANCE = 0.001
"""A shift under this ends the re-centring, and a grasp moved less in all counts as unmoved, m."""
MIN_CENTRE_POINTS = 3
"""Fewer observed points between the fingers than this: nothing to centre on (the grasp is kept)."""


@dataclass(frozen=True)
class Centring:
    """What :func:`centred_between_fingers` did.

    Attributes:
        grasps: (N) the grasps, each moved along its closing axis by ``shifts``.
        shifts: (N,) m, signed, along each grasp's closing axis (``R[:, 1]``); 0 where unmoved.
    """

    grasps: GraspSet
    shifts: np.ndarray

    @property
    def moved(self) -> np.ndarray:
        """(N,) bool: moved by at least :data:`CENTRE_TOLERANCE`."""
        return np.abs(self.shifts) >= CENTRE_TOLERANCE


def _midpoints(grasps: GraspSet, contacts: ObservedContacts) -> np.ndarray:
    """(N,) m: the middle of the observed points between each grasp's fingers along its closing axis (the
    dominant table-top cluster's where the cloud is segmented); NaN where fewer than MIN_CENTRE_POINTS."""
    out = np.full(len(grasps), np.nan)
    for i, (near, local, inside) in enumerate(contacts.between_fingers(grasps)):
        if near is None or inside.sum() < MIN_CENTRE_POINTS:
            continue
        if contacts.labels is not None:
            labels, sizes = np.unique(contacts.labels[near][inside], return_counts=True)
            inside &= contacts.labels[near] == labels[np.argmax(sizes)]  # ties: the lowest label
            if inside.sum() < MIN_CENTRE_POINTS:
                continue
        y = local[inside, 1]
        out[i] = (y.max() + y.min()) / 2
    return out


def across_view(grasps: GraspSet, within_deg: float) -> np.ndarray:
    """(N,) bool: the grasp's closing axis lies within ``within_deg`` of square to the ray from the camera
    (the frame's origin) through its centre (camera-frame grasps; a centre at the origin counts as across)."""
    norms = np.linalg.norm(grasps.translations, axis=1)
    rays = grasps.translations / np.where(norms > 0, norms, 1.0)[:, None]
    cos = np.abs(np.einsum("ni,ni->n", rays, grasps.closing_axes))
    return cos <= np.sin(np.radians(within_deg)) + 1e-12


def centred_between_fingers(grasps: GraspSet, contacts: ObservedContacts, max_shift: float,
                            iterations: int = CENTRE_ITERATIONS, tolerance: float = CENTRE_TOLERANCE,
                            across_view_within_deg: float | None = None) -> Centring:
    """The grasps, each moved along its closing axis until the observed points between its fingers are
    centred (module docstring), by at most ``max_shift`` (m) in all.

    Args:
        grasps: (N) grasps in the frame of ``contacts``' cloud (m).
        contacts: the observed cloud (``grasp.contacts.ObservedContacts``; with a camera pose its table
            points are never counted and only the dominant cluster between the fingers is centred on).
        max_shift: the largest total shift, m (> 0).
        across_view_within_deg: only grasps whose closing axis lies within this of square to the camera
            ray are moved (:func:`across_view`); None: every grasp.
    """
    if not max_shift > 0:
        raise InputError(f"centred_between_fingers: max_shift must be > 0 m, got {max_shift!r}")
    shifts = np.zeros(len(grasps))
    active = np.ones(len(grasps), bool)
    if across_view_within_deg is not None and len(grasps):
        active = across_view(grasps, across_view_within_deg)
    closing = grasps.closing_axes if len(grasps) else np.zeros((0, 3))
    for _ in range(iterations):
        if not active.any():
            break
        rows = np.flatnonzero(active)
        shifted = grasps.translations[rows] + shifts[rows, None] * closing[rows]
        moved = replace(grasps[rows], translations=shifted)
        mid = _midpoints(moved, contacts)
        step = np.nan_to_num(mid, nan=0.0)
        shifts[rows] = np.clip(shifts[rows] + step, -max_shift, max_shift)
        active[rows] = np.abs(step) >= tolerance
    shifts[np.abs(shifts) < tolerance] = 0.0
    return Centring(replace(grasps, translations=grasps.translations + shifts[:, None] * closing), shifts)


def centred_first(grasps: GraspSet, contacts: ObservedContacts, max_shift: float,
                  across_view_within_deg: float | None = None) -> GraspSet:
    """The grasps with, before each that :func:`centred_between_fingers` moves, its centred copy (same
    score): a check that takes the first free grasp takes the centred one where it is free, else the
    original — centring never removes a candidate. Order otherwise kept; N + (moved) rows."""
    if len(grasps) == 0:
        return grasps
    centring = centred_between_fingers(grasps, contacts, max_shift,
                                       across_view_within_deg=across_view_within_deg)
    moved = centring.moved
    if not moved.any():
        return grasps
    n = len(grasps)
    order = [row for i in range(n) for row in ((n + i, i) if moved[i] else (i,))]  # n + i: i centred
    return GraspSet.concatenate([grasps, centring.grasps])[np.array(order)]
