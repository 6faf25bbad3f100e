"""The one place that imports spconv and makes its CPU wheel trainable and correct.

Importing this module imports ``spconv.pytorch`` and changes nothing in it; :func:`install` applies two
fixes (idempotent: a second call does nothing). :func:`edgegrasp.models.build.build_model` calls it, so
every network built by the builder runs patched; code that drives spconv directly calls it first. Both
fixes are tested against dense ``conv3d`` in ``tests/models/test_model_sparse.py``:

1. spconv 2.x asks ``torch.cuda.current_stream()`` for a stream handle in every op, also when the
   tensors live on the CPU; with a CPU-only torch the backward pass then fails with "Torch not compiled
   with CUDA enabled" (``indice_conv_backward``). The handle is ignored by spconv's CPU code paths, so
   without CUDA the lookup returns the null stream (0).
2. The CPU wheel's ``gather_cpu`` / ``scatter_add_cpu`` kernels (the gather–matmul–scatter loop of
   sparse convolution on the CPU) give wrong results when torch runs with more than one thread (errors
   of order 1 against a dense convolution, measured with spconv 2.3.8 on 2 threads). They are replaced
   by torch indexing on views of the same buffers. CUDA tensors never reach these two functions.
"""

from __future__ import annotations

from typing import Any

import spconv.pytorch as spconv
import torch

NULL_STREAM = 0
"""Stream handle spconv gets when CUDA is unavailable (its CPU kernels never use it)."""
_PATCHED_MODULES = (
    "spconv.pytorch.ops",
    "spconv.pytorch.hash",
    "spconv.pytorch.utils",
    "spconv.pytorch.cppcore",
)


def current_stream_or_null() -> int:
    """The current CUDA stream's handle, or :data:`NULL_STREAM` when torch has no CUDA."""
    if torch.cuda.is_available():
        return torch.cuda.current_stream().cuda_stream
    return NULL_STREAM


def _torch_view(tensor: Any) -> torch.Tensor:
    """A torch view of a CPU ``cumm.tensorview.Tensor`` (shared memory, no copy)."""
    return torch.from_numpy(tensor.numpy_view())


class _TorchGatherScatterOps:
    """``SpconvOps`` with the CPU gather / scatter-add done by torch; every other op is spconv's own."""

    def __init__(self, ops: Any) -> None:
        self._ops = ops

    def __getattr__(self, name: str) -> Any:
        return getattr(self._ops, name)

    @staticmethod
    def gather_cpu(out: Any, inp: Any, inds: Any) -> None:
        """out[:n] = inp[inds] for the n indices."""
        index = _torch_view(inds).long()
        torch.index_select(_torch_view(inp), 0, index, out=_torch_view(out)[: len(index)])

    @staticmethod
    def scatter_add_cpu(out: Any, inp: Any, inds: Any) -> None:
        """out[inds] += inp[:n] for the n indices."""
        index = _torch_view(inds).long()
        _torch_view(out).index_add_(0, index, _torch_view(inp)[: len(index)])


def _stream_modules() -> list[Any]:
    import importlib

    modules = [importlib.import_module(name) for name in _PATCHED_MODULES]
    return [m for m in modules if hasattr(m, "get_current_stream")]


def installed() -> bool:
    """Whether both fixes are in place."""
    import spconv.pytorch.ops as spconv_ops

    streams = all(m.get_current_stream is current_stream_or_null for m in _stream_modules())
    return streams and isinstance(spconv_ops.SpconvOps, _TorchGatherScatterOps)


def install() -> None:
    """Apply both fixes to the imported spconv (idempotent; safe to call from every builder)."""
    import spconv.pytorch.ops as spconv_ops

    for module in _stream_modules():
        module.get_current_stream = current_stream_or_null
    if not isinstance(spconv_ops.SpconvOps, _TorchGatherScatterOps):
        spconv_ops.SpconvOps = _TorchGatherScatterOps(spconv_ops.SpconvOps)


__all__ = ["NULL_STREAM", "current_stream_or_null", "install", "installed", "spconv"]
