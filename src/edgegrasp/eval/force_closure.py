"""Antipodal force closure of parallel-jaw grasps: jaw contacts, contact normals, the friction-cone test.

graspnetAPI scores a collision-free grasp with dex-net (reference E.3e): in the object frame, the
two jaws start at ``c ± (w/2)·y`` with ``c = t + depth·x`` (the fingertip level) and close along the
closing axis ``y`` towards ``c``; the contacts are where each jaw first meets the surface. The grasp
is in force closure at friction μ when, at both contacts, the angle between the surface normal line
and the line joining the contacts is at most ``arctan(μ)`` (Nguyen's antipodal test, normal sign
ignored). The score is the smallest μ of the list that passes, −1 when none does or a jaw meets no
surface before the centre.

How contacts and normals are found (:class:`ContactFinder`):

* ``normal_method="probe"`` (default), the object has an SDF grid (``textured.sdf``, as GraspNet
  and ``edgegrasp synth`` ship): exactly dex-net's search on that grid (``sdf_contacts``) and its
  normal — 27 probe points on a sphere of 1.5 voxels around the contact (the 3×3×3 grid directions),
  those with ``|sdf| < voxel·√2/2`` kept, the normal of the plane fitted through them. On the
  synthetic parity set this gives graspnetAPI's μ for 3439 of 3439 grasps.
* ``"probe"`` without an SDF: contacts are the exact first ray hits on the triangle mesh (Embree
  through trimesh), normals the same probe plane with exact mesh distances at dex-net's default
  voxel (longest extent / 100): graspnetAPI's μ for 97 % of grasps on the primitive parity set,
  whose SDFs the oracle builds itself (87 % with face normals).
* ``"face"``: exact ray hits and the hit faces' normals — physics rather than the official metric
  (no SDF quantisation: the μ bins follow ``tan(asin(d / r))`` on a cylinder exactly).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from edgegrasp.data.sdf_file import SdfGrid
from edgegrasp.errors import InputError
from edgegrasp.eval.protocol import FRICTION_COEFFICIENTS
from edgegrasp.eval.sdf_contacts import SURFACE_BAND_VOXELS, SdfField, sdf_line_contacts

NormalMethod = Literal["probe", "face"]

NO_FRICTION = -1.0
"""Score of a grasp that is in force closure for no μ of the list (graspnetAPI's −1)."""
NORMAL_METHOD: NormalMethod = "probe"
"""Default contact-normal estimate (see the module docstring)."""
SDF_DIM = 100
"""dex-net's SDF resolution: voxel = longest model extent / SDF_DIM."""
PROBE_RADIUS_VOXELS = 1.5
"""Radius of the normal probe sphere, in SDF voxels (dex-net ``Sdf3D.surface_normal`` delta)."""
MIN_PLANE_POINTS = 3
"""Fewer kept probes than this cannot define a plane; the hit face's normal is used instead."""
SAMPLES_PER_VOXEL = 2.0
"""Surface samples per SDF voxel length that seed the nearest-triangle search (spacing voxel / 2)."""
MAX_SURFACE_SAMPLES = 400_000
"""Cap on those samples per object (memory of the KD-tree)."""
DISTANCE_CANDIDATES = 4
"""Triangles (of the nearest surface samples) tested exactly per probe point."""
SAMPLE_SEED = 0
"""Seed of the surface sampling, so that results are reproducible."""
MIN_CONTACT_SEPARATION = 1e-9
"""Contacts closer than this (metres) are one point: no force closure (dex-net's ``p1 == p2``)."""


def _probe_offsets() -> np.ndarray:
    """(27, 3) unit-sphere offsets of dex-net's probe (the 3×3×3 grid directions, normalised; 0 kept)."""
    grid = np.array([-1.0, 0.0, 1.0])
    d = np.stack(np.meshgrid(grid, grid, grid, indexing="ij"), axis=-1).reshape(-1, 3)
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    return np.divide(d, norm, out=np.zeros_like(d), where=norm > 0)


PROBE_OFFSETS = _probe_offsets()


@dataclass(frozen=True)
class Contacts:
    """Jaw contacts of K grasps, in the mesh frame.

    Attributes:
        found: (K,) bool, both jaws met the surface before reaching the closing centre.
        points: (K, 2, 3) float64 contact points, metres (NaN where not found); jaw 0 starts at
            ``c − (w/2)·axis``, jaw 1 at ``c + (w/2)·axis``.
        normals: (K, 2, 3) float64 unit surface normals at the contacts (sign arbitrary; NaN if not found).
    """

    found: np.ndarray
    points: np.ndarray
    normals: np.ndarray


class SurfaceDistance:
    """Unsigned distance from points to a mesh surface near it (exact for the candidate triangles).

    The triangles tested per point are those of its ``DISTANCE_CANDIDATES`` nearest surface samples
    (a KD-tree); hand-written because trimesh's exact ``closest_point`` is ~10× slower here.
    """

    def __init__(self, mesh: trimesh.Trimesh, spacing: float) -> None:
        count = int(np.clip(np.ceil(mesh.area / spacing**2), 1, MAX_SURFACE_SAMPLES))
        samples, faces = trimesh.sample.sample_surface(mesh, count, seed=SAMPLE_SEED)
        points = np.concatenate([samples, mesh.triangles_center])  # every face gets at least one seed
        self._faces = np.concatenate([faces, np.arange(len(mesh.faces))]).astype(np.int64)
        self._tree = cKDTree(points)
        self._triangles = np.asarray(mesh.triangles, dtype=np.float64)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """(n,) distances, metres, of (n, 3) points."""
        return self.nearest(points)[0]

    def nearest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n,) distances, metres, and (n,) indices of the nearest triangles, of (n, 3) points."""
        k = min(DISTANCE_CANDIDATES, self._tree.n)
        _, idx = self._tree.query(points, k=k)
        tri = self._faces[np.asarray(idx).reshape(len(points), k)]  # (n, k)
        closest = trimesh.triangles.closest_point(
            self._triangles[tri.reshape(-1)], np.repeat(points, k, axis=0)
        )
        dist = np.linalg.norm(closest - np.repeat(points, k, axis=0), axis=1).reshape(len(points), k)
        best = dist.argmin(axis=1)
        rows = np.arange(len(points))
        return dist[rows, best], tri[rows, best]


class ContactFinder:
    """Closes parallel jaws on one triangle mesh by ray casting (one Embree BVH, built once)."""

    def __init__(
        self, mesh: trimesh.Trimesh, normal_method: NormalMethod = NORMAL_METHOD, sdf: SdfGrid | None = None
    ) -> None:
        """
        Args:
            mesh: the object's surface, metres, object (model) frame; need not be watertight.
            normal_method: ``"probe"`` (graspnetAPI's contacts and normals, the default) or ``"face"``
                (exact ray hits and face normals).
            sdf: the object's signed distance grid (the dataset's ``textured.sdf``, which dex-net reads):
                probe distances and the voxel come from it. None: exact distances to ``mesh`` and
                dex-net's default voxel, the longest extent / ``SDF_DIM``.
        """
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            raise InputError("ContactFinder: expected a trimesh.Trimesh with faces")
        if normal_method not in ("probe", "face"):
            raise InputError(f"ContactFinder: normal_method must be 'probe' or 'face', got {normal_method!r}")
        self.mesh = mesh
        self.normal_method = normal_method
        self.voxel = sdf.voxel_size if sdf is not None else float(np.max(mesh.extents)) / SDF_DIM
        self._face_normals = np.asarray(mesh.face_normals, dtype=np.float64)
        self._intersector = _ray_intersector(mesh)
        self._field = SdfField(sdf) if (sdf is not None and normal_method == "probe") else None
        self._surface_cache: SurfaceDistance | None = None
        # probe normals: the band test reads the SDF when there is one, else exact mesh distances
        self._distance = None
        if normal_method == "probe":
            self._distance = self._field if self._field is not None else self._surface()

    def close_fingers(self, centres: np.ndarray, axes: np.ndarray, widths: np.ndarray) -> Contacts:
        """Contacts of K grasps whose jaws close along ``axes`` onto ``centres``.

        With an SDF (probe normals) a jaw's contact is dex-net's (``sdf_contacts``); otherwise it is
        the jaw's first ray hit on the mesh within ``width / 2``.

        Args:
            centres: (K, 3) closing centres, metres, mesh frame (graspnetAPI: ``t + depth·approach``).
            axes: (K, 3) unit closing axes, mesh frame.
            widths: (K,) opening widths, metres; each jaw travels ``width / 2``.
        Returns:
            :class:`Contacts`.
        """
        k = len(centres)
        half = 0.5 * np.asarray(widths, dtype=np.float64)
        axes = np.asarray(axes, dtype=np.float64)
        origins = np.concatenate([centres - half[:, None] * axes, centres + half[:, None] * axes])  # (2K, 3)
        directions = np.concatenate([axes, -axes])
        reach = np.concatenate([half, half])
        travel = np.full(2 * k, np.inf)  # distance each jaw moves before its contact
        faces = np.full(2 * k, -1, dtype=np.int64)
        if k and self._field is not None:  # the dataset's SDF: dex-net's own search
            found, hits = sdf_line_contacts(self._field, origins, directions, reach)
            travel[found] = np.einsum("ij,ij->i", hits[found] - origins[found], directions[found])
        elif k:
            tri, ray, loc = self._intersector.intersects_id(
                origins, directions, multiple_hits=False, return_locations=True
            )
            dist = np.einsum("ij,ij->i", loc - origins[ray], directions[ray])
            ok = dist <= reach[ray]
            travel[ray[ok]], faces[ray[ok]] = dist[ok], tri[ok]
        found = np.isfinite(travel)
        points = np.full((2 * k, 3), np.nan)
        normals = np.full((2 * k, 3), np.nan)
        points[found] = origins[found] + travel[found, None] * directions[found]
        normals[found] = self.normals_at(faces[found], points[found])
        return Contacts(
            found=found.reshape(2, k).all(axis=0),
            points=points.reshape(2, k, 3).transpose(1, 0, 2),
            normals=normals.reshape(2, k, 3).transpose(1, 0, 2),
        )

    def _surface(self) -> SurfaceDistance:
        """Exact distances to the mesh (built on first use: ~0.1 s per object)."""
        if self._surface_cache is None:
            self._surface_cache = SurfaceDistance(self.mesh, self.voxel / SAMPLES_PER_VOXEL)
        return self._surface_cache

    def normals_at(self, faces: np.ndarray, points: np.ndarray) -> np.ndarray:
        """(n, 3) unit normals at surface points (per ``normal_method``).

        Args:
            faces: (n,) mesh face of each point, −1 when unknown (an SDF or graze contact).
            points: (n, 3) contact points, metres, mesh frame.
        """
        if self._distance is None or len(faces) == 0:
            return self._face_normals[faces]
        radius = PROBE_RADIUS_VOXELS * self.voxel
        probes = points[:, None, :] + radius * PROBE_OFFSETS[None]  # (n, 27, 3)
        near = self._distance(probes.reshape(-1, 3)).reshape(len(points), -1)
        keep = (near < SURFACE_BAND_VOXELS * self.voxel).astype(np.float64)  # (n, 27)
        count = keep.sum(axis=1)
        mean = np.einsum("np,npi->ni", keep, probes) / np.maximum(count, 1.0)[:, None]
        centred = probes - mean[:, None, :]
        scatter = np.einsum("np,npi,npj->nij", keep, centred, centred)  # (n, 3, 3)
        _, vectors = np.linalg.eigh(scatter)  # ascending eigenvalues: column 0 = plane normal
        normals = vectors[:, :, 0]
        degenerate = count < MIN_PLANE_POINTS  # no plane: the (nearest) mesh face's normal
        if degenerate.any():
            face = faces[degenerate].copy()
            unknown = face < 0
            if unknown.any():
                face[unknown] = self._surface().nearest(points[degenerate][unknown])[1]
            normals[degenerate] = self._face_normals[face]
        return normals


def _ray_intersector(mesh: trimesh.Trimesh):
    """Embree ray intersector (trimesh + embreex); trimesh's pure-numpy one when Embree is missing."""
    try:
        from trimesh.ray.ray_pyembree import RayMeshIntersector
    except ImportError:  # embreex is a declared dependency; the fallback only keeps odd installs working
        from trimesh.ray.ray_triangle import RayMeshIntersector
    return RayMeshIntersector(mesh)


def friction_angles(contacts: Contacts) -> np.ndarray:
    """Largest angle, over the two contacts, between the normal line and the line joining the contacts.

    Args:
        contacts: K grasps' contacts.
    Returns:
        (K,) float64 radians in [0, π/2]; +inf where contacts are missing or coincide.
    """
    diff = contacts.points[:, 1] - contacts.points[:, 0]  # (K, 3) jaw 0 → jaw 1
    length = np.linalg.norm(diff, axis=1)
    valid = contacts.found & (length > MIN_CONTACT_SEPARATION)
    out = np.full(len(diff), np.inf)
    if valid.any():
        line = diff[valid] / length[valid, None]
        cos = np.abs(np.einsum("kcj,kj->kc", contacts.normals[valid], line))  # (K', 2), sign ignored
        out[valid] = np.arccos(np.clip(cos, 0.0, 1.0)).max(axis=1)
    return out


def min_friction_coefficient(
    angles: np.ndarray, coefficients: tuple[float, ...] = FRICTION_COEFFICIENTS
) -> np.ndarray:
    """Smallest μ of ``coefficients`` whose friction cone holds both contacts (angle ≤ arctan μ).

    Args:
        angles: (K,) friction angles from :func:`friction_angles`, radians.
        coefficients: ascending μ values.
    Returns:
        (K,) float64 μ from ``coefficients``, or ``NO_FRICTION`` (−1).
    """
    mu = np.asarray(coefficients, dtype=np.float64)
    passes = angles[:, None] <= np.arctan(mu)[None, :]  # (K, n_mu), monotone in μ
    first = np.argmax(passes, axis=1)
    return np.where(passes.any(axis=1), mu[first], NO_FRICTION)


def grasp_friction(
    finder: ContactFinder,
    centres: np.ndarray,
    axes: np.ndarray,
    widths: np.ndarray,
    coefficients: tuple[float, ...] = FRICTION_COEFFICIENTS,
) -> np.ndarray:
    """Minimum force-closure μ of K grasps on one object (all arrays in the object's mesh frame).

    Args:
        finder: contact finder of the object's mesh.
        centres: (K, 3) closing centres ``t + depth·approach``, metres.
        axes: (K, 3) unit closing axes.
        widths: (K,) widths, metres.
        coefficients: ascending μ list.
    Returns:
        (K,) float64: a μ of the list, or −1.
    """
    contacts = finder.close_fingers(centres, axes, widths)
    return min_friction_coefficient(friction_angles(contacts), coefficients)
