"""Synthetic dataset recipes: ``tiny`` (tests), ``small`` (CPU training set), ``benchmark`` (comparisons).

A ``SynthConfig`` fully determines a dataset together with its seed; ``with_overrides`` applies the
CLI's ``--scenes/--views/--resolution/--points-per-object/--objects/--mesh-dir/--seed`` on top.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Literal

from edgegrasp.errors import InputError
from edgegrasp.labels.antipodal import AntipodalConfig
from edgegrasp.labels.collision_labels import SceneCollisionConfig
from edgegrasp.synth.appearance import AppearanceConfig
from edgegrasp.synth.depth_noise import DepthNoiseConfig
from edgegrasp.synth.objects import LibraryRequest
from edgegrasp.synth.render import CameraCapConfig, LightConfig
from edgegrasp.synth.scene import PhysicsConfig

PresetName = Literal["tiny", "small", "benchmark"]
SCENE_SPLITS = ("train", "test_seen", "test_similar", "test_novel")
"""Scene splits in id order; train and test_seen use seen objects, the others similar / novel objects."""
SPLIT_OBJECTS = {"train": "seen", "test_seen": "seen", "test_similar": "similar", "test_novel": "novel"}


@dataclass(frozen=True)
class SceneCounts:
    """Scenes per split; ids run train, test_seen, test_similar, test_novel in that order."""

    train: int = 1
    test_seen: int = 0
    test_similar: int = 0
    test_novel: int = 0

    @property
    def total(self) -> int:
        return self.train + self.test_seen + self.test_similar + self.test_novel

    def split_ranges(self) -> dict[str, range]:
        out, start = {}, 0
        for name in SCENE_SPLITS:
            n = getattr(self, name)
            out[name] = range(start, start + n)
            start += n
        return out


@dataclass(frozen=True)
class SynthConfig:
    """Everything that defines a synthetic dataset.

    Attributes:
        preset: the recipe this came from.
        seed: master seed (objects, scenes, cameras, noise).
        scenes: scenes per split.
        views: camera views per scene.
        width, height: image size, px (intrinsics = GraspNet's RealSense scaled to it).
        objects_per_scene: (min, max) objects dropped per scene.
        library: which objects to build.
        labels: label grid (``max_points`` = points per object).
        collision: scene collision probes.
        physics, cameras, light, noise: stage parameters.
        camera: camera folder name.
        appearance: how scenes look (``plain`` or ``random``; ``synth.appearance``).
    """

    preset: str = "tiny"
    seed: int = 0
    scenes: SceneCounts = SceneCounts(train=1, test_seen=1)
    views: int = 2
    width: int = 640
    height: int = 360
    objects_per_scene: tuple[int, int] = (2, 3)
    library: LibraryRequest = LibraryRequest(num_seen=3)
    labels: AntipodalConfig = AntipodalConfig(max_points=64)
    collision: SceneCollisionConfig = SceneCollisionConfig()
    physics: PhysicsConfig = PhysicsConfig()
    cameras: CameraCapConfig = CameraCapConfig()
    light: LightConfig = LightConfig()
    noise: DepthNoiseConfig = field(default_factory=DepthNoiseConfig)
    camera: str = "realsense"
    appearance: AppearanceConfig = field(default_factory=AppearanceConfig)

    def __post_init__(self) -> None:
        if self.views <= 0 or self.width <= 0 or self.height <= 0:
            raise InputError(
                f"SynthConfig: views and image size must be positive, got {self.views}, "
                f"{self.width}x{self.height}"
            )
        lo, hi = self.objects_per_scene
        if not 1 <= lo <= hi:
            raise InputError(
                f"SynthConfig.objects_per_scene must be 1 <= min <= max, got {self.objects_per_scene}"
            )
        if self.scenes.total <= 0:
            raise InputError("SynthConfig: no scenes")

    def to_dict(self) -> dict:
        return asdict(self)

    def with_overrides(
        self,
        scenes: int | None = None,
        views: int | None = None,
        resolution: tuple[int, int] | None = None,
        points_per_object: int | None = None,
        objects: int | None = None,
        mesh_dir: str | None = None,
        mesh_scale: float | None = None,
        seed: int | None = None,
        noise: bool | None = None,
        appearance: str | None = None,
        household_dir: str | None = None,
    ) -> SynthConfig:
        """A copy with CLI overrides.

        ``scenes`` rescales every split's count proportionally (train keeps at least one); ``objects``
        sets the number of seen objects and rescales similar / novel proportionally.
        """
        cfg = self
        if scenes is not None:
            cfg = replace(cfg, scenes=rescale_scenes(cfg.scenes, scenes))
        if views is not None:
            cfg = replace(cfg, views=views)
        if resolution is not None:
            cfg = replace(cfg, width=resolution[0], height=resolution[1])
        if points_per_object is not None:
            cfg = replace(cfg, labels=replace(cfg.labels, max_points=points_per_object))
        lib = _library_overrides(cfg.library, objects, mesh_dir, mesh_scale, household_dir)
        cfg = replace(cfg, library=lib)
        if seed is not None:
            cfg = replace(cfg, seed=seed)
        if noise is not None:
            cfg = replace(cfg, noise=replace(cfg.noise, enabled=noise))
        if appearance is not None:
            cfg = replace(cfg, appearance=replace(cfg.appearance, mode=appearance))
        return cfg


def _library_overrides(
    lib: LibraryRequest,
    objects: int | None,
    mesh_dir: str | None,
    mesh_scale: float | None,
    household_dir: str | None,
) -> LibraryRequest:
    """``lib`` with the CLI's object options: ``objects`` sets the seen count and rescales similar /
    novel proportionally; the folders and the unit scale replace the request's."""
    if objects is not None:
        if objects <= 0:
            raise InputError(f"--objects must be positive, got {objects}")
        ratio = objects / max(lib.num_seen, 1)
        lib = replace(
            lib,
            num_seen=objects,
            num_similar=int(round(lib.num_similar * ratio)),
            num_novel=int(round(lib.num_novel * ratio)),
        )
    if mesh_dir is not None:
        lib = replace(lib, mesh_dir=str(mesh_dir))
    if mesh_scale is not None:
        lib = replace(lib, mesh_scale=mesh_scale)
    if household_dir is not None:
        lib = replace(lib, household_dir=str(household_dir))
    return lib


def rescale_scenes(counts: SceneCounts, total: int) -> SceneCounts:
    if total <= 0:
        raise InputError(f"--scenes must be positive, got {total}")
    tests = [counts.test_seen, counts.test_similar, counts.test_novel]
    scaled = [int(round(n * total / counts.total)) for n in tests]
    while sum(scaled) >= total:  # keep at least one training scene
        scaled[scaled.index(max(scaled))] -= 1
    return SceneCounts(total - sum(scaled), *scaled)


TINY = SynthConfig()
"""Test-suite recipe: 3 seen objects at 64 label points, 2 scenes (train, test_seen) × 2 views, 640×360."""


def _full_size(preset: PresetName, scenes: SceneCounts, views: int, library: LibraryRequest,
               label_points: int) -> SynthConfig:
    """What ``small`` and ``benchmark`` share: GraspNet's 1280×720 images, 5–10 objects per scene and
    random appearance; they differ in the scenes, views, objects and label points given here."""
    return SynthConfig(
        preset=preset, scenes=scenes, views=views, width=1280, height=720, objects_per_scene=(5, 10),
        library=library, labels=AntipodalConfig(max_points=label_points),
        appearance=AppearanceConfig(mode="random"),
    )


SMALL = _full_size("small", SceneCounts(train=85, test_seen=5, test_similar=5, test_novel=5), views=16,
                   library=LibraryRequest(num_seen=30, num_similar=10, num_novel=8), label_points=300)
"""CPU training set: 100 scenes × 16 views at GraspNet's 1280×720, 5–10 of 30 seen objects per scene,
300 label points per object; 85 train scenes and 5 scenes for each of the three test splits; random
appearance (``--appearance plain`` gives the original look of the first shipped checkpoint's data)."""

BENCHMARK = _full_size("benchmark", SceneCounts(train=60, test_seen=20, test_similar=20, test_novel=20),
                       views=8, library=LibraryRequest(num_seen=40, num_similar=15, num_novel=11),
                       label_points=500)
"""Fixed comparison set: 120 scenes (60 train / 20 test_seen / 20 test_similar / 20 test_novel) × 8 views
at GraspNet's 1280×720, 5–10 objects per scene from 40 seen / 15 similar / 11 novel objects, 500 label
points per object, depth noise on, seed 0."""

PRESETS: dict[str, SynthConfig] = {"tiny": TINY, "small": SMALL, "benchmark": BENCHMARK}


def get_preset(name: str) -> SynthConfig:
    if name not in PRESETS:
        raise InputError(f"unknown synth preset {name!r}; choose one of {sorted(PRESETS)}")
    return PRESETS[name]
