"""The fixed-seed forward/backward reference of every tiny variant (``test_model_forward_reference.py``).

A refactor of the model code must not change its numbers. ``data/make_forward_reference.py`` ran this
module once against the code before the refactor and saved, in ``data/forward_reference.pt``:

* the network inputs of two hand-made box frames (``tiny`` size), so that later changes to the input
  pipeline (``models/inputs.py``) cannot move the reference;
* per variant, every ``SeedOutputs`` / ``GraspOutputs`` tensor of an inference forward (eval mode, no
  gradient), the training losses of :class:`edgegrasp.train.task.GraspTask` on synthetic labels (view
  choice ``sample`` from a fixed generator) and the gradient norm of every parameter after their
  backward; for the variants with Ĝ also the same under teacher forcing (the object mask as the
  interior and graspable points).

The weights do not come from the global torch seed (that would tie them to the order in which the
builder creates modules) but from :func:`seeded_init`: every parameter is drawn from a generator seeded
by the CRC32 of its state-dict name, so any refactor that keeps the state-dict keys keeps the weights.
"""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np
import torch
from torch import nn

from edgegrasp.models.build import create_model
from edgegrasp.models.edgegrasp import OBJECT_CLASS, EdgeGrasp
from edgegrasp.models.inputs import ModelInputs
from edgegrasp.models.registry import VARIANTS
from helpers.paths import REALSENSE_FILES, realsense_example_dir, realsense_example_missing

REFERENCE_PATH = Path(__file__).resolve().parent / "data" / "forward_reference.pt"
SIZE = "tiny"
VARIANT_NAMES = tuple(VARIANTS)
TEACHER_VARIANTS = ("edgegrasp", "edgegrasp_no_esea", "edgegrasp_no_strategy")
INPUT_FIELDS = ("points", "pixels", "colors", "image")
SEED_FIELDS = (
    "graspable_logits",
    "point_graspable",
    "objectness_logits",
    "graspness",
    "seed_indices",
    "seed_valid",
    "seed_xyz",
    "seed_features",
    "view_logits",
)
GRASP_FIELDS = ("view_indices", "rotations", "scores", "widths")
NORM_LAYERS = (nn.LayerNorm, nn.GroupNorm, nn.BatchNorm1d, nn.BatchNorm2d)
BIAS_SCALE = 0.1
"""1-D parameters (biases, norm scales' offsets, layer scales) are drawn uniform in ±this."""
OBJECT_BIAS = 2.0
"""Added to the objectness logit of 'object' (and taken from 'background') so that seeds exist."""
GRASPNESS_BIAS = 0.5
"""Added to the graspness output (> the 0.1 seed threshold for most points)."""
GRASPABLE_SCALE, GRASPABLE_BIAS = 10.0, -6.0
"""Ĝ's last layer is scaled by this and shifted by that: Ĝ then straddles S2 = 0.1 and S1 = 0.98 over the
image (a region with holes and edges, an interior with points outside it)."""
LABEL_POINTS = 40
"""Synthetic grasp-label points per frame (picked among the frame's object points)."""


def recorded_name(name: str) -> str:
    """The state-dict name a parameter had when the reference was recorded (the model's legacy renames
    undone), so that a rename keeps both its seed and its place in the reference."""
    from edgegrasp.models import edgegrasp

    for old, new in getattr(edgegrasp, "LEGACY_KEY_PREFIXES", ()):
        if name.startswith(new):
            return old + name[len(new) :]
    return name


def _generator(name: str) -> torch.Generator:
    return torch.Generator().manual_seed(zlib.crc32(recorded_name(name).encode()))


@torch.no_grad()
def seeded_init(model: EdgeGrasp) -> EdgeGrasp:
    """Deterministic weights that depend only on each parameter's name and shape.

    Weights of rank ≥ 2: uniform ±1/√fan_in (fan_in = elements per output row); rank-1 parameters:
    uniform ±``BIAS_SCALE``, plus 1 for the scale of a normalisation layer. Then the seed gates are
    biased open (objectness, graspness, Ĝ) so that an untrained network still selects seeds.
    """
    norm_scales = {
        f"{prefix}.weight" if prefix else "weight"
        for prefix, module in model.named_modules()
        if isinstance(module, NORM_LAYERS) or type(module).__name__ == "VoxelBatchNorm"
    }
    for name, p in model.named_parameters():
        g = _generator(name)
        if p.dim() >= 2:
            bound = 1.0 / float(np.sqrt(p[0].numel()))
            p.copy_((torch.rand(p.shape, generator=g, dtype=torch.float64) * 2 - 1) * bound)
        else:
            value = (torch.rand(p.shape, generator=g, dtype=torch.float64) * 2 - 1) * BIAS_SCALE
            p.copy_(value + (1.0 if name in norm_scales else 0.0))
    last = model.point_head.mlp[-1]
    last.bias[OBJECT_CLASS] += OBJECT_BIAS
    last.bias[1 - OBJECT_CLASS] -= OBJECT_BIAS
    last.bias[2] += GRASPNESS_BIAS
    if model.graspable_head is not None:
        out = model.graspable_head.out
        out.weight *= GRASPABLE_SCALE
        out.bias.mul_(GRASPABLE_SCALE).add_(GRASPABLE_BIAS)
    return model


def reference_model(variant: str) -> EdgeGrasp:
    return seeded_init(create_model(f"{variant}_{SIZE}", use_pretrained=False))


def inputs_from(ref: dict) -> ModelInputs:
    return ModelInputs(**{k: ref["inputs"][k] for k in INPUT_FIELDS})


def object_mask(ref: dict) -> torch.Tensor:
    """(B, N) bool points on the box (stored with the inputs)."""
    return ref["inputs"]["objectness"] > 0


def train_batch(ref: dict):
    """A :class:`TrainBatch` on the stored inputs with synthetic, seeded grasp labels."""
    from edgegrasp.train.samples import GraspLabelSet, TrainBatch

    inputs = inputs_from(ref)
    objectness = ref["inputs"]["objectness"]
    grid = (300, 12, 4)
    labels = []
    for i in range(inputs.batch_size):
        rng = np.random.default_rng(100 + i)
        on_object = np.flatnonzero(objectness[i].numpy() > 0)
        pick = rng.choice(on_object, LABEL_POINTS, replace=False)
        friction = rng.choice([0.0, 0.2, 0.4, 0.6, 0.8, 1.0], size=(LABEL_POINTS, *grid)).astype(np.float16)
        labels.append(
            GraspLabelSet.from_arrays(
                points=inputs.points[i, pick].numpy().astype(np.float32),
                object_index=np.zeros(LABEL_POINTS, np.int64),
                rotations=np.eye(3, dtype=np.float32)[None],
                friction=friction,
                widths=rng.uniform(0.01, 0.11, size=(LABEL_POINTS, *grid)).astype(np.float16),
                view_graspness=rng.uniform(0, 1, size=(LABEL_POINTS, grid[0])).astype(np.float32),
                object_ids=np.zeros(1, np.int64),
            )
        )
    return TrainBatch(
        inputs=inputs,
        objectness=objectness.long(),
        graspness=ref["inputs"]["graspness"],
        graspable_mask=ref["inputs"]["graspable_mask"],
        grasp_labels=tuple(labels),
        frames=tuple((0, i) for i in range(inputs.batch_size)),
    )


def inference_outputs(model: EdgeGrasp, inputs: ModelInputs) -> dict[str, torch.Tensor]:
    model.eval()
    with torch.no_grad():
        seeds, grasps = model(inputs)
    out = {f"seeds.{k}": getattr(seeds, k) for k in SEED_FIELDS if getattr(seeds, k) is not None}
    out.update({f"grasps.{k}": getattr(grasps, k) for k in GRASP_FIELDS})
    return out


def training_outputs(model: EdgeGrasp, ref: dict, teacher: bool) -> tuple[dict[str, torch.Tensor], list[str]]:
    """Losses (``loss.<term>``) and the gradient norm of every parameter (``grad_norms``, float64) of one
    training step, with the names of those parameters in the same order."""
    from edgegrasp.train.config import TrainConfig
    from edgegrasp.train.task import GraspTask

    model.train()
    model.zero_grad(set_to_none=True)
    task = GraspTask(model, TrainConfig(model=model.cfg))
    task.teacher_masks = teacher
    out = task(train_batch(ref), generator=torch.Generator().manual_seed(0))
    out["loss"].backward()
    result = {f"loss.{k}": v.detach() for k, v in out.items()}
    grads = [(name, p.grad) for name, p in model.named_parameters() if p.grad is not None]
    result["grad_norms"] = torch.stack([g.detach().double().norm() for _, g in grads])
    return result, [recorded_name(name) for name, _ in grads]


def compute_case(variant: str, ref: dict, teacher: bool) -> dict:
    """Everything recorded for one variant: the inference outputs (not under teacher forcing), the losses
    and gradient norms of the training step, and ``grad_names``."""
    model = reference_model(variant)
    out = {} if teacher else inference_outputs(model, inputs_from(ref))
    train, names = training_outputs(model, ref, teacher)
    out.update(train)
    out = {k: v.detach().clone() for k, v in out.items()}  # clones: a saved view keeps its whole storage
    out["grad_names"] = names
    return out


def case_names() -> list[tuple[str, bool]]:
    return [(v, False) for v in VARIANT_NAMES] + [(v, True) for v in TEACHER_VARIANTS]


def case_key(variant: str, teacher: bool) -> str:
    return f"{variant}{'+teacher' if teacher else ''}"


def make_inputs() -> dict[str, torch.Tensor]:
    """The stored inputs: two box frames through today's ``prepare_frame`` (tiny size), with labels."""
    from model_fixtures import FRAME_H, FRAME_W, box_frame

    from edgegrasp.models.inputs import collate_inputs, prepare_frame
    from edgegrasp.models.registry import model_config

    cfg = model_config(f"edgegrasp_{SIZE}").input
    rng = np.random.default_rng(0)
    frames = [box_frame(seed=0), box_frame(seed=1)]
    prepared = [prepare_frame(f, cfg, rng) for f in frames]
    inputs = collate_inputs(prepared)
    on_object = [f.label[p.source_pixels[:, 0], p.source_pixels[:, 1]] > 0 for f, p in zip(frames, prepared)]
    objectness = torch.from_numpy(np.stack(on_object)).long()
    label = torch.from_numpy(np.stack([f.label for f in frames]) > 0)[:, None].float()
    graspable_mask = torch.nn.functional.interpolate(label, size=inputs.image_size, mode="nearest")
    assert (FRAME_H, FRAME_W) == frames[0].shape
    rng = np.random.default_rng(1)
    graspness = torch.from_numpy(rng.uniform(0, 1, objectness.shape).astype(np.float32)) * objectness
    out = {k: getattr(inputs, k) for k in INPUT_FIELDS}
    out.update(objectness=objectness, graspness=graspness, graspable_mask=graspable_mask)
    return out


def write_reference(path: Path = REFERENCE_PATH) -> Path:
    torch.set_num_threads(1)
    ref = {"inputs": make_inputs()}
    for variant, teacher in case_names():
        ref[case_key(variant, teacher)] = compute_case(variant, ref, teacher)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(ref, path)
    return path


# ------------------------------------------------------------------ comparing a case with its reference
FLOAT_REL = 2e-5
"""Float outputs: max |got − want| ≤ this × max |want| per tensor. Measured spread: 3.4e-7 between the
AVX-512 machine that recorded the old reference and an AVX2-only AMD EPYC (the inputs of FPS equal), and
below that between 1 and 2 threads here; ~60× margin. A one-weight change of 1e-3 moves them ≥ 1e-4."""
LOSS_REL = 2e-5
"""Losses (means over many terms): |got − want| ≤ this × |want| (measured cross-CPU: ≤ 1.1e-7)."""
GRAD_REL = 1e-4
"""Gradient norms: |got − want| ≤ this × (|want| + 1e-2 max |want|): autograd sums in its own order,
and tiny norms are the rounding's relative worst case."""
SEED_MATCH_MIN = 0.95
"""FPS is exact (float64 elementwise, lowest-index ties) but its candidates are thresholds on network
outputs, so a value at 0.1 ± 1 ulp may flip one: at least this share of the reference's valid seeds must
be chosen again; every per-seed output is compared on the seeds chosen in both."""
VIEW_MATCH_MIN = 0.98
"""Matched seeds whose argmax view must be the reference's; a different one must be a near-tie (its
logit within the float tolerance of the reference's best)."""
PER_SEED = {
    # name: axis of the seed dimension
    "seeds.seed_xyz": 1,
    "seeds.seed_features": 2,
    "seeds.view_logits": 1,
    "grasps.rotations": 1,
    "grasps.scores": 1,
    "grasps.widths": 1,
}
VIEW_DEPENDENT = ("grasps.rotations", "grasps.scores", "grasps.widths")
"""Per-seed outputs of the chosen view: compared where the view is the reference's."""


def _max_rel_error(got: torch.Tensor, want: torch.Tensor) -> float:
    """max |got − want| / max |want| (float64; 0 for two empty or two zero tensors)."""
    if want.numel() == 0:
        return 0.0
    err = float((got.double() - want.double()).abs().max())
    scale = float(want.double().abs().max())
    return err / scale if scale > 0 else err


def _seed_slots(actual: dict, expected: dict) -> tuple[list[torch.Tensor], list[torch.Tensor], float]:
    """Per batch element, the slots of the seeds valid in both (reference slots, actual slots: the same
    point index), and the share of the reference's valid seeds found again."""
    a_idx, w_idx = actual["seeds.seed_indices"], expected["seeds.seed_indices"]
    a_ok, w_ok = actual["seeds.seed_valid"], expected["seeds.seed_valid"]
    w_slots, a_slots, found, total = [], [], 0, 0
    for b in range(w_idx.shape[0]):
        where = {int(i): s for s, i in enumerate(a_idx[b].tolist()) if a_ok[b, s]}
        pairs = [
            (s, where[int(i)]) for s, i in enumerate(w_idx[b].tolist()) if w_ok[b, s] and int(i) in where
        ]
        found += len(pairs)
        total += int(w_ok[b].sum())
        w_slots.append(torch.tensor([p[0] for p in pairs], dtype=torch.long))
        a_slots.append(torch.tensor([p[1] for p in pairs], dtype=torch.long))
    return w_slots, a_slots, found / total if total else 1.0


def _per_seed(t: torch.Tensor, axis: int, b: int, slots: torch.Tensor) -> torch.Tensor:
    """Batch element ``b`` of ``t`` at the given seed slots (``axis``: the seed axis of ``t``)."""
    return t[b].index_select(axis - 1, slots)


SEED_KEYS = ("seeds.seed_indices", "seeds.seed_valid", "grasps.view_indices", *PER_SEED)
"""Compared seed by seed (:func:`_seed_mismatches`), not as whole tensors."""


def _tensor_mismatch(key: str, got: torch.Tensor, want: torch.Tensor) -> str | None:
    """One whole tensor against its reference (floats by scale, losses and gradient norms relative)."""
    if key == "grad_names":
        return None if got == want else "the parameters that get a gradient changed"
    if got.shape != want.shape or got.dtype != want.dtype:
        return f"{key}: {tuple(got.shape)} {got.dtype}, reference {tuple(want.shape)} {want.dtype}"
    if key == "grad_norms":
        off = (got - want).abs() > GRAD_REL * (want.abs() + 1e-2 * want.abs().max())
        return f"grad_norms: {int(off.sum())} of {len(want)} off" if off.any() else None
    if key.startswith("loss."):
        if abs(float(got) - float(want)) > LOSS_REL * abs(float(want)):
            return f"{key}: {float(got):.7g}, reference {float(want):.7g}"
        return None
    if want.is_floating_point():
        rel = _max_rel_error(got, want)
        return None if rel <= FLOAT_REL else f"{key}: max error {rel:.2e} of its scale (> {FLOAT_REL:.0e})"
    return None if torch.equal(got, want) else f"{key}: differs"


def _view_mismatch(actual: dict, expected: dict, b: int, ws, as_) -> tuple[torch.Tensor, str | None]:
    """(S,) bool: matched seeds whose argmax view is the reference's, and a line where a changed view is
    not a near-tie."""
    if "grasps.view_indices" not in expected:
        return torch.ones(len(ws), dtype=torch.bool), None
    wv, av = expected["grasps.view_indices"][b, ws], actual["grasps.view_indices"][b, as_]
    logits = actual["seeds.view_logits"][b, as_]  # (S, V)
    gap = logits.gather(1, av[:, None]) - logits.gather(1, wv[:, None])
    scale = float(expected["seeds.view_logits"].abs().max())
    same = wv == av
    tie_broken = bool((gap[~same] > FLOAT_REL * scale).any())
    return same, (f"batch {b}: a seed's view changed beyond a near-tie" if tie_broken else None)


def _seed_mismatches(actual: dict, expected: dict) -> list[str]:
    """The seeds as a matched set, their views up to near-ties, every per-seed output on matched seeds."""
    bad: list[str] = []
    w_slots, a_slots, share = _seed_slots(actual, expected)
    if share < SEED_MATCH_MIN:
        bad.append(f"seeds: {share:.1%} of the reference's seeds chosen again (need {SEED_MATCH_MIN:.0%})")
    views_same, views_total = 0, 0
    for b, (ws, as_) in enumerate(zip(w_slots, a_slots)):
        same_view, line = _view_mismatch(actual, expected, b, ws, as_)
        bad += [line] if line else []
        views_same, views_total = views_same + int(same_view.sum()), views_total + len(ws)
        for key, axis in PER_SEED.items():
            if key not in expected:
                continue
            keep = same_view if key in VIEW_DEPENDENT else torch.ones(len(ws), dtype=torch.bool)
            want = _per_seed(expected[key], axis, b, ws[keep])
            got = _per_seed(actual[key], axis, b, as_[keep])
            err = float((got.double() - want.double()).abs().max()) if want.numel() else 0.0
            rel = err / max(float(expected[key].abs().max()), 1e-30)  # of the whole tensor's scale
            if rel > FLOAT_REL:
                bad.append(f"{key} (batch {b}, matched seeds): max error {rel:.2e} of its scale")
    if views_total and views_same / views_total < VIEW_MATCH_MIN:
        bad.append(f"views: {views_same / views_total:.1%} of the matched seeds keep theirs")
    return bad


def reference_mismatches(actual: dict, expected: dict) -> list[str]:
    """What differs between a case and its reference beyond what another CPU's rounding explains.

    Criteria that a one-ulp change cannot flip: floats by :data:`FLOAT_REL` of the tensor's scale,
    losses and gradient norms relative to themselves, the seeds as a matched set (:data:`SEED_MATCH_MIN`),
    argmax views up to near-ties (:data:`VIEW_MATCH_MIN`). Returns one line per mismatch (empty: equal).
    """
    if sorted(actual) != sorted(expected):
        return [f"recorded tensors differ: {sorted(set(actual) ^ set(expected))}"]
    bad = [
        line
        for key, want in expected.items()
        if key not in SEED_KEYS and (line := _tensor_mismatch(key, actual[key], want))
    ]
    if "seeds.seed_indices" in expected:
        bad += _seed_mismatches(actual, expected)
    return bad


# ------------------------------------------------------------------ the shipped checkpoint on the real frame
REAL_FRAME_GRASPS_PATH = REFERENCE_PATH.parent / "shipped_realsense_grasps.npy"
"""(50, 17) float64 graspnetAPI array: the shipped checkpoint's grasps on the real RealSense frame."""


CENTRE_TOL_M = 1e-3
"""Real-frame grasps: a recorded grasp is found again when a grasp's centre is within 1 mm of it, ..."""
ROTATION_TOL_DEG = 1.0
"""... its rotation within 1° (geodesic angle), ..."""
WIDTH_TOL_M = 1e-3
"""... its width within 1 mm, its depth within 1 mm ..."""
SCORE_REL = 1e-3
"""... and its score within this share of the best recorded score (measured across CPUs: 5e-8 on scores
of 0.05, i.e. 1e-6 of it)."""
BOUNDARY_MISSES = 2
"""Recorded grasps that may be missing, each only where its score is within :data:`SCORE_REL` of the
lowest recorded score (a top-k or NMS boundary that another CPU's rounding may swap)."""


def grasp_mismatches(actual: np.ndarray, expected: np.ndarray) -> list[str]:
    """(K, 17) graspnetAPI arrays matched by pose (graspnetAPI columns: score, width, height, depth,
    rotation 3×3 row-major, translation, object id). One line per recorded grasp not found again."""
    from edgegrasp.geometry.rotations import rotation_angle

    if actual.ndim != 2 or actual.shape[1] != 17:
        return [f"grasps: shape {actual.shape}, expected (K, 17)"]
    if abs(len(actual) - len(expected)) > BOUNDARY_MISSES:
        return [f"grasps: {len(actual)} found, {len(expected)} recorded"]
    cut = float(expected[:, 0].min()) if len(expected) else 0.0
    score_tol = SCORE_REL * float(np.abs(expected[:, 0]).max()) if len(expected) else 0.0
    bad, misses = [], 0
    for k, want in enumerate(expected):
        near = np.linalg.norm(actual[:, 13:16] - want[13:16], axis=1) <= CENTRE_TOL_M
        near &= np.abs(actual[:, 1] - want[1]) <= WIDTH_TOL_M
        near &= np.abs(actual[:, 3] - want[3]) <= WIDTH_TOL_M
        near &= np.abs(actual[:, 0] - want[0]) <= score_tol
        angle = np.degrees(rotation_angle(actual[:, 4:13].reshape(-1, 3, 3), want[4:13].reshape(3, 3)))
        near &= angle <= ROTATION_TOL_DEG
        if near.any():
            continue
        if want[0] - cut <= score_tol and misses < BOUNDARY_MISSES:
            misses += 1
            continue
        bad.append(f"recorded grasp {k} (score {want[0]:.4f}, centre {np.round(want[13:16], 4)}) not found")
    return bad


def shipped_real_frame_grasps(root: Path) -> np.ndarray:
    """Today's default predictor (shipped checkpoint, default config) on the real frame → (K, 17) float64."""
    from edgegrasp.predict.predictor import GraspPredictor

    color, depth, meta, mask = (root / f for f in REALSENSE_FILES)
    grasps = GraspPredictor.from_checkpoint().predict(color, depth, meta, mask=mask)
    return grasps.to_array(np.float64)


def write_real_frame_reference(path: Path = REAL_FRAME_GRASPS_PATH) -> Path | None:
    root = realsense_example_dir()
    if realsense_example_missing(root):
        return None
    torch.set_num_threads(1)
    np.save(path, shipped_real_frame_grasps(root))
    return path
