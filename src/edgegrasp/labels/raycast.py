"""Batched first-hit ray casting against a triangle mesh with Embree (embreex), in the mesh's frame.

trimesh wraps the same Embree scene, but its ``intersects_*`` helpers re-compute hit locations in numpy
and add per-call overhead; the labellers cast tens of millions of rays, so they call ``scene.run``
directly (about 2x faster on this machine).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

from edgegrasp.errors import InputError

NO_HIT = -1
"""Embree's primitive id for a ray that hits nothing."""


@dataclass(frozen=True)
class RayHits:
    """First hits of N rays.

    Attributes:
        t: (N,) float32 distance along the (unit) ray to the first hit, m; ``inf`` where nothing is hit
            within the ray's length.
        face: (N,) int64 index of the hit triangle, ``-1`` for a miss.
        normal: (N, 3) float32 outward unit normal of the hit triangle (zeros for a miss).
        backface: (N,) bool, True where the ray hits a triangle from inside (normal · direction > 0),
            i.e. the ray started inside a closed mesh.
    """

    t: np.ndarray
    face: np.ndarray
    normal: np.ndarray
    backface: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        """(N,) bool, True where the ray hit something."""
        return self.face != NO_HIT


class MeshRayCaster:
    """An Embree scene of one (possibly multi-body) triangle mesh; thread-unsafe, cheap to build.

    Args:
        mesh: triangle mesh, metres; its face normals must point outwards (a consistently wound,
            watertight mesh) for ``backface`` to mean "started inside".
    """

    def __init__(self, mesh: trimesh.Trimesh) -> None:
        if len(mesh.faces) == 0:
            raise InputError("MeshRayCaster: the mesh has no faces")
        self._scene = rtcore_scene.EmbreeScene()
        # the TriangleMesh object registers itself in the scene; keep a reference so it is not collected
        self._geometry = TriangleMesh(
            self._scene,
            np.ascontiguousarray(mesh.vertices, np.float32),
            np.ascontiguousarray(mesh.faces, np.int32),
        )
        # one zero row after the faces: ``face == NO_HIT`` (-1) gathers a miss's zero normal directly
        self._face_normals = np.concatenate(
            [np.asarray(mesh.face_normals, np.float32), np.zeros((1, 3), np.float32)]
        )

    def first_hits(
        self, origins: np.ndarray, directions: np.ndarray, max_dist: float | np.ndarray = np.inf
    ) -> RayHits:
        """First hit of each ray within ``max_dist``.

        Args:
            origins: (N, 3) ray origins, m, mesh frame.
            directions: (N, 3) unit directions.
            max_dist: scalar or (N,) largest accepted hit distance, m.
        Returns:
            ``RayHits`` for the N rays.
        """
        o = np.ascontiguousarray(origins, np.float32).reshape(-1, 3)
        d = np.ascontiguousarray(directions, np.float32).reshape(-1, 3)
        if o.shape != d.shape:
            raise InputError(f"first_hits: origins {o.shape} and directions {d.shape} differ")
        if len(o) == 0:
            return RayHits(
                np.zeros(0, np.float32),
                np.zeros(0, np.int64),
                np.zeros((0, 3), np.float32),
                np.zeros(0, bool),
            )
        res = self._scene.run(o, d, output=1)
        face = res["primID"].astype(np.int64)
        t = res["tfar"]  # float32, Embree's own buffer
        face[(face != NO_HIT) & ~(t <= np.asarray(max_dist, np.float32))] = NO_HIT
        hit = face != NO_HIT
        t = np.where(hit, t, np.float32(np.inf))
        normal = np.take(self._face_normals, face, axis=0)  # misses (-1) read the zero row
        # normal · direction summed in the order of ``(normal * d).sum(axis=1)``, without its slow
        # length-3 reduction
        backface = (normal[:, 0] * d[:, 0] + normal[:, 1] * d[:, 1]) + normal[:, 2] * d[:, 2] > 0
        return RayHits(t, face, normal, backface)
