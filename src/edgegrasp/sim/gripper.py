"""A free-floating parallel-jaw gripper in pybullet, built from a :class:`GripperSpec`, and one grasp's run.

Geometry (gripper frame = graspnetAPI's: x approach, y closing, z height; metres), the model-free collision
detector's boxes (``grasp.collision``), which are a real gripper's: fixed fingers of length
``finger_length`` L whose tips reach the grasp's ``depth`` d along the approach::

    fingers  x ∈ (d − L, d),          |y| ∈ (q, q + F),   |z| < H/2   (q = half opening, joint position)
    palm     x ∈ (d − L − F, d − L),  |y| < W/2 + F,      |z| < H/2   (W = max_width)

with F = ``finger_width``, H = ``height``. The pybullet body frame is the **tip frame**: the grasp frame
moved by d along the approach, so that one body serves grasps of every depth; its pose for a grasp
``(R, t, d)`` is ``(R, t + d·R[:, 0])`` (:func:`tip_pose`). The fingers are two prismatic joints along ±y,
position-controlled with a force limit; the body is held by a fixed constraint whose target moves
(free-floating: no arm, gravity is carried by the constraint).

One grasp (:meth:`SimGripper.execute`): a kinematic sweep from the pre-grasp pose (``pregrasp_distance``
behind the grasp along −approach) to the grasp checks for penetration of the opened gripper into the
table or any object (a gripper that starts inside an object, or hits one on the way: ``collided``); then,
simulated: approach, close with ``grip_force``, lift ``lift_height`` straight up, hold, shake gently.
The outcome is ``success`` when an object (the target, when one is given) touches both fingers and is
lifted by at least ``success_lift_fraction`` of the lift; otherwise ``empty`` (the fingers closed on
nothing), ``slipped`` (something was between the fingers after closing but not at the end) or ``missed``
(another object than the target was lifted).
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from edgegrasp.errors import InputError
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec
from edgegrasp.grasp.table_lift import clearing_depths

Reason = Literal["success", "collided", "empty", "slipped", "missed", "no_grasp"]
"""Why an attempt ended: ``no_grasp`` is the predictor's (no grasp to execute), the others the gripper's."""
FAILURE_REASONS: tuple[str, ...] = ("collided", "empty", "slipped", "missed", "no_grasp")
FINGER_JOINTS = (0, 1)
"""Joint (= link) indices of the +y and −y fingers."""


@dataclass(frozen=True)
class SimGripperConfig:
    """The simulated gripper and its motion; every threshold of one grasp's run.

    Attributes:
        spec: box geometry (the evaluator's gripper by default).
        palm_mass, finger_mass: kg.
        finger_friction: lateral friction of the finger pads (pybullet multiplies it with the object's).
        grip_force: force limit of each finger's position controller, N.
        finger_speed: closing speed of each finger, m/s.
        open_margin: the fingers open this much wider than the grasp's width (total, m), capped at
            ``spec.max_width``.
        pregrasp_distance: start this far behind the grasp along −approach, m.
        approach_speed: m/s.
        close_s: time given to closing, s.
        lift_height: straight-up lift, m (paper: 15 cm).
        lift_speed: m/s.
        hold_s: hold after the lift, s.
        shake_amplitude: horizontal shake amplitude, m.
        shake_frequency: Hz.
        shake_cycles: full shake periods (along x then along y of the world).
        constraint_force: largest force of the constraint that carries the gripper, N.
        collision_tolerance: penetration of the opened gripper into the table or an object tolerated by the
            kinematic sweep, m.
        sweep_step: spacing of the sweep's poses along the approach, m.
        reach_tolerance: the gripper must end the approach within this distance of the grasp pose, m
            (further: something blocked it, ``collided``).
        success_lift_fraction: a held object must rise by this share of ``lift_height``.
    """

    spec: GripperSpec = GRASPNET_GRIPPER
    palm_mass: float = 0.5
    finger_mass: float = 0.05
    finger_friction: float = 1.0
    grip_force: float = 20.0
    finger_speed: float = 0.1
    open_margin: float = 0.01
    pregrasp_distance: float = 0.10
    approach_speed: float = 0.10
    close_s: float = 0.6
    lift_height: float = 0.15
    lift_speed: float = 0.15
    hold_s: float = 0.5
    shake_amplitude: float = 0.01
    shake_frequency: float = 2.0
    shake_cycles: int = 2
    constraint_force: float = 300.0
    collision_tolerance: float = 0.002
    sweep_step: float = 0.005
    reach_tolerance: float = 0.01
    success_lift_fraction: float = 0.5

    def __post_init__(self) -> None:
        for name in (
            "palm_mass",
            "finger_mass",
            "grip_force",
            "finger_speed",
            "pregrasp_distance",
            "approach_speed",
            "close_s",
            "lift_height",
            "lift_speed",
            "constraint_force",
            "sweep_step",
            "reach_tolerance",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise InputError(f"SimGripperConfig.{name} must be > 0, got {value}")
        for name in (
            "finger_friction",
            "open_margin",
            "hold_s",
            "shake_amplitude",
            "shake_frequency",
            "shake_cycles",
            "collision_tolerance",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise InputError(f"SimGripperConfig.{name} must be ≥ 0, got {value}")
        if not 0 < self.success_lift_fraction <= 1:
            raise InputError(
                f"SimGripperConfig.success_lift_fraction must be in (0, 1], got {self.success_lift_fraction}"
            )


@dataclass(frozen=True)
class SimGrasp:
    """One grasp to execute, in the world (table) frame: z up, table top at z = 0, metres.

    Attributes:
        rotation: (3, 3) columns = approach (x), closing (y), height (z) axes.
        translation: (3,) grasp centre, m.
        width: opening width, m.
        depth: fingertips at ``translation + depth · rotation[:, 0]``, m.
    """

    rotation: np.ndarray
    translation: np.ndarray
    width: float
    depth: float


@dataclass(frozen=True)
class GraspOutcome:
    """What one executed grasp did.

    Attributes:
        reason: ``success`` or the failure reason (``collided``, ``empty``, ``slipped``, ``missed``).
        held_ids: object ids between the fingers and lifted at the end.
        touched_ids: object ids in contact with both fingers right after closing.
        detail: a human-readable line (what was hit, by how much).
        steps: simulation steps run.
    """

    reason: Reason
    held_ids: tuple[int, ...] = ()
    touched_ids: tuple[int, ...] = ()
    detail: str = ""
    steps: int = 0

    @property
    def success(self) -> bool:
        return self.reason == "success"


@dataclass
class _Run:
    """Mutable state of one execution (steps taken)."""

    steps: int = 0
    heights0: dict[int, float] = field(default_factory=dict)


def tip_pose(rotation: np.ndarray, translation: np.ndarray, depth: float) -> np.ndarray:
    """(4, 4) pose of the gripper body (tip frame) for a grasp: rotation R, origin ``t + depth · R[:, 0]``."""
    pose = np.eye(4)
    pose[:3, :3] = np.asarray(rotation, np.float64)
    pose[:3, 3] = np.asarray(translation, np.float64) + float(depth) * pose[:3, 0]
    return pose


def open_half_width(width: float, config: SimGripperConfig) -> float:
    """Finger joint position (half opening, m) before closing on a grasp of ``width`` m."""
    return float(min(config.spec.max_width, max(width, 0.0) + config.open_margin) / 2)


def gripper_corners(
    rotations: np.ndarray,
    translations: np.ndarray,
    widths: np.ndarray,
    depths: np.ndarray,
    config: SimGripperConfig,
) -> np.ndarray:
    """Corners of the simulated gripper's boxes, opened for each grasp (see the module docstring).

    Args:
        rotations: (N, 3, 3) grasp rotations; translations: (N, 3) grasp centres, m.
        widths, depths: (N,) grasp widths and depths, m.
        config: the gripper (opening = :func:`open_half_width`).
    Returns:
        (N, 24, 3) float64 corners in the grasps' frame: +y finger (8), −y finger (8), palm (8).
    """
    spec = config.spec
    length, thick, height = spec.finger_length, spec.finger_width, spec.height
    w = np.asarray(widths, np.float64).reshape(-1)
    d = np.asarray(depths, np.float64).reshape(-1)
    q = np.minimum(spec.max_width, np.maximum(w, 0.0) + config.open_margin) / 2  # (N,) half openings
    n = len(w)
    ones, half_w = np.ones(n), spec.max_width / 2 + thick
    boxes = [  # (lo, hi) per box, each (N, 3)
        (np.stack([d - length, q, -height / 2 * ones], 1), np.stack([d, q + thick, height / 2 * ones], 1)),
        (np.stack([d - length, -q - thick, -height / 2 * ones], 1), np.stack([d, -q, height / 2 * ones], 1)),
        (
            np.stack([d - length - thick, -half_w * ones, -height / 2 * ones], 1),
            np.stack([d - length, half_w * ones, height / 2 * ones], 1),
        ),
    ]
    signs = np.array([[a, b, c] for a in (0, 1) for b in (0, 1) for c in (0, 1)], np.float64)  # (8, 3)
    local = np.concatenate([lo[:, None] + signs[None] * (hi - lo)[:, None] for lo, hi in boxes], axis=1)
    return (
        np.einsum("nij,nkj->nki", np.asarray(rotations, np.float64), local)
        + np.asarray(translations, np.float64)[:, None, :]
    )


def depths_clear_of_table(grasps: GraspSet, camera_pose: np.ndarray, config: SimGripperConfig,
                          clearance: float) -> np.ndarray:
    """(N,) m: each grasp's depth, made shallower where its opened gripper (:func:`gripper_corners`) would
    come closer than ``clearance`` to the table (world z = 0): the gripper keeps its orientation, centre
    and width and moves back along its approach until its lowest corner is ``clearance`` above the table
    (a flat object is then grasped with the fingertips just above the table;
    ``grasp.table_lift.clearing_depths``). −inf where the approach does not point down at all (and metres
    below any real depth where it points down by a hair).

    Args:
        grasps: N grasps, camera frame, m.
        camera_pose: (4, 4) camera → world, world z up, the table top at z = 0.
    """
    world = grasps.transformed(camera_pose)
    corners = gripper_corners(world.rotations, world.translations, world.widths, world.depths, config)
    rise_per_depth = np.maximum(-world.rotations[:, 2, 0], 0.0)  # the tips rise by this per m less depth
    return clearing_depths(grasps.depths, corners[:, :, 2].min(axis=1), rise_per_depth, clearance)


def gripper_urdf(spec: GripperSpec, config: SimGripperConfig) -> str:
    """URDF text of the gripper (tip frame at the body origin; see the module docstring)."""
    length, thick, height = spec.finger_length, spec.finger_width, spec.height
    palm_y = spec.max_width + 2 * thick

    def box_inertia(mass: float, sx: float, sy: float, sz: float) -> str:
        ixx, iyy, izz = (mass * (b * b + c * c) / 12 for b, c in ((sy, sz), (sx, sz), (sx, sy)))
        return f'<inertia ixx="{ixx:.3e}" iyy="{iyy:.3e}" izz="{izz:.3e}" ixy="0" ixz="0" iyz="0"/>'

    def geometry(xyz: str, size: str) -> str:
        body = f'<origin xyz="{xyz}"/><geometry><box size="{size}"/></geometry>'
        return f"<collision>{body}</collision><visual>{body}</visual>"

    finger_size = f"{length} {thick} {height}"
    fingers = []
    for name, sign in (("finger_pos", 1), ("finger_neg", -1)):
        fingers.append(
            f'<link name="{name}"><inertial><origin xyz="0 {sign * thick / 2} 0"/>'
            f'<mass value="{config.finger_mass}"/>{box_inertia(config.finger_mass, length, thick, height)}'
            f"</inertial>{geometry(f'0 {sign * thick / 2} 0', finger_size)}</link>"
            f'<joint name="{name}_joint" type="prismatic"><parent link="palm"/><child link="{name}"/>'
            f'<origin xyz="{-length / 2} 0 0"/><axis xyz="0 {sign} 0"/>'
            f'<limit lower="0" upper="{spec.max_width / 2}" effort="{config.grip_force}" '
            f'velocity="{config.finger_speed}"/></joint>'
        )
    palm = (
        f'<link name="palm"><inertial><origin xyz="0 0 0"/><mass value="{config.palm_mass}"/>'
        f"{box_inertia(config.palm_mass, thick, palm_y, height)}</inertial>"
        f"{geometry(f'{-length - thick / 2} 0 0', f'{thick} {palm_y} {height}')}</link>"
    )
    return f'<?xml version="1.0"?><robot name="edgegrasp_gripper">{palm}{"".join(fingers)}</robot>'


def _quat(rotation: np.ndarray) -> list[float]:
    from scipy.spatial.transform import Rotation

    return [float(v) for v in Rotation.from_matrix(np.asarray(rotation, np.float64)).as_quat()]


class SimGripper:
    """The gripper body in one pybullet client (loaded once, parked out of the way between grasps).

    Args:
        client: a ``pybullet_utils.bullet_client.BulletClient`` (the world's).
        config: geometry, forces and motion.
    """

    PARK_POSITION = (0.0, 0.0, 5.0)
    """Where the gripper waits between grasps, m (far above the table)."""

    def __init__(self, client, config: SimGripperConfig = SimGripperConfig()) -> None:
        import pybullet

        self.client = client
        self.config = config
        self.time_step = float(client.getPhysicsEngineParameters()["fixedTimeStep"])
        """The client's simulation step, s (the world sets it; the gripper's motions are timed by it)."""
        self._tmp = tempfile.TemporaryDirectory(prefix="edgegrasp_gripper_")
        urdf = Path(self._tmp.name) / "gripper.urdf"
        urdf.write_text(gripper_urdf(config.spec, config))
        self.body = client.loadURDF(
            str(urdf), basePosition=list(self.PARK_POSITION), flags=pybullet.URDF_USE_INERTIA_FROM_FILE
        )
        for link in (-1, *FINGER_JOINTS):
            client.changeDynamics(self.body, link, lateralFriction=config.finger_friction)
        self._constraint = client.createConstraint(
            self.body, -1, -1, -1, pybullet.JOINT_FIXED, [0, 0, 0], [0, 0, 0], list(self.PARK_POSITION)
        )
        self.park()

    def close(self) -> None:
        self._tmp.cleanup()

    # ------------------------------------------------------------------ kinematics
    def set_pose(self, pose: np.ndarray, half_opening: float) -> None:
        """Teleport the body (tip frame, (4, 4) world pose) with both fingers at ``half_opening`` m."""
        c = self.client
        c.resetBasePositionAndOrientation(self.body, [float(v) for v in pose[:3, 3]], _quat(pose[:3, :3]))
        c.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0])
        for j in FINGER_JOINTS:
            c.resetJointState(self.body, j, half_opening, 0.0)
        self._hold_fingers(half_opening, self.config.grip_force)
        self._move_constraint(pose)

    def park(self) -> None:
        pose = np.eye(4)
        pose[:3, 3] = self.PARK_POSITION
        self.set_pose(pose, self.config.spec.max_width / 2)

    def finger_positions(self) -> np.ndarray:
        """(2,) joint positions (half openings) of the +y and −y fingers, m."""
        return np.array([self.client.getJointState(self.body, j)[0] for j in FINGER_JOINTS])

    def penetration(self, bodies: list[int]) -> tuple[float, int | None]:
        """Deepest penetration (m, ≥ 0) of the gripper into any of ``bodies`` at its current pose, and the
        body hit (None when nothing penetrates)."""
        self.client.performCollisionDetection()
        worst, hit = 0.0, None
        for body in bodies:
            for point in self.client.getClosestPoints(self.body, body, 0.0):
                if -point[8] > worst:
                    worst, hit = -point[8], body
        return worst, hit

    # ------------------------------------------------------------------ dynamics
    def _hold_fingers(self, target: float, force: float) -> None:
        import pybullet

        for j in FINGER_JOINTS:
            self.client.setJointMotorControl2(
                self.body,
                j,
                pybullet.POSITION_CONTROL,
                targetPosition=target,
                force=force,
                maxVelocity=self.config.finger_speed,
            )

    def _move_constraint(self, pose: np.ndarray) -> None:
        self.client.changeConstraint(
            self._constraint,
            [float(v) for v in pose[:3, 3]],
            jointChildFrameOrientation=_quat(pose[:3, :3]),
            maxForce=self.config.constraint_force,
        )

    def _follow(self, poses: np.ndarray, run: _Run) -> None:
        """Move the constraint target through (K, 4, 4) poses, one simulation step each."""
        for pose in poses:
            self._move_constraint(pose)
            self.client.stepSimulation()
            run.steps += 1

    def _wait(self, seconds: float, run: _Run) -> None:
        for _ in range(int(round(seconds / self.time_step))):
            self.client.stepSimulation()
            run.steps += 1

    def _segment(self, start: np.ndarray, end: np.ndarray, speed: float) -> np.ndarray:
        """(K, 4, 4) poses from ``start`` to ``end`` (same rotation) at ``speed`` m/s."""
        distance = float(np.linalg.norm(end[:3, 3] - start[:3, 3]))
        k = max(1, int(np.ceil(distance / speed / self.time_step)))
        poses = np.repeat(start[None], k, axis=0)
        s = (np.arange(1, k + 1) / k)[:, None]
        poses[:, :3, 3] = start[:3, 3] + s * (end[:3, 3] - start[:3, 3])
        return poses

    def _shake_poses(self, centre: np.ndarray) -> np.ndarray:
        cfg = self.config
        if cfg.shake_cycles == 0 or cfg.shake_amplitude == 0 or cfg.shake_frequency == 0:
            return centre[None]
        k = int(round(1.0 / cfg.shake_frequency / self.time_step))
        phase = np.sin(2 * np.pi * np.arange(1, k + 1) / k)
        out = []
        for cycle in range(cfg.shake_cycles):
            axis = np.eye(3)[cycle % 2]
            poses = np.repeat(centre[None], k, axis=0)
            poses[:, :3, 3] += cfg.shake_amplitude * phase[:, None] * axis
            out.append(poses)
        return np.concatenate(out)

    def _between_fingers(self, object_bodies: dict[int, int]) -> tuple[int, ...]:
        """Object ids in contact with both fingers now."""
        c = self.client
        out = []
        for obj_id, body in object_bodies.items():
            if all(c.getContactPoints(self.body, body, j, -1) for j in FINGER_JOINTS):
                out.append(obj_id)
        return tuple(sorted(out))

    def sweep(self, grasp: SimGrasp, obstacles: dict[int, str]) -> str | None:
        """Kinematic check of the opened gripper from pre-grasp to grasp; a failure detail or None."""
        cfg = self.config
        end = tip_pose(grasp.rotation, grasp.translation, grasp.depth)
        start = end.copy()
        start[:3, 3] -= cfg.pregrasp_distance * end[:3, 0]
        half = open_half_width(grasp.width, cfg)
        k = max(2, int(np.ceil(cfg.pregrasp_distance / cfg.sweep_step)) + 1)
        for i, s in enumerate(np.linspace(0.0, 1.0, k)):
            pose = start.copy()
            pose[:3, 3] = start[:3, 3] + s * (end[:3, 3] - start[:3, 3])
            self.set_pose(pose, half)
            depth, body = self.penetration(list(obstacles))
            if depth > cfg.collision_tolerance:
                where = (
                    "the pre-grasp pose is inside"
                    if i == 0
                    else (f"{(1 - s) * cfg.pregrasp_distance * 100:.1f} cm before the grasp the gripper hits")
                )
                return f"{where} {obstacles[body]} ({depth * 1000:.1f} mm deep)"
        return None

    def execute(
        self,
        grasp: SimGrasp,
        object_bodies: dict[int, int],
        table_body: int,
        target: int | None = None,
        park: bool = True,
        fixtures: dict[int, str] | None = None,
    ) -> GraspOutcome:
        """Run one grasp (world frame) on the objects ``{object id: body id}``; see the module docstring.
        ``fixtures`` ({body id: name}) are static obstacles of the sweep, as the table is.

        The objects are left where the grasp put them: held ones still between the fingers, lifted, for the
        caller to remove before it parks the gripper (``park=False``; :meth:`park`).
        """
        obstacles = {
            table_body: "the table",
            **{b: f"the fixture {name}" for b, name in (fixtures or {}).items()},
            **{b: f"object {i}" for i, b in object_bodies.items()},
        }
        blocked = self.sweep(grasp, obstacles)
        if blocked is not None:
            self.park()
            return GraspOutcome("collided", detail=blocked)
        run = _Run(heights0={i: self._height(b) for i, b in object_bodies.items()})
        outcome = self._dynamic(grasp, object_bodies, target, run)
        if park:
            self.park()
        return outcome

    def _height(self, body: int) -> float:
        return float(self.client.getBasePositionAndOrientation(body)[0][2])

    def _dynamic(
        self, grasp: SimGrasp, object_bodies: dict[int, int], target: int | None, run: _Run
    ) -> GraspOutcome:
        cfg = self.config
        end = tip_pose(grasp.rotation, grasp.translation, grasp.depth)
        start = end.copy()
        start[:3, 3] -= cfg.pregrasp_distance * end[:3, 0]
        self.set_pose(start, open_half_width(grasp.width, cfg))
        self._follow(self._segment(start, end, cfg.approach_speed), run)
        self._wait(0.1, run)
        reached = np.asarray(self.client.getBasePositionAndOrientation(self.body)[0])
        miss = float(np.linalg.norm(reached - end[:3, 3]))
        if miss > cfg.reach_tolerance:
            return GraspOutcome(
                "collided", detail=f"the approach stopped {miss * 100:.1f} cm short", steps=run.steps
            )
        self._hold_fingers(0.0, cfg.grip_force)
        self._wait(cfg.close_s, run)
        touched = self._between_fingers(object_bodies)
        if not touched:
            return GraspOutcome("empty", detail="the fingers closed on nothing", steps=run.steps)
        top = end.copy()
        top[:3, 3] += [0.0, 0.0, cfg.lift_height]
        self._follow(self._segment(end, top, cfg.lift_speed), run)
        self._wait(cfg.hold_s, run)
        self._follow(self._shake_poses(top), run)
        self._follow(top[None].repeat(int(round(0.1 / self.time_step)), axis=0), run)
        return self._judge(object_bodies, target, touched, run)

    def _judge(
        self, object_bodies: dict[int, int], target: int | None, touched: tuple[int, ...], run: _Run
    ) -> GraspOutcome:
        cfg = self.config
        rise = cfg.success_lift_fraction * cfg.lift_height
        between = self._between_fingers(object_bodies)
        held = tuple(i for i in between if self._height(object_bodies[i]) - run.heights0[i] >= rise)
        if not held:
            return GraspOutcome(
                "slipped", (), touched, detail=f"object(s) {list(touched)} fell out", steps=run.steps
            )
        if target is not None and target not in held:
            return GraspOutcome(
                "missed",
                held,
                touched,
                detail=f"lifted object(s) {list(held)}, not the target {target}",
                steps=run.steps,
            )
        return GraspOutcome(
            "success", held, touched, detail=f"lifted object(s) {list(held)}", steps=run.steps
        )
