"""Cameras on a cap above the table and headless rendering (pybullet TinyRenderer): RGB, depth, labels.

Camera frames use OpenCV / GraspNet axes (x right, y down, z forward); poses are camera → table.
Depth is z-depth along the optical axis in metres (what RealSense and GraspNet store), 0 = no reading.

TinyRenderer's raster is one row off the textbook K → OpenGL projection (measured in the synthetic
data study: median 0.22 mm error at 1280×720); building the projection with ``cy + 1`` makes
back-projected depth land on the meshes to about a micrometre. ``TINY_RENDERER_ROW_SHIFT`` is that fix.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image

from edgegrasp.geometry.camera import CameraIntrinsics
from edgegrasp.synth.scene import PhysicsObject, PybulletSession, connect
from edgegrasp.synth.visual_mesh import write_box_obj

GRASPNET_REALSENSE = CameraIntrinsics(927.17, 927.37, 651.32, 349.62, 1280, 720)
"""GraspNet-1Billion's RealSense D435 intrinsics at 1280×720 (reference A.2)."""
TINY_RENDERER_ROW_SHIFT = 1.0
"""Pixels added to cy in the GL projection to undo TinyRenderer's one-row raster offset."""
NEAR_PLANE = 0.05
"""GL near clipping plane, m."""
FAR_PLANE = 4.0
"""GL far clipping plane, m; depth buffer values at or beyond it are 'no reading'."""
TABLE_HALF_EXTENT = 1.0
"""Half side of the rendered table top, m (fills the views; the evaluator's table is 1 × 1 m)."""
FLOOR_HALF_EXTENT = 3.0
"""Half side of the floor drawn below a smaller table, m."""
TABLE_THICKNESS = 0.02
"""Rendered table slab thickness, m (top face at z = 0)."""
UP = np.array([0.0, 0.0, 1.0])
"""World up (table normal) used to orient cameras."""


@dataclass(frozen=True)
class CameraCapConfig:
    """Random camera views on a spherical cap looking at the table centre.

    Attributes:
        radius: (min, max) distance from the look-at point, m.
        elevation_deg: (min, max) elevation above the table plane, degrees (90 = straight down).
        target_jitter: the look-at point is uniform in a square of this half side, m.
        roll_deg: camera roll about its optical axis is uniform in ±this, degrees.
    """

    radius: tuple[float, float] = (0.45, 0.7)
    elevation_deg: tuple[float, float] = (40.0, 85.0)
    target_jitter: float = 0.03
    roll_deg: float = 10.0


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = UP, roll: float = 0.0) -> np.ndarray:
    """Camera → world (4, 4) pose, OpenCV axes, looking from ``eye`` at ``target`` (m), rolled by ``roll``."""
    eye, target = np.asarray(eye, np.float64), np.asarray(target, np.float64)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = np.cos(roll), np.sin(roll)
    x, y = c * x + s * y, -s * x + c * y
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, y, z], axis=1)
    pose[:3, 3] = eye
    return pose


def sample_camera_poses(
    n: int, rng: np.random.Generator, config: CameraCapConfig = CameraCapConfig()
) -> np.ndarray:
    """(n, 4, 4) float64 camera → table poses on the cap, azimuths spread evenly with a random start."""
    azimuth = rng.uniform(0, 2 * np.pi) + 2 * np.pi * (np.arange(n) + rng.uniform(-0.3, 0.3, n)) / max(n, 1)
    elevation = np.deg2rad(rng.uniform(*config.elevation_deg, n))
    radius = rng.uniform(*config.radius, n)
    target = np.concatenate(
        [rng.uniform(-config.target_jitter, config.target_jitter, (n, 2)), np.zeros((n, 1))], 1
    )
    direction = np.stack(
        [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)], axis=1
    )
    roll = np.deg2rad(rng.uniform(-config.roll_deg, config.roll_deg, n))
    return np.stack(
        [look_at(target[i] + radius[i] * direction[i], target[i], roll=roll[i]) for i in range(n)]
    )


def gl_view_matrix(camera_pose: np.ndarray) -> list[float]:
    """pybullet view matrix (column-major 16 floats) of an OpenCV camera → world pose."""
    gl_pose = camera_pose.copy()
    gl_pose[:3, 1:3] *= -1  # OpenGL camera: y up, looking along -z
    return np.linalg.inv(gl_pose).T.reshape(-1).tolist()


def gl_projection_matrix(
    intrinsics: CameraIntrinsics,
    near: float = NEAR_PLANE,
    far: float = FAR_PLANE,
    row_shift: float = TINY_RENDERER_ROW_SHIFT,
) -> list[float]:
    """pybullet projection matrix (column-major) reproducing pinhole K at the intrinsics' image size."""
    w, h = intrinsics.width, intrinsics.height
    cy = intrinsics.cy + row_shift
    proj = np.array(
        [
            [2 * intrinsics.fx / w, 0.0, 1 - 2 * intrinsics.cx / w, 0.0],
            [0.0, 2 * intrinsics.fy / h, 2 * cy / h - 1, 0.0],
            [0.0, 0.0, -(far + near) / (far - near), -2 * far * near / (far - near)],
            [0.0, 0.0, -1.0, 0.0],
        ]
    )
    return proj.T.reshape(-1).tolist()


def zbuffer_to_depth(zbuf: np.ndarray, near: float = NEAR_PLANE, far: float = FAR_PLANE) -> np.ndarray:
    """OpenGL depth buffer in [0, 1] → z-depth in metres; 0 where nothing was drawn (zbuf ≥ 1)."""
    z = np.asarray(zbuf, np.float64)
    depth = far * near / (far - (far - near) * z)
    return np.where(z < 1.0, depth, 0.0).astype(np.float32)


@dataclass(frozen=True)
class RenderedView:
    """One rendered camera view.

    Attributes:
        rgb: (H, W, 3) uint8.
        depth: (H, W) float32 z-depth, m, 0 = nothing.
        label: (H, W) int32, 0 = table/background, object id + 1 (GraspNet's label PNG).
        depth_drop: (H, W) float32 share of each pixel's depth readings lost to its material (shiny
            fixtures, ``FixtureLook.depth_drop``; for ``depth_noise.add_depth_noise``), None when no
            drawn body has one.
    """

    rgb: np.ndarray
    depth: np.ndarray
    label: np.ndarray
    depth_drop: np.ndarray | None = None


@dataclass(frozen=True)
class LightConfig:
    """TinyRenderer Lambert lighting, randomised per view.

    Attributes:
        elevation_deg: (min, max) light elevation, degrees.
        ambient, diffuse, specular: lighting coefficients.
    """

    elevation_deg: tuple[float, float] = (45.0, 85.0)
    ambient: float = 0.5
    diffuse: float = 0.5
    specular: float = 0.05


def write_tiled_quad(path: str | Path, half_extent: float, z: float, tiles: int) -> None:
    """An OBJ square |x|, |y| ≤ half_extent at height z (m), normal +z, its texture mirror-tiled
    ``tiles`` × ``tiles`` times (neighbouring tiles flipped, so any image tiles without seams)."""
    lines, vts, faces = [], [], []
    step = 2 * half_extent / tiles
    k = 1
    for i in range(tiles):
        for j in range(tiles):
            x0, y0 = -half_extent + i * step, -half_extent + j * step
            us = (0.0, 1.0) if i % 2 == 0 else (1.0, 0.0)
            vs = (0.0, 1.0) if j % 2 == 0 else (1.0, 0.0)
            for dx, dy, u, v in (
                (0, 0, us[0], vs[0]),
                (1, 0, us[1], vs[0]),
                (1, 1, us[1], vs[1]),
                (0, 1, us[0], vs[1]),
            ):
                lines.append(f"v {x0 + dx * step:.6f} {y0 + dy * step:.6f} {z:.6f}")
                vts.append(f"vt {u} {v}")
            faces += [
                f"f {k}/{k} {k + 1}/{k + 1} {k + 2}/{k + 2}",
                f"f {k}/{k} {k + 2}/{k + 2} {k + 3}/{k + 3}",
            ]
            k += 4
    Path(path).write_text("\n".join(lines + vts + faces) + "\n")


@dataclass(frozen=True)
class RenderLook:
    """Optional extras of a scene's render (``--appearance random`` and textured meshes).

    Attributes:
        meshes: obj_id → render mesh with UVs (``synth.visual_mesh.RenderMesh``); objects without one
            are drawn from their physics visual file in their colour.
        fixtures: static boxes, table size and floor (``synth.fixtures.SceneFixtures``); None = the
            plain 2 × 2 m table only.
        textured_table: draw the table (and floor) as textured quads instead of the plain slab.
        table_tiles: mirror tiles of the table texture.
    """

    meshes: dict = field(default_factory=dict)
    fixtures: object | None = None
    textured_table: bool = False
    table_tiles: int = 8


def _light_arguments(rng: np.random.Generator | None, light: LightConfig, light_draw) -> tuple[list, dict]:
    """``getCameraImage``'s light direction and light keyword arguments: from a full light draw
    (``synth.appearance.LightDraw``) where given, else from ``light``'s ranges with a direction drawn from
    ``rng`` (seed 0 when None)."""
    if light_draw is not None:
        return list(light_draw.direction), dict(
            lightColor=list(light_draw.color),
            lightAmbientCoeff=light_draw.ambient,
            lightDiffuseCoeff=light_draw.diffuse,
            lightSpecularCoeff=light_draw.specular,
            shadow=int(light_draw.shadow),
        )
    rng = rng or np.random.default_rng(0)
    az = rng.uniform(0, 2 * np.pi)
    el = np.deg2rad(rng.uniform(*light.elevation_deg))
    light_dir = [float(np.cos(el) * np.cos(az)), float(np.cos(el) * np.sin(az)), float(np.sin(el))]
    extra = dict(
        lightAmbientCoeff=light.ambient,
        lightDiffuseCoeff=light.diffuse,
        lightSpecularCoeff=light.specular,
        shadow=0,
    )
    return light_dir, extra


class SceneRenderer(PybulletSession):
    """A pybullet client holding one posed scene (table + objects, visual shapes only) for rendering.

    Args:
        objects: the scene's objects.
        poses: (K, 4, 4) model → table poses, in ``objects`` order.
        table_rgba: table colour.
        look: render meshes, fixtures and a textured table (None = the plain scene).
    """

    def __init__(
        self,
        objects: list[PhysicsObject],
        poses: np.ndarray,
        table_rgba=(0.55, 0.45, 0.35, 1.0),
        look: RenderLook | None = None,
    ) -> None:
        self.client = connect()  # first: the first import of pybullet prints a banner (silenced there)
        self._tmp = tempfile.TemporaryDirectory(prefix="edgegrasp_render_")
        self._textures = 0
        look = look or RenderLook()
        fixtures = look.fixtures
        self._table_bodies: list[int] = self._add_table(look, table_rgba)
        self._depth_drop: dict[int, float] = {}  # body -> FixtureLook.depth_drop
        if fixtures is not None:
            self._add_fixtures(fixtures.boxes)
        self._body_to_label: dict[int, int] = {}
        self._object_body: dict[int, int] = {}
        self._own_texture: dict[int, str | None] = {}
        self._rgba: dict[int, tuple] = {}
        self._add_objects(objects, poses, look)

    def _add_table(self, look: RenderLook, table_rgba) -> list[int]:
        """The table's bodies: a box of ``table_rgba``, or (textured table) UV-tiled quads of the table top
        and, where the fixtures have one, the floor below it."""
        import pybullet

        c = self.client
        fixtures = look.fixtures
        half = fixtures.table_half_extent if fixtures is not None else TABLE_HALF_EXTENT
        if not look.textured_table:
            table = c.createVisualShape(
                pybullet.GEOM_BOX,
                halfExtents=[half, half, TABLE_THICKNESS / 2],
                visualFramePosition=[0, 0, -TABLE_THICKNESS / 2],
                rgbaColor=list(table_rgba),
            )
            return [c.createMultiBody(baseMass=0, baseVisualShapeIndex=table)]
        quads = [(half, 0.0)]
        if fixtures is not None and fixtures.floor_depth is not None:
            quads.append((FLOOR_HALF_EXTENT, -fixtures.floor_depth))
        bodies = []
        for k, (h, z) in enumerate(quads):
            path = Path(self._tmp.name) / f"surface_{k}.obj"
            write_tiled_quad(path, h, z, look.table_tiles if k == 0 else max(2, look.table_tiles // 2))
            vis = c.createVisualShape(pybullet.GEOM_MESH, fileName=str(path), rgbaColor=[1, 1, 1, 1])
            bodies.append(c.createMultiBody(baseMass=0, baseVisualShapeIndex=vis))
        return bodies

    def _add_objects(self, objects: list[PhysicsObject], poses: np.ndarray, look: RenderLook) -> None:
        """The objects' bodies at their poses, each with its render mesh (or visual file), label and
        colour; a render mesh with its own texture image gets it."""
        import pybullet

        from edgegrasp.synth.scene import _pose_to_pybullet

        c = self.client
        for obj, pose in zip(objects, poses):
            mesh = look.meshes.get(obj.obj_id)
            if mesh is not None:
                vis = c.createVisualShape(pybullet.GEOM_MESH, fileName=mesh.obj, rgbaColor=list(obj.rgba))
            else:
                vis = c.createVisualShape(
                    pybullet.GEOM_MESH, fileName=obj.visual_file, rgbaColor=list(obj.rgba)
                )
            pos, quat = _pose_to_pybullet(pose)
            body = c.createMultiBody(
                baseMass=0, baseVisualShapeIndex=vis, basePosition=pos, baseOrientation=quat
            )
            self._body_to_label[body] = obj.obj_id + 1
            self._object_body[obj.obj_id] = body
            self._own_texture[obj.obj_id] = mesh.texture if mesh is not None else None
            self._rgba[obj.obj_id] = tuple(obj.rgba)
            if mesh is not None and mesh.texture is not None:
                self.set_object_texture(obj.obj_id, None)

    def _add_fixtures(self, boxes) -> None:
        """Static boxes (``synth.fixtures.BoxFixture``): flat ones as pybullet boxes in their colour,
        textured ones as UV boxes (``visual_mesh.write_box_obj``) with their texture (one load per
        shared texture array)."""
        import pybullet

        from edgegrasp.synth.scene import _pose_to_pybullet

        c = self.client
        loaded: dict[int, int] = {}
        for k, box in enumerate(boxes):
            look = getattr(box, "look", None)
            if look is not None and look.texture is not None:
                path = write_box_obj(
                    Path(self._tmp.name) / f"fixture_{k}.obj", box.half_extents, look.texture_side
                )
                vis = c.createVisualShape(pybullet.GEOM_MESH, fileName=str(path), rgbaColor=[1, 1, 1, 1])
            else:
                vis = c.createVisualShape(
                    pybullet.GEOM_BOX, halfExtents=list(box.half_extents), rgbaColor=list(box.rgba)
                )
            pos, quat = _pose_to_pybullet(box.pose)
            body = c.createMultiBody(
                baseMass=0, baseVisualShapeIndex=vis, basePosition=pos, baseOrientation=quat
            )
            if look is not None and look.texture is not None:
                key = id(look.texture)
                if key not in loaded:
                    loaded[key] = self._load_texture(look.texture)
                c.changeVisualShape(body, -1, textureUniqueId=loaded[key], rgbaColor=[1, 1, 1, 1])
            if look is not None and look.depth_drop > 0:
                self._depth_drop[body] = float(look.depth_drop)

    def _load_texture(self, image: np.ndarray | str) -> int:
        if isinstance(image, str):
            path = image
        else:
            # uncompressed BMP: 20x faster to write than a PNG and faster for pybullet (stb_image) to
            # read; a temporary file, read once
            path = str(Path(self._tmp.name) / f"tex_{self._textures}.bmp")
            Image.fromarray(np.ascontiguousarray(image, np.uint8)).save(path)
        self._textures += 1
        return self.client.loadTexture(path)

    def set_table_texture(self, image: np.ndarray) -> None:
        """Texture the table (and floor) with an (S, S, 3) uint8 image (textured-table scenes only)."""
        tex = self._load_texture(image)
        for body in self._table_bodies:
            self.client.changeVisualShape(body, -1, textureUniqueId=tex, rgbaColor=[1, 1, 1, 1])

    def set_object_texture(self, obj_id: int, image: np.ndarray | None) -> None:
        """Texture one object: an (S, S, 3) uint8 image, or None = its own texture image (or its colour
        when it has none). Needs a render mesh with UVs for images."""
        body = self._object_body[obj_id]
        if image is None:
            own = self._own_texture.get(obj_id)
            if own is None:  # a texture of the object's colour (pybullet cannot take a texture off)
                rgb = np.round(np.asarray(self._rgba[obj_id][:3]) * 255).astype(np.uint8)
                image = np.broadcast_to(rgb, (4, 4, 3))
            else:
                image = own
        tex = self._load_texture(image)
        self.client.changeVisualShape(body, -1, textureUniqueId=tex, rgbaColor=[1, 1, 1, 1])

    def render(
        self,
        camera_pose: np.ndarray,
        intrinsics: CameraIntrinsics,
        rng: np.random.Generator | None = None,
        light: LightConfig = LightConfig(),
        light_draw=None,
    ) -> RenderedView:
        """Render one view.

        Args:
            camera_pose: (4, 4) camera → table, OpenCV axes.
            intrinsics: image size and pinhole K.
            rng: randomises the light direction (fixed light when None).
            light: the plain light ranges.
            light_draw: a full light draw (``synth.appearance.LightDraw``) used instead of ``light``.
        """
        import pybullet

        light_dir, extra = _light_arguments(rng, light, light_draw)
        w, h = intrinsics.width, intrinsics.height
        _, _, rgba, zbuf, seg = self.client.getCameraImage(
            w,
            h,
            viewMatrix=gl_view_matrix(camera_pose),
            projectionMatrix=gl_projection_matrix(intrinsics),
            renderer=pybullet.ER_TINY_RENDERER,
            lightDirection=light_dir,
            **extra,
        )
        rgb = np.asarray(rgba, np.uint8).reshape(h, w, 4)[..., :3].copy()
        depth = zbuffer_to_depth(np.asarray(zbuf, np.float32).reshape(h, w))
        seg = np.asarray(seg, np.int64).reshape(h, w)
        label = np.zeros((h, w), np.int32)
        for body, value in self._body_to_label.items():
            label[seg == body] = value
        drop = None
        if self._depth_drop:
            drop = np.zeros((h, w), np.float32)
            for body, share in self._depth_drop.items():
                drop[seg == body] = share
        return RenderedView(rgb, depth, label, drop)

    def close(self) -> None:
        super().close()
        self._tmp.cleanup()
