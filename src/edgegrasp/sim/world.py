"""A dataset scene in pybullet: its objects at their poses on the table, the camera, renders and removal.

World frame = the dataset's table frame (z up, table top z = 0, metres). A scene comes from a dataset in
GraspNet-1Billion's layout (``edgegrasp synth`` writes one): ``object_id_list.txt``, frame 0's object
poses (``meta/0000.mat``), ``cam0_wrt_table.npy`` and ``models/NNN/textured.obj``. Collision shapes are
V-HACD convex decompositions of ``textured.obj`` (reused from ``synth``'s ``.synth/vhacd/NNN_vhacd.obj``
when present, else made once into a cache folder).

Renders use ``synth``'s renderer and depth-noise model through their public API only:
``edgegrasp.synth.render.SceneRenderer`` (TinyRenderer RGB, depth, label image),
``edgegrasp.synth.depth_noise.add_depth_noise`` / ``DepthNoiseConfig`` (RealSense-like noise) and
``edgegrasp.synth.scene.PhysicsObject``; the physics world is synth's too (``synth.scene.open_world``,
``add_dynamic_body``: the same table, fixtures and object friction). The look is ``synth``'s plain one
(one colour per object, from ``object_library.json`` when the dataset has it). A scene's fixtures (bin
walls, plates, boxes, a wall: ``scenes/scene_XXXX/fixtures.json``, which ``synth`` writes) are replayed as
static boxes: objects rest against them, the camera sees them (their flat colour, label 0), and the
gripper's sweep and its motion collide with them. A dataset without that file is the plain table.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from edgegrasp.data.frame import RGBDFrame
from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.errors import DatasetError
from edgegrasp.geometry.camera import CameraIntrinsics, depth_to_points
from edgegrasp.geometry.rotations import invert_transform, make_transform
from edgegrasp.geometry.workspace import workspace_mask_from_segmentation
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.sim.errors import MissingModelsError
from edgegrasp.sim.gripper import GraspOutcome, SimGrasp, SimGripper, SimGripperConfig
from edgegrasp.synth.depth_noise import DepthNoiseConfig, add_depth_noise
from edgegrasp.synth.fixtures import SceneFixtures, read_scene_fixtures
from edgegrasp.synth.render import RenderLook, SceneRenderer
from edgegrasp.synth.scene import PhysicsConfig, PhysicsObject, PybulletSession, add_dynamic_body, open_world
from edgegrasp.synth.vhacd import PhysicsShapeError, run_vhacd

log = logging.getLogger(__name__)

PALETTE = (
    (0.80, 0.25, 0.20),
    (0.20, 0.55, 0.80),
    (0.30, 0.70, 0.30),
    (0.85, 0.70, 0.20),
    (0.60, 0.35, 0.75),
    (0.90, 0.50, 0.15),
    (0.25, 0.75, 0.70),
    (0.75, 0.40, 0.55),
)
"""Object colours when the dataset has no ``object_library.json`` (by object id)."""
TABLE_RGBA = (0.55, 0.45, 0.35, 1.0)
"""Table colour of the renders (``synth``'s plain table)."""
SYNTH_VHACD = (".synth", "vhacd")
"""Where ``edgegrasp synth`` keeps its V-HACD decompositions (``NNN_vhacd.obj``) under the dataset root."""


@dataclass(frozen=True)
class WorldConfig:
    """Physics and camera of the simulated scenes.

    Attributes:
        physics: ``synth``'s physics (object mass, friction coefficients, time step, and the table bounds
            ``keep_radius`` / ``min_height`` past which an object left the table): the scenes are replayed
            with the physics they were settled in.
        settle_s: simulated time after loading the scene (objects come to rest on the table), s.
        after_attempt_s: simulated time after each attempt, s.
        vhacd_resolution: voxel resolution of pybullet's V-HACD for meshes without a cached decomposition.
        noise: the depth-noise model of the renders (``synth``'s).
        mask_dilation_px: the target mask (label image) grows by this many pixels.
        gripper: the simulated gripper.
    """

    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    settle_s: float = 1.0
    after_attempt_s: float = 0.5
    vhacd_resolution: int = 100_000
    noise: DepthNoiseConfig = field(default_factory=DepthNoiseConfig)
    mask_dilation_px: int = 2
    gripper: SimGripperConfig = field(default_factory=SimGripperConfig)


@dataclass(frozen=True)
class SceneSpec:
    """What the simulator takes from a dataset scene.

    Attributes:
        scene_id: dataset scene id.
        object_ids: (K,) object ids, ``object_id_list.txt`` order.
        names: object id → name (annotation XML).
        model_files: object id → ``models/NNN/textured.obj``.
        poses: object id → (4, 4) model → world (table) pose of frame 0.
        camera_pose: (4, 4) camera → world, OpenCV axes (frame 0).
        intrinsics: frame 0's camera.
        colors: object id → RGBA render colour.
        vhacd_dir: the dataset's V-HACD folder (may not exist).
        fixtures: the scene's static boxes (``synth.fixtures.SceneFixtures``, table frame = world frame),
            None when the dataset did not save them.
    """

    scene_id: int
    object_ids: tuple[int, ...]
    names: dict[int, str]
    model_files: dict[int, Path]
    poses: dict[int, np.ndarray]
    camera_pose: np.ndarray
    intrinsics: CameraIntrinsics
    colors: dict[int, tuple[float, float, float, float]]
    vhacd_dir: Path
    fixtures: SceneFixtures | None = None


@dataclass(frozen=True)
class Observation:
    """One rendered camera frame and what the predictors may use.

    Attributes:
        rgb: (H, W, 3) uint8.
        depth: (H, W) float32 noisy depth, m, 0 = no reading.
        label: (H, W) int32, 0 = background, object id + 1 (GraspNet's label image).
        intrinsics: the camera.
        camera_pose: (4, 4) camera → world.
        workspace: (H, W) bool GraspNet workspace mask (foreground box + 2 cm, depth > 0).
        target: the object to grasp (ordered grasping), None = any (clutter removal).
        target_mask: (H, W) bool, the target's pixels (dilated label image) or None.
        object_poses: object id → (4, 4) model → camera pose (ground truth: the oracle's input only).
    """

    rgb: np.ndarray
    depth: np.ndarray
    label: np.ndarray
    intrinsics: CameraIntrinsics
    camera_pose: np.ndarray
    workspace: np.ndarray
    target: int | None
    target_mask: np.ndarray | None
    object_poses: dict[int, np.ndarray]

    def frame(self) -> RGBDFrame:
        """The predictor's input: the workspace, with the target's mask as the frame's ``target`` when there
        is one (the network and its collision filter see the neighbours; its grasps are the target's)."""
        return RGBDFrame(self.rgb, self.depth, self.intrinsics, mask=self.workspace, label=self.label,
                         target=self.target_mask)

    def scene_points(self) -> np.ndarray:
        """(N, 3) float32 camera-frame points of every pixel with depth (the collision check's cloud)."""
        points = depth_to_points(self.depth, self.intrinsics)
        return points[self.depth > 0]


def _library_colors(root: Path) -> dict[int, tuple[float, float, float, float]]:
    path = root / "object_library.json"
    if not path.is_file():
        return {}
    try:
        entries = json.loads(path.read_text()).get("objects", [])
        return {int(e["obj_id"]): tuple(float(v) for v in e["rgba"]) for e in entries if "rgba" in e}
    except (ValueError, KeyError, TypeError, AttributeError):
        log.warning("%s: unreadable, objects get palette colours", path)
        return {}


def load_scene_spec(dataset: GraspNetDataset, scene_id: int) -> SceneSpec:
    """Read a scene for simulation.

    Raises:
        MissingModelsError: the dataset has no ``models/`` folder or lacks an object's ``textured.obj``.
        DatasetError: the scene's files are missing or malformed.
    """
    from edgegrasp.data.annotations import read_annotations

    layout = dataset.layout
    root = Path(dataset.root)
    if not (root / "models").is_dir():
        raise MissingModelsError(
            f"{root / 'models'}: no models folder; simgrasp needs each object's mesh "
            "(models/NNN/textured.obj)"
        )
    obj_ids = tuple(dataset.object_ids(scene_id))
    files = {i: layout.model_obj(i) for i in obj_ids}
    missing = [str(p) for p in files.values() if not p.is_file()]
    if missing:
        raise MissingModelsError(f"scene {scene_id}: object mesh(es) not found: {', '.join(missing[:3])}")
    poses_cam = dataset.object_poses(scene_id, 0)
    absent = [i for i in obj_ids if i not in poses_cam]
    if absent:
        raise DatasetError(f"scene {scene_id}: frame 0 has no pose for object(s) {absent}")
    cam_to_world = dataset.cam0_wrt_table(scene_id) @ dataset.camera_pose(scene_id, 0)
    try:
        names = {a.obj_id: a.name for a in read_annotations(layout.annotation(scene_id, 0))}
    except DatasetError:
        names = {}
    library = _library_colors(root)
    colors = {i: library.get(i, (*PALETTE[i % len(PALETTE)], 1.0)) for i in obj_ids}
    return SceneSpec(
        scene_id=int(scene_id),
        object_ids=obj_ids,
        names={i: names.get(i, f"object_{i:03d}") for i in obj_ids},
        model_files=files,
        poses={i: cam_to_world @ poses_cam[i] for i in obj_ids},
        camera_pose=cam_to_world,
        intrinsics=dataset.intrinsics(scene_id, 0),
        colors=colors,
        vhacd_dir=root.joinpath(*SYNTH_VHACD),
        fixtures=read_scene_fixtures(layout.scene_dir(scene_id)),
    )


def collision_file(spec: SceneSpec, obj_id: int, cache_dir: Path, resolution: int) -> Path:
    """The object's convex decomposition: ``synth``'s when present, else V-HACD into ``cache_dir``."""
    own = spec.vhacd_dir / f"{obj_id:03d}_vhacd.obj"
    if own.is_file():
        return own
    out = Path(cache_dir) / f"{obj_id:03d}_vhacd.obj"
    if out.is_file():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    try:  # a bounded child process: a flat mesh fails alone with a named error (``synth.vhacd``)
        return run_vhacd(spec.model_files[obj_id], out, resolution)
    except PhysicsShapeError as exc:
        raise PhysicsShapeError(f"object {obj_id:03d} ({spec.model_files[obj_id]}): {exc}") from None


def _centre_of_mass(path: Path) -> np.ndarray:
    """(3,) centre of mass of a mesh file, model frame (its centroid when it is not a closed volume)."""
    import trimesh

    mesh = trimesh.load(str(path), force="mesh", process=False)
    return np.asarray(mesh.center_mass if mesh.is_volume else mesh.centroid, np.float64)


class SimWorld(PybulletSession):
    """One scene in a pybullet client: table, objects, gripper; observe, execute, remove.

    Args:
        spec: the scene.
        config: physics and camera settings.
        cache_dir: where V-HACD decompositions are made when the dataset has none.
    """

    def __init__(self, spec: SceneSpec, config: WorldConfig, cache_dir: Path) -> None:
        self.spec = spec
        self.config = config
        boxes = spec.fixtures.boxes if spec.fixtures is not None else ()
        self.client, self.table, box_bodies = open_world(config.physics, boxes, table_friction=True)
        c = self.client
        self.fixture_bodies: dict[int, str] = {  # body -> "bin_wall 0", ...: static obstacles
            body: f"{box.kind} {k}" for k, (box, body) in enumerate(zip(boxes, box_bodies))
        }
        self._com: dict[int, np.ndarray] = {}
        self._surface: dict[int, np.ndarray] = {}  # object id -> (S, 3) model-frame surface samples
        self.bodies: dict[int, int] = {}
        for obj_id in spec.object_ids:
            self.bodies[obj_id] = self._add_object(obj_id, cache_dir)
        self.gripper = SimGripper(c, config.gripper)
        self.step(config.settle_s)
        self.left_table: list[int] = []
        self.drop_fallen()

    def _add_object(self, obj_id: int, cache_dir: Path) -> int:
        import pybullet

        cfg, c = self.config.physics, self.client
        com = _centre_of_mass(self.spec.model_files[obj_id])
        self._com[obj_id] = com
        shape = c.createCollisionShape(
            pybullet.GEOM_MESH,
            fileName=str(collision_file(self.spec, obj_id, cache_dir, self.config.vhacd_resolution)),
        )
        pose = self.spec.poses[obj_id] @ make_transform(np.eye(3), com)  # world pose of the COM frame
        return add_dynamic_body(c, cfg, shape, pose, com=com, damping=False)

    def close(self) -> None:
        self.gripper.close()
        super().close()

    # ------------------------------------------------------------------ state
    @property
    def object_ids(self) -> tuple[int, ...]:
        """Objects still in the scene, ``object_id_list`` order."""
        return tuple(i for i in self.spec.object_ids if i in self.bodies)

    def step(self, seconds: float) -> None:
        for _ in range(int(round(seconds / self.config.physics.time_step))):
            self.client.stepSimulation()

    def pose(self, obj_id: int) -> np.ndarray:
        """(4, 4) model → world pose of an object now."""
        pos, quat = self.client.getBasePositionAndOrientation(self.bodies[obj_id])
        from scipy.spatial.transform import Rotation

        com_pose = make_transform(Rotation.from_quat(quat).as_matrix(), np.asarray(pos))
        return com_pose @ make_transform(np.eye(3), -self._com[obj_id])

    def remove(self, obj_ids) -> None:
        for obj_id in obj_ids:
            body = self.bodies.pop(obj_id, None)
            if body is not None:
                self.client.removeBody(body)

    def drop_fallen(self) -> list[int]:
        """Remove the objects that left the table (``keep_radius``, ``min_height``); their ids."""
        cfg = self.config.physics
        gone = []
        for obj_id in self.object_ids:
            p = self.pose(obj_id)[:3, 3]
            if np.hypot(p[0], p[1]) > cfg.keep_radius or p[2] < cfg.min_height:
                gone.append(obj_id)
        self.remove(gone)
        self.left_table.extend(gone)
        return gone

    # ------------------------------------------------------------------ camera
    def observe(self, rng: np.random.Generator, target: int | None = None) -> Observation:
        """Render the camera frame of the scene as it is now (``synth``'s renderer and depth noise)."""
        spec = self.spec
        ids = self.object_ids
        objects = [
            PhysicsObject(
                i,
                str(spec.model_files[i]),
                (1.0, 1.0, 1.0),
                (0.0, 0.0, 0.0),
                str(spec.model_files[i]),
                spec.colors[i],
            )
            for i in ids
        ]
        poses = np.array([self.pose(i) for i in ids]).reshape(-1, 4, 4)
        fixtures = spec.fixtures if spec.fixtures is not None and spec.fixtures.boxes else None
        look = RenderLook(fixtures=fixtures) if fixtures is not None else None  # flat colours, label 0
        with SceneRenderer(objects, poses, TABLE_RGBA, look=look) as renderer:
            shot = renderer.render(spec.camera_pose, spec.intrinsics, rng)
        depth = add_depth_noise(shot.depth, spec.intrinsics, rng, self.config.noise)
        points = depth_to_points(depth, spec.intrinsics)
        workspace = workspace_mask_from_segmentation(points, shot.label, spec.camera_pose)
        target_mask = None
        if target is not None:
            target_mask = _dilate(shot.label == target + 1, self.config.mask_dilation_px) & (depth > 0)
        world_to_cam = invert_transform(spec.camera_pose)
        return Observation(
            rgb=shot.rgb,
            depth=depth.astype(np.float32),
            label=shot.label,
            intrinsics=spec.intrinsics,
            camera_pose=spec.camera_pose,
            workspace=workspace,
            target=target,
            target_mask=target_mask,
            object_poses={i: world_to_cam @ p for i, p in zip(ids, poses)},
        )

    # ------------------------------------------------------------------ grasping
    def _sim_grasp(self, grasp: GraspSet) -> SimGrasp:
        world = grasp[:1].transformed(self.spec.camera_pose)
        return SimGrasp(
            world.rotations[0], world.translations[0], float(world.widths[0]), float(world.depths[0])
        )

    def grasp_geometry(self, grasp: GraspSet, score_rank: int) -> dict:
        """The first grasp (camera frame) against the objects as they stand now
        (:func:`edgegrasp.sim.failures.grasp_geometry`: nearest object, centre–COM offsets, extent between
        the fingers, approach from straight down, depth, height, ``score_rank``; and the nearest object's
        ``object_name``)."""
        from edgegrasp.sim.failures import grasp_geometry, surface_samples

        g = self._sim_grasp(grasp)
        objects = {}
        for obj_id in self.object_ids:
            if obj_id not in self._surface:
                self._surface[obj_id] = surface_samples(str(self.spec.model_files[obj_id]))
            pose = self.pose(obj_id)
            world = self._surface[obj_id] @ pose[:3, :3].T + pose[:3, 3]
            objects[obj_id] = (world, pose[:3, :3] @ self._com[obj_id] + pose[:3, 3])
        geometry = grasp_geometry(g.rotation, g.translation, g.width, g.depth, objects, score_rank)
        if geometry:
            geometry["object_name"] = self.spec.names.get(geometry["object_id"], "")
        return geometry

    def sweep_is_free(self, grasp: GraspSet) -> bool:
        """Whether the first grasp (camera frame) passes the gripper's exact kinematic sweep now (the
        ground-truth collision test; the gripper is parked again afterwards)."""
        obstacles = {
            self.table: "the table",
            **{b: f"the fixture {name}" for b, name in self.fixture_bodies.items()},
            **{b: f"object {i}" for i, b in self.bodies.items()},
        }
        try:
            return self.gripper.sweep(self._sim_grasp(grasp), obstacles) is None
        finally:
            self.gripper.park()

    def try_grasp(self, grasp: GraspSet, target: int | None = None) -> GraspOutcome:
        """Execute the first grasp of ``grasp`` (camera frame) and put the scene back as it was: what it
        would do, with nothing taken out (pybullet's in-memory ``saveState`` / ``restoreState``; the
        gripper is parked again). For labelling several candidates from one state."""
        state = self.client.saveState()
        try:
            return self.gripper.execute(self._sim_grasp(grasp), dict(self.bodies), self.table, target,
                                        park=False, fixtures=self.fixture_bodies)
        finally:
            self.client.restoreState(stateId=state)
            self.client.removeState(state)
            self.gripper.park()

    def execute(self, grasp: GraspSet, target: int | None = None) -> tuple[GraspOutcome, list[int]]:
        """Execute the first grasp of ``grasp`` (camera frame): lifted objects are taken out of the scene,
        the rest settles. Returns the outcome and the ids of objects that left the table meanwhile."""
        outcome = self.gripper.execute(
            self._sim_grasp(grasp),
            dict(self.bodies),
            self.table,
            target,
            park=False,
            fixtures=self.fixture_bodies,
        )
        self.remove(outcome.held_ids)
        self.gripper.park()
        self.step(self.config.after_attempt_s)
        return outcome, self.drop_fallen()


def _dilate(mask: np.ndarray, pixels: int) -> np.ndarray:
    if pixels <= 0:
        return mask
    from scipy import ndimage

    return ndimage.binary_dilation(mask, iterations=int(pixels))
