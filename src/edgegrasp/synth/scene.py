"""Physics: drop objects on a table and let them settle (pybullet, headless, seeded).

Table frame: the table top is the plane z = 0, z up. Object poses are model frame → table frame, the
model frame's origin being the object's centre of mass (``synth.objects``).
"""

from __future__ import annotations

import ctypes
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np

from edgegrasp.errors import InputError
from edgegrasp.geometry.rotations import make_transform, random_rotations
from edgegrasp.synth.vhacd import (  # noqa: F401 - VHACD_* re-exported (pipeline, sim)
    VHACD_RESOLUTION,
    VHACD_TMP_SUFFIX,
    copy_decomposition,
    decomposition_for,
)


@dataclass(frozen=True)
class PhysicsConfig:
    """Drop-and-settle parameters (values measured in the synthetic-data study).

    Attributes:
        drop_half_extent: objects start uniformly in a square of this half side around the table centre, m.
        drop_base_height: height of the lowest object's centre at the start, m.
        drop_height_step: extra start height per object (stacked so they do not overlap), m.
        lateral_friction, rolling_friction, spinning_friction: contact friction coefficients.
        angular_damping, linear_damping: velocity damping (blob shapes keep rolling without it).
        collision_margin: Bullet collision margin of the objects, m (halves the resting gap to ~0.5 mm).
        object_mass: mass of every object, kg.
        time_step: simulation step, s.
        settle_speed: all bodies slower than this (linear, m/s) counts as settled.
        check_every: steps between settle checks.
        min_steps, max_steps: step limits.
        keep_radius: objects that end farther than this from the table centre (x/y) are removed, m.
        min_height: objects whose centre ends below this (fell through) are removed, m.
    """

    drop_half_extent: float = 0.12
    drop_base_height: float = 0.08
    drop_height_step: float = 0.06
    lateral_friction: float = 0.8
    rolling_friction: float = 0.002
    spinning_friction: float = 0.002
    angular_damping: float = 0.2
    linear_damping: float = 0.04
    collision_margin: float = 0.0005
    object_mass: float = 0.1
    time_step: float = 1.0 / 240.0
    settle_speed: float = 0.01
    check_every: int = 24
    min_steps: int = 120
    max_steps: int = 960
    keep_radius: float = 0.3
    min_height: float = -0.01


@dataclass(frozen=True)
class PhysicsObject:
    """What physics needs of one object.

    Attributes:
        obj_id: dataset object id.
        collision_file: OBJ whose pieces (convex hulls) form the collision compound.
        collision_scale: (3,) scale applied to ``collision_file``.
        collision_offset: (3,) position of ``collision_file``'s origin in the model frame, m (= −com).
        visual_file: OBJ of the clean mesh in the model frame (for rendering).
        rgba: render colour.
    """

    obj_id: int
    collision_file: str
    collision_scale: tuple[float, float, float]
    collision_offset: tuple[float, float, float]
    visual_file: str
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class SettledScene:
    """Result of one drop.

    Attributes:
        object_ids: ids of the objects that stayed on the table, in drop order.
        poses: (K, 4, 4) float64 model → table transforms of those objects.
        steps: simulation steps run.
    """

    object_ids: list[int]
    poses: np.ndarray
    steps: int


@contextmanager
def native_output_silenced(fds: tuple[int, ...] = (1,)) -> Iterator[None]:
    """Send what C code writes to the file descriptors ``fds`` (1 = stdout, 2 = stderr) to /dev/null for
    the duration: pybullet's ``argv[0]=`` and build banner (stderr), V-HACD's usage text and progress
    bars. Python's own buffered output is flushed first."""
    sys.stdout.flush()
    sys.stderr.flush()
    libc = ctypes.CDLL(None)
    saved = []
    try:
        for fd in fds:
            try:
                saved.append((fd, os.dup(fd)))
            except OSError:  # not open: nothing to silence
                continue
        with open(os.devnull, "wb") as null:
            for fd, _ in saved:
                os.dup2(null.fileno(), fd)
        yield
    finally:
        libc.fflush(None)  # C stdio buffers: written now, into /dev/null, not after the fds are restored
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)


def connect():
    """A new headless pybullet client (``BulletClient``), one per scene so processes never share state."""
    with native_output_silenced((1, 2)):
        import pybullet
        from pybullet_utils.bullet_client import BulletClient

        return BulletClient(connection_mode=pybullet.DIRECT)


_Session = TypeVar("_Session", bound="PybulletSession")


class PybulletSession:
    """A scene in its own pybullet client (``self.client``: :func:`connect`, :func:`open_world`) for as
    long as the object lives: :meth:`close` (or leaving a ``with`` block) disconnects it. Synth's
    renderer and the simulator's world are such sessions; a subclass that holds more closes it too."""

    client: object

    def close(self) -> None:
        self.client.disconnect()

    def __enter__(self: _Session) -> _Session:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def add_table(client) -> int:
    """Static ground plane at z = 0 (the table top); returns its body id."""
    import pybullet

    shape = client.createCollisionShape(pybullet.GEOM_PLANE)
    return client.createMultiBody(baseMass=0, baseCollisionShapeIndex=shape)


def add_object(client, obj: PhysicsObject, config: PhysicsConfig, pose: np.ndarray | None = None) -> int:
    """Create one object's body (compound collision + clean visual mesh); body frame = model frame."""
    import pybullet

    for f in (obj.collision_file, obj.visual_file):
        if not Path(f).is_file():
            raise InputError(f"physics object {obj.obj_id}: mesh file not found: {f}")
    col = client.createCollisionShape(
        pybullet.GEOM_MESH,
        fileName=obj.collision_file,
        meshScale=list(obj.collision_scale),
        collisionFramePosition=list(obj.collision_offset),
    )
    vis = client.createVisualShape(pybullet.GEOM_MESH, fileName=obj.visual_file, rgbaColor=list(obj.rgba))
    return add_dynamic_body(client, config, col, np.eye(4) if pose is None else pose, visual=vis)


def add_dynamic_body(client, config: PhysicsConfig, collision: int, pose: np.ndarray, *,
                     visual: int | None = None, com=None, damping: bool = True) -> int:
    """A movable body of ``config.object_mass`` at ``pose`` (of its frame) with the objects' friction
    and, with ``damping``, the data engine's velocity damping and collision margin; its body id.
    ``com``: the centre of mass in the body frame (default its origin). synth's objects and
    simgrasp's (which are not damped) both are made here."""
    pos, quat = _pose_to_pybullet(pose)
    shapes = {} if visual is None else {"baseVisualShapeIndex": visual}
    if com is not None:
        shapes["baseInertialFramePosition"] = [float(v) for v in com]
    body = client.createMultiBody(
        baseMass=config.object_mass, baseCollisionShapeIndex=collision, **shapes, basePosition=pos,
        baseOrientation=quat,
    )
    damped = {} if not damping else {
        "angularDamping": config.angular_damping,
        "linearDamping": config.linear_damping,
        "collisionMargin": config.collision_margin,
    }
    client.changeDynamics(
        body,
        -1,
        lateralFriction=config.lateral_friction,
        rollingFriction=config.rolling_friction,
        spinningFriction=config.spinning_friction,
        **damped,
    )
    return body


def open_world(config: PhysicsConfig, static_boxes: tuple = (), table_friction: bool = False
               ) -> tuple[object, int, list[int]]:
    """A new client with gravity, ``config.time_step``, the table (with the objects' friction when
    ``table_friction``) and the static boxes (fixtures: ``half_extents``, ``pose``): the world that synth
    drops objects into and simgrasp grasps in. Returns ``(client, table body, box bodies)``."""
    client = connect()
    try:
        client.setGravity(0, 0, -9.81)
        client.setTimeStep(config.time_step)
        table = add_table(client)
        if table_friction:
            client.changeDynamics(table, -1, lateralFriction=config.lateral_friction)
        boxes = [add_static_box(client, box.half_extents, box.pose, config) for box in static_boxes]
    except BaseException:
        client.disconnect()
        raise
    return client, table, boxes


def add_static_box(client, half_extents, pose: np.ndarray, config: PhysicsConfig) -> int:
    """A static box (a fixture: bin wall, plate) with the objects' friction; returns its body id."""
    import pybullet

    shape = client.createCollisionShape(pybullet.GEOM_BOX, halfExtents=[float(h) for h in half_extents])
    pos, quat = _pose_to_pybullet(pose)
    body = client.createMultiBody(
        baseMass=0, baseCollisionShapeIndex=shape, basePosition=pos, baseOrientation=quat
    )
    client.changeDynamics(body, -1, lateralFriction=config.lateral_friction)
    return body


def drop_and_settle(
    objects: list[PhysicsObject],
    seed: int,
    config: PhysicsConfig = PhysicsConfig(),
    static_boxes: tuple = (),
) -> SettledScene:
    """Drop the objects from random poses above the table and simulate until they rest.

    Args:
        objects: objects in drop order.
        seed: seeds the start poses (the simulation itself is deterministic).
        config: physics parameters.
        static_boxes: fixtures (``synth.fixtures.BoxFixture``: ``half_extents``, ``pose``) that
            objects collide with but never move (bin walls).
    Returns:
        ``SettledScene`` with the objects that stayed on the table.
    """
    if not objects:
        raise InputError("drop_and_settle: no objects")
    rng = np.random.default_rng(seed)
    client, _, _ = open_world(config, static_boxes)
    try:
        rotations = random_rotations(len(objects), rng)
        xy = rng.uniform(-config.drop_half_extent, config.drop_half_extent, size=(len(objects), 2))
        z = config.drop_base_height + config.drop_height_step * np.arange(len(objects))
        bodies = [
            add_object(client, obj, config, make_transform(rotations[i], [xy[i, 0], xy[i, 1], z[i]]))
            for i, obj in enumerate(objects)
        ]
        steps = 0
        while steps < config.max_steps:
            for _ in range(config.check_every):
                client.stepSimulation()
            steps += config.check_every
            if steps >= config.min_steps and all(
                np.linalg.norm(client.getBaseVelocity(b)[0]) < config.settle_speed for b in bodies
            ):
                break
        kept, poses = [], []
        for obj, body in zip(objects, bodies):
            pos, quat = client.getBasePositionAndOrientation(body)
            if np.hypot(pos[0], pos[1]) > config.keep_radius or pos[2] < config.min_height:
                continue
            kept.append(obj.obj_id)
            poses.append(_pybullet_to_pose(pos, quat))
        return SettledScene(kept, np.array(poses).reshape(-1, 4, 4), steps)
    finally:
        client.disconnect()


def _pose_to_pybullet(pose: np.ndarray) -> tuple[list[float], list[float]]:
    from scipy.spatial.transform import Rotation

    return list(map(float, pose[:3, 3])), list(map(float, Rotation.from_matrix(pose[:3, :3]).as_quat()))


def _pybullet_to_pose(pos, quat) -> np.ndarray:
    """(4, 4) transform from a pybullet position and (x, y, z, w) quaternion."""
    from scipy.spatial.transform import Rotation

    return make_transform(Rotation.from_quat(quat).as_matrix(), np.asarray(pos))


def physics_object_for(clean, obj_id: int, visual_file: str | Path, cache_dir: str | Path) -> PhysicsObject:
    """Physics description of a cleaned object (``synth.objects.CleanObject``).

    Convex decompositions (random_urdfs) keep their own pieces as the collision compound; other meshes
    are decomposed once with pybullet's V-HACD into ``cache_dir/NNN_vhacd.obj`` (reused when present).

    Raises:
        PhysicsShapeError: V-HACD cannot decompose the mesh within its memory and time limits.
    """
    src = clean.source
    if src.compound:
        return PhysicsObject(
            obj_id,
            src.path,
            tuple(src.scale),
            tuple(float(c) for c in -clean.com),
            str(visual_file),
            tuple(src.rgba),
        )
    out = Path(cache_dir) / f"{obj_id:03d}_vhacd.obj"
    if not out.is_file():
        # bounded child process, kept by the file's hash: the vetting's run is reused (``synth.vhacd``)
        made = decomposition_for(Path(visual_file).read_bytes(), cache_dir)
        copy_decomposition(made, out)
    return PhysicsObject(
        obj_id, str(out), (1.0, 1.0, 1.0), (0.0, 0.0, 0.0), str(visual_file), tuple(src.rgba)
    )
