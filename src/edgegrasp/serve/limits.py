"""What one ``edgegrasp serve`` accepts (no FastAPI here: the command line shows these defaults)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ServeLimits:
    """What one server accepts.

    Attributes:
        max_body_bytes: largest request body (413 above it); 64 MiB holds a 1280×720 float64 cloud.
        max_pixels: largest image (width × height) decoded; checked from the header, before decoding.
        max_pending: requests admitted at once (running + waiting); more answer 503.
        request_timeout_s: longest wait for a request's grasps (queue + model); then 504.
        body_timeout_s: longest pause while a client sends its body; then 408.
        retry_after_s: the ``Retry-After`` of a 503.
    """

    max_body_bytes: int = 64 * 1024 * 1024
    max_pixels: int = 4096 * 3072
    max_pending: int = 4
    request_timeout_s: float = 30.0
    body_timeout_s: float = 30.0
    retry_after_s: int = 1
