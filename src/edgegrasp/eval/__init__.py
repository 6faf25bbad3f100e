"""edgegrasp.eval: the GraspNet-1Billion AP metric (graspnetAPI's protocol) and its runner.

Main entry points: :func:`evaluate_dump` (a dump folder over a split), :func:`evaluate_frame` (one
frame from arrays), :class:`EvalProtocol` (the metric's constants), :class:`APSummary`.
"""

from edgegrasp.eval.ap import APSummary, EvalObject, FrameEvaluation, FrameScene, evaluate_frame
from edgegrasp.eval.protocol import GRASPNET_PROTOCOL, EvalProtocol
from edgegrasp.eval.runner import (
    DumpError,
    EvalReport,
    EvalSettings,
    MissingFramesError,
    evaluate_dump,
    load_dump,
)

__all__ = [
    "APSummary",
    "DumpError",
    "EvalObject",
    "EvalProtocol",
    "EvalReport",
    "EvalSettings",
    "FrameEvaluation",
    "FrameScene",
    "GRASPNET_PROTOCOL",
    "MissingFramesError",
    "evaluate_dump",
    "evaluate_frame",
    "load_dump",
]
