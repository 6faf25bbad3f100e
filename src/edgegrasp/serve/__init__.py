"""``edgegrasp serve``: the predictor behind an HTTP API (FastAPI + uvicorn), the model loaded once.

- :mod:`edgegrasp.serve.inputs`: an upload's bytes → arrays, intrinsics, transforms (never a path);
- :mod:`edgegrasp.serve.app`: :func:`create_app` — the routes, the bounded queue in front of the one model
  thread, the guard (bearer token, body-size limit, slow-body timeout) and the JSON error answers.

FastAPI and uvicorn are the optional extra ``edgegrasp[serve]``; nothing here is imported by the rest of
the package. The client (:mod:`edgegrasp.client`) needs neither.
"""
