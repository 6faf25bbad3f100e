"""``edgegrasp serve``: grasps over HTTP, the model loaded once (docs/serve.md).

Example::

    edgegrasp serve --port 8765                       # loopback only: http://127.0.0.1:8765/docs
    EDGEGRASP_TOKEN=$(python -c "import secrets; print(secrets.token_urlsafe())") \\
        edgegrasp serve --host 0.0.0.0                # another address needs a bearer token

Needs the optional extra: ``pip install 'edgegrasp[serve]'`` (FastAPI, uvicorn, python-multipart).
"""

from __future__ import annotations

import argparse
import ipaddress
import json
import logging
import os
from dataclasses import asdict
from pathlib import Path

from edgegrasp.cli.predictor_args import add_predictor_arguments, predictor_from_args, predictor_option_names
from edgegrasp.errors import InputError
from edgegrasp.grasp.gripper import GripperSpec, resolve_gripper

HELP = "grasps over HTTP (POST /v1/grasps), the model loaded once"
DESCRIPTION = (
    "Serve the predictor over HTTP: POST /v1/grasps (multipart frame → graspnetAPI's 17 "
    "columns as JSON or .npy), GET /v1/health, GET /v1/model, the OpenAPI schema at /docs. Binds "
    "loopback by default; any other address requires a bearer token. Needs edgegrasp[serve]."
)

log = logging.getLogger(__name__)

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
TOKEN_ENV = "EDGEGRASP_TOKEN"
"""Environment variable holding the bearer token (kept out of ``ps`` and shell history)."""
MIN_TOKEN_CHARS = 16
"""Shortest token accepted on a non-loopback address."""


def is_loopback(host: str) -> bool:
    """Whether ``host`` is a loopback address (``localhost``, 127.0.0.0/8, ``::1``); any other name or
    address (``0.0.0.0``, a LAN address, a host name) is not."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def resolve_token(host: str, token: str | None) -> str | None:
    """The token to require (``--token``, else ``$EDGEGRASP_TOKEN``); refuses a non-loopback ``host``
    without one, or with one shorter than :data:`MIN_TOKEN_CHARS`."""
    token = token if token is not None else os.environ.get(TOKEN_ENV) or None
    if token is not None and not token.strip():
        raise InputError("--token: empty")
    if is_loopback(host):
        return token
    if token is None:
        raise InputError(f"--host {host} is not a loopback address: anyone who reaches it could use the "
                         f"server, so a token is required (--token, or the environment variable {TOKEN_ENV}; "
                         "clients send 'Authorization: Bearer TOKEN')")
    if len(token) < MIN_TOKEN_CHARS:
        raise InputError(f"the token must have at least {MIN_TOKEN_CHARS} characters on a non-loopback "
                         "address (python -c \"import secrets; print(secrets.token_urlsafe())\" makes one)")
    return token


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    from edgegrasp.serve.limits import ServeLimits

    d = ServeLimits()
    p = subparsers.add_parser("serve", help=HELP, description=DESCRIPTION)
    p.add_argument("--host", default=DEFAULT_HOST, help=f"address to bind (default {DEFAULT_HOST}: this "
                   "machine only; any other requires a token)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"TCP port (default {DEFAULT_PORT})")
    p.add_argument("--token", default=None, help=f"bearer token clients must send (default: ${TOKEN_ENV}; "
                   "prefer the variable, a command line is visible to other users)")
    p.add_argument("--max-body-mb", type=float, default=d.max_body_bytes / 2**20,
                   help=f"largest request body, MiB (default {d.max_body_bytes / 2**20:g})")
    p.add_argument("--queue", type=int, default=d.max_pending,
                   help="requests admitted at once, running + waiting; more get 503 "
                   f"(default {d.max_pending})")
    p.add_argument("--workers", type=int, default=1,
                   help="worker processes, each with its own model and queue (default 1; more only help with "
                   "cores or GPU memory to spare)")
    p.add_argument("--timeout", type=float, default=d.request_timeout_s,
                   help=f"seconds a request may wait + run before a 504 (default {d.request_timeout_s:g})")
    add_predictor_arguments(p)
    p.set_defaults(func=run)


PREDICTOR_OPTIONS = predictor_option_names()
"""The options of :func:`add_predictor_arguments`, handed to each worker process."""
WORKER_CONFIG_ENV = "EDGEGRASP_SERVE_CONFIG"
"""Environment variable through which ``--workers N`` hands the options to its worker processes (the
environment of a process is readable by its user only)."""


def run(args: argparse.Namespace) -> int:
    from edgegrasp.serve.limits import ServeLimits

    token = resolve_token(args.host, args.token)  # before loading anything
    if not 0 < args.port < 65536:
        raise InputError(f"--port must be in 1..65535, got {args.port}")
    if args.workers < 1:
        raise InputError(f"--workers must be ≥ 1, got {args.workers}")
    limits = ServeLimits(max_body_bytes=int(args.max_body_mb * 2**20), max_pending=args.queue,
                         request_timeout_s=args.timeout)
    try:
        import uvicorn

        from edgegrasp.serve.app import create_app
    except ModuleNotFoundError as exc:
        raise InputError(f"edgegrasp serve needs the optional extra: pip install 'edgegrasp[serve]' "
                         f"({exc.name} is missing)") from exc
    server_options = {"host": args.host, "port": args.port, "log_level": "info", "server_header": False,
                      "limit_concurrency": args.workers * (limits.max_pending + 32), "timeout_keep_alive": 5}
    auth = ", bearer token required" if token else ""
    if args.workers > 1:
        from edgegrasp.predict.checkpoint import resolve_checkpoint

        resolve_checkpoint(args.checkpoint)  # a missing file is named here, not in N workers
        options = {name: str(v) if isinstance(v := getattr(args, name), Path) else v
                   for name in PREDICTOR_OPTIONS}
        options["gripper"] = resolve_gripper(args.gripper).to_dict()  # read once, here: same spec in all
        os.environ[WORKER_CONFIG_ENV] = json.dumps({"predictor": options, "token": token,
                                                    "limits": asdict(limits)})
        print(f"serving on http://{args.host}:{args.port} with {args.workers} worker processes, one model "
              f"each (API docs at /docs{auth}; Ctrl-C stops)", flush=True)
        uvicorn.run("edgegrasp.cli.serve:worker_app", factory=True, workers=args.workers, **server_options)
        return 0
    predictor = predictor_from_args(args)
    app = create_app(predictor, token=token, limits=limits)
    print(f"serving {predictor.model.cfg.variant}_{predictor.model.cfg.size} on http://{args.host}:{args.port}"
          f" (API docs at /docs{auth}; Ctrl-C stops)", flush=True)
    uvicorn.run(app, **server_options)
    return 0


def worker_app():
    """The app of one ``--workers`` process: its own model, from the options in
    ``$EDGEGRASP_SERVE_CONFIG``."""
    from edgegrasp.serve.app import create_app
    from edgegrasp.serve.limits import ServeLimits

    config = json.loads(os.environ[WORKER_CONFIG_ENV])
    options = dict(config["predictor"])
    if options["checkpoint"] is not None:
        options["checkpoint"] = Path(options["checkpoint"])
    options["gripper"] = GripperSpec.from_dict(options["gripper"])
    predictor = predictor_from_args(argparse.Namespace(**options))
    log.info("worker %d: %s loaded", os.getpid(), predictor)
    return create_app(predictor, token=config["token"], limits=ServeLimits(**config["limits"]))
