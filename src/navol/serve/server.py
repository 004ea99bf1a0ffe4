"""The HTTP policy server: NavDP-compatible endpoints and a native, typed endpoint.

NavDP protocol (same paths, encodings and JSON as InternRobotics/NavDP's Flask
server, so its benchmark and robot clients work unchanged):

* ``POST /navigator_reset`` JSON {intrinsic 3x3, stop_threshold, batch_size} -> {"algo"}
* ``POST /navigator_reset_env`` JSON {env_id} -> {"algo"}
* ``POST /pointgoal_step`` | ``/pixelgoal_step`` | ``/nogoal_step`` | ``/imagegoal_step``:
  multipart ``image`` (JPEG of the B frames stacked vertically), ``depth`` (16-bit
  PNG, metres x 10000), ``goal_data`` (JSON {goal_x: [...], goal_y: [...]}: base-frame
  metres, or pixels for pixel goals), ``goal`` (JPEG stack, image goals) ->
  {trajectory (B, K, 3), all_trajectory (B, S, K, 3), all_values (B, S)}.
* ``POST /navdp_step_ip_mixgoal``: ``image``, ``depth``, ``goal_data`` (point goal) and
  ``image_goal`` (JPEG stack): NavDP's mixed point + image goal (goal slots [image,
  point, image]; needs a checkpoint with point and image encoders and 3 goal slots).

The NavDP endpoints apply NavDP's selection rules (:mod:`navol.serve.navdp_rules`:
stay, no-goal length penalty, stop test on the batch's best value, stop plan
x = 0, y = ±1). With ``navdp_compat`` they also plan on frames NavDP plans on but
the strict checks refuse (all depth below 0.1 m, > 90 % of depth saturated, the
principal point outside the image), logging a warning; ``/v1/plan`` stays strict.

Native protocol (see :mod:`navol.serve.protocol`): ``POST /v1/plan``,
``POST /v1/reset``, ``GET /v1/info``, ``GET /healthz``; the OpenAPI schema is at
``/openapi.json``.

Errors: a bad request gets 4xx JSON {"error": "<field>: <problem>"} (422 invalid
input, 409 session state, 413 body or image too large — bodies are counted while
they stream, chunked ones included; image sizes are read from the header before
decoding) and the server keeps serving.
Model calls are serialised by :class:`~navol.serve.service.PolicyService`'s
lock; run uvicorn with one worker (one model, one memory).
"""

# No `from __future__ import annotations`: FastAPI reads the endpoints' annotations at runtime.

import json
import logging
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from navol.config import check_choice, check_range
from navol.errors import InputError, NavolError
from navol.serve.codec import PayloadTooLarge
from navol.serve.service import PlanInput, PolicyService, ServiceConfig, SessionError

__all__ = ["ServerConfig", "create_app", "ServerThread", "serve", "NAVDP_SESSION"]

logger = logging.getLogger(__name__)

#: Session name of NavDP's (single) navigator.
NAVDP_SESSION = "navdp"


@dataclass(frozen=True)
class ServerConfig:
    """Where and how the server listens, its input limits, and the inference defaults."""

    host: str = "127.0.0.1"  # bind address (loopback by default)
    port: int = 8888  # TCP port (NavDP's default 8888)
    depth_limit: float = 20.0  # native depth above this [m] is rejected as wrong units
    max_body_mb: float = 64.0  # larger request bodies get 413
    max_pixels: int = 1 << 24  # largest decoded image (all envs stacked) [px]
    navdp_bgr: bool = True  # NavDP image channel convention (cv2.imencode of RGB arrays): reverse channels
    navdp_compat: bool = False  # NavDP endpoints: plan (with a logged warning) on frames NavDP
                                # plans on that the strict checks refuse: all depth < 0.1 m, > 90
                                # percent saturated depth, principal point outside the image
    log_level: str = "warning"  # uvicorn log level
    service: ServiceConfig = field(default_factory=ServiceConfig)

    def __post_init__(self) -> None:
        check_range(self, "port", 0, 65535)
        check_range(self, "depth_limit", 1.0)
        check_range(self, "max_body_mb", 0.001)
        check_range(self, "max_pixels", 1)
        check_choice(self, "log_level", ("critical", "error", "warning", "info", "debug", "trace"))


def _error(status: int, message: str):
    from fastapi.responses import JSONResponse

    return JSONResponse(status_code=status, content={"error": message, "field": message.split(":", 1)[0]})


def _validation_message(exc) -> str:
    parts = []
    for e in exc.errors()[:5]:
        if e.get("type") == "json_invalid":  # not JSON at all: the body is at fault, not a position in it
            parts.append(f"body: invalid JSON ({e.get('ctx', {}).get('error', e.get('msg', 'decode error'))})")
            continue
        loc = ".".join(str(x) for x in e.get("loc", ()) if x != "body") or "body"
        parts.append(f"{loc}: {e.get('msg', 'invalid')}")
    return "; ".join(parts) or "body: invalid request"


def _http_message(exc) -> str:
    """Starlette's own 4xx (unknown path, wrong method, ...) in the project's ``field: problem`` form."""
    return f"path: {exc.detail}" if exc.status_code in (404, 405) else f"request: {exc.detail}"


async def _form_bytes(form, name: str) -> bytes:
    item = form.get(name)
    if item is None:
        raise InputError(f"{name}: missing multipart field")
    if isinstance(item, str):
        raise InputError(f"{name}: expected a file part, got a text field")
    return await item.read()


def _goal_data(form, batch_size: int) -> np.ndarray:
    text = form.get("goal_data")
    if text is None:
        raise InputError("goal_data: missing multipart field")
    if not isinstance(text, str):
        raise InputError("goal_data: expected a JSON text field, got a file")
    try:
        data = json.loads(text)
    except ValueError as e:
        raise InputError(f"goal_data: invalid JSON ({e})") from None
    if not isinstance(data, dict) or "goal_x" not in data or "goal_y" not in data:
        raise InputError("goal_data: expected a JSON object with goal_x and goal_y lists")
    cols = []
    for key in ("goal_x", "goal_y"):
        v = data[key]
        if not isinstance(v, list) or len(v) != batch_size or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            raise InputError(f"goal_data.{key}: expected {batch_size} numbers (one per env), got {v!r:.80}")
        cols.append(v)
    try:
        goal = np.asarray(cols, np.float64).T
    except (OverflowError, ValueError) as e:
        raise InputError(f"goal_data: numbers out of range ({e})") from None
    if not np.all(np.isfinite(goal)):
        raise InputError("goal_data: contains NaN or inf")
    return goal.astype(np.float32)


class _App:
    """Request handlers bound to one service and config."""

    def __init__(self, service: PolicyService, cfg: ServerConfig):
        self.service, self.cfg = service, cfg
        self.depth_min = float(service.policy.cfg.preprocess.depth_min)
        self.compat_counts: dict[str, int] = {}

    def _navdp_check(self, check, *args) -> None:
        """Run a plausibility check; in NavDP-compatibility mode a failure is logged, not answered."""
        try:
            check(*args)
        except InputError as e:
            if not self.cfg.navdp_compat:
                raise
            key = f"{str(e).split(':', 1)[0]}:{getattr(check, '__name__', check)}"  # counted per field and check
            n = self.compat_counts[key] = self.compat_counts.get(key, 0) + 1
            if n & (n - 1) == 0:  # 1st, 2nd, 4th, 8th ... occurrence: the log stays readable at 10 Hz
                logger.warning("NavDP compatibility mode: planning on a frame the strict check refuses "
                               "(%d times so far): %s", n, e)

    def navdp_reset(self, body: dict[str, Any]) -> dict[str, Any]:
        from navol.serve.protocol import NavDPReset

        req = NavDPReset.model_validate(body)
        rows = req.intrinsic
        k = np.asarray(rows, np.float64) if rows and all(len(r) == len(rows) for r in rows) else np.zeros(0)
        if k.shape == (4, 4):  # some NavDP clients send a 4x4 projection [[fx,0,cx,0],[0,fy,cy,0],...]
            k = k[:3, :3]
        if k.shape != (3, 3) or not np.all(np.isfinite(k)) or k[0, 0] <= 0 or k[1, 1] <= 0:
            raise InputError("intrinsic: expected a 3x3 (or 4x4) pinhole matrix with positive focal lengths")
        if not np.isfinite(req.stop_threshold):
            raise InputError("stop_threshold: must be finite")
        self.service.reset_session(NAVDP_SESSION, req.batch_size, intrinsic=k.tolist(),
                                   stop_threshold=float(req.stop_threshold))
        return {"algo": "navol"}

    def navdp_reset_env(self, body: dict[str, Any]) -> dict[str, Any]:
        from navol.serve.protocol import NavDPResetEnv

        req = NavDPResetEnv.model_validate(body)
        self.service.reset_session(NAVDP_SESSION, env_ids=[req.env_id])
        return {"algo": "navol"}

    def navdp_step(self, goal_type: str, files: dict[str, bytes], goal: np.ndarray | None, t_start: float):
        from navol.serve.codec import decode_depth_png, decode_jpeg_stack
        from navol.serve.protocol import check_intrinsics, check_navdp_depth, check_valid_pixels, navdp_response

        sess = self.service.session(NAVDP_SESSION)
        if sess is None:
            raise SessionError("session: the navigator is not initialised; POST /navigator_reset first")
        b, mp = sess.batch_size, self.cfg.max_pixels
        rgb = decode_jpeg_stack(files["image"], b, "image", self.cfg.navdp_bgr, mp)
        depth = decode_depth_png(files["depth"], b, "depth", mp)
        if depth.shape != rgb.shape[:3]:
            raise InputError(f"depth: stacked shape {list(depth.shape)} does not match image's {list(rgb.shape[:3])}")
        self._navdp_check(check_navdp_depth, depth, self.depth_min)
        self._navdp_check(check_valid_pixels, depth)
        if "intrinsic" in sess.extra:
            self._navdp_check(check_intrinsics, np.asarray(sess.extra["intrinsic"]), rgb.shape[2], rgb.shape[1],
                              "intrinsic")
        image_goal = None
        if goal_type in ("image", "mix"):
            name = "goal" if goal_type == "image" else "image_goal"
            image_goal = decode_jpeg_stack(files[name], b, name, self.cfg.navdp_bgr, mp)
            if image_goal.shape != rgb.shape:
                raise InputError(f"{name}: image goal shape {list(image_goal.shape)} does not match image's "
                                 f"{list(rgb.shape)}")
        decode_ms = (time.perf_counter() - t_start) * 1e3
        out = self.service.plan(NAVDP_SESSION, PlanInput(rgb, depth, goal_type, goal, image_goal, rules="navdp"))
        logger.debug("navdp %s step: decode %.1f ms, %s", goal_type, decode_ms, out.timings_ms)
        return navdp_response(out)

    def native_plan(self, req, t_start: float) -> dict[str, Any]:
        from navol.serve.protocol import native_plan_input, native_response

        inp = native_plan_input(req, self.cfg.depth_limit, self.cfg.max_pixels * 3)
        decode_ms = (time.perf_counter() - t_start) * 1e3
        out = self.service.plan(req.session, inp, create=True)
        timings = {"decode": decode_ms, **out.timings_ms}
        timings["total"] = (time.perf_counter() - t_start) * 1e3
        return native_response(out, timings, req.return_candidates)


def create_app(service: PolicyService, cfg: ServerConfig | None = None):
    """The FastAPI application serving ``service`` (NavDP + native endpoints)."""
    from fastapi import FastAPI

    cfg = cfg or ServerConfig()
    h = _App(service, cfg)
    app = FastAPI(title="NavOL policy server", version="1",
                  description="NavDP-compatible and native planning endpoints for a NavOL policy.")
    _install_guards(app, int(cfg.max_body_mb * (1 << 20)))
    _add_navdp_routes(app, h)
    _add_native_routes(app, h)
    return app


class BodyLimit:
    """ASGI middleware: answer 413 once a request body exceeds ``max_body`` bytes.

    The declared ``content-length`` is checked first; every body, chunked ones
    included, is also counted while it streams, and reading stops at the limit
    (whatever the endpoint would have answered is replaced by the 413).
    """

    class _Exceeded(Exception):
        pass

    def __init__(self, app, max_body: int):
        self.app, self.max_body = app, int(max_body)

    async def _reply_413(self, send, what: str) -> None:
        body = json.dumps({"error": f"body: {what} exceed the server's limit of {self.max_body} bytes",
                           "field": "body"}).encode()
        await send({"type": "http.response.start", "status": 413,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]})
        await send({"type": "http.response.body", "body": body})

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        length = dict(scope.get("headers") or ()).get(b"content-length")
        if length is not None and (not length.isdigit() or int(length) > self.max_body):
            return await self._reply_413(send, f"{length.decode(errors='replace')[:32]} bytes")
        state = {"received": 0, "exceeded": False, "started": False}

        async def limited_receive():
            msg = await receive()
            if msg.get("type") == "http.request":
                state["received"] += len(msg.get("body", b""))
                if state["received"] > self.max_body:
                    state["exceeded"] = True
                    raise self._Exceeded()
            return msg

        async def guarded_send(msg):
            if state["exceeded"]:
                return  # the endpoint's own answer to a truncated body is dropped
            if msg.get("type") == "http.response.start":
                state["started"] = True
            await send(msg)

        try:
            await self.app(scope, limited_receive, guarded_send)
        except Exception:
            if not state["exceeded"]:
                raise
        if state["exceeded"] and not state["started"]:
            await self._reply_413(send, f"more than {self.max_body} bytes (streamed)")


def _install_guards(app, max_body: int) -> None:
    """Body-size limit (413) and the error handlers (422 invalid input, 409 session state, 413 too large)."""
    from fastapi.exceptions import RequestValidationError
    from pydantic import ValidationError

    app.add_middleware(BodyLimit, max_body=max_body)

    from starlette.exceptions import HTTPException

    replies = ((RequestValidationError, 422, _validation_message), (ValidationError, 422, _validation_message),
               (SessionError, 409, str), (PayloadTooLarge, 413, str), (NavolError, 422, str))
    for exc_type, status, message in replies:
        app.add_exception_handler(exc_type, _error_handler(status, message))

    async def http_error(request, exc):  # every other 4xx too: {error, field}, never {"detail": ...}
        resp = _error(exc.status_code, _http_message(exc))
        for k, v in (getattr(exc, "headers", None) or {}).items():
            resp.headers[k] = v
        return resp
    app.add_exception_handler(HTTPException, http_error)


def _error_handler(status: int, message):
    """An exception handler replying ``status`` with ``message(exc)`` as the error text."""
    async def handle(request, exc):
        return _error(status, message(exc))
    return handle


async def _json_body(request) -> dict[str, Any]:
    try:
        body = json.loads(await request.body())
    except ValueError as e:
        raise InputError(f"body: invalid JSON ({e})") from None
    if not isinstance(body, dict):
        raise InputError("body: expected a JSON object")
    return body


def _add_navdp_routes(app, h: _App) -> None:
    """NavDP's endpoints: the two resets and the four ``*_step`` multipart endpoints."""
    from fastapi import Request
    from fastapi.concurrency import run_in_threadpool

    @app.post("/navigator_reset")
    async def navigator_reset(request: Request):
        return await run_in_threadpool(h.navdp_reset, await _json_body(request))

    @app.post("/navigator_reset_env")
    async def navigator_reset_env(request: Request):
        return await run_in_threadpool(h.navdp_reset_env, await _json_body(request))

    def navdp_route(path: str, goal_type: str, needs: tuple[str, ...], goal_json: bool):
        async def step(request: Request):
            t0 = time.perf_counter()
            try:
                form = await request.form()
            except Exception as e:  # malformed multipart: the parser's own error types vary
                raise InputError(f"body: not a valid multipart form ({type(e).__name__}: {e})") from None
            files = {name: await _form_bytes(form, name) for name in needs}
            sess = h.service.session(NAVDP_SESSION)
            goal = _goal_data(form, sess.batch_size) if goal_json and sess is not None else None
            return await run_in_threadpool(h.navdp_step, goal_type, files, goal, t0)
        step.__name__ = path.strip("/")
        app.post(path)(step)

    navdp_route("/pointgoal_step", "point", ("image", "depth"), True)
    navdp_route("/pixelgoal_step", "pixel", ("image", "depth"), True)
    navdp_route("/nogoal_step", "none", ("image", "depth"), False)
    navdp_route("/imagegoal_step", "image", ("image", "depth", "goal"), False)
    navdp_route("/navdp_step_ip_mixgoal", "mix", ("image", "depth", "image_goal"), True)


def _add_native_routes(app, h: _App) -> None:
    """``/v1/plan``, ``/v1/reset``, ``/v1/info`` and ``/healthz``."""
    from fastapi.concurrency import run_in_threadpool

    from navol.serve.protocol import PlanRequest, ResetRequest

    service = h.service

    @app.post("/v1/plan")
    async def plan(req: PlanRequest):
        """Plan for a batch of envs; trajectories are cumulative (x, y, yaw) in each env's base frame."""
        return await run_in_threadpool(h.native_plan, req, time.perf_counter())

    @app.post("/v1/reset")
    async def reset(req: ResetRequest):
        """Clear a session's RGB memory (all envs, or ``env_ids``); a batch_size (re)creates it."""
        await run_in_threadpool(service.reset_session, req.session, req.batch_size, req.env_ids)
        return {"session": req.session, "ok": True}

    @app.get("/v1/info")
    async def info():
        """The served checkpoint: goal types, horizon, inference defaults, units and frames."""
        return service.info()

    @app.get("/healthz")
    async def healthz():
        return {"ok": True}


class ServerThread:
    """Run an app with uvicorn in a background thread on ``host`` (port 0 = a free port).

    Use as a context manager; ``url`` is the base URL once started. The socket is
    bound before the thread starts, so there is no race for the port.
    """

    def __init__(self, app, host: str = "127.0.0.1", port: int = 0, log_level: str = "warning"):
        import uvicorn

        self.sock = bind_socket(host, port)
        self.host, self.port = host, self.sock.getsockname()[1]
        self.server = uvicorn.Server(uvicorn.Config(app, log_level=log_level, workers=1, lifespan="off"))
        self.thread = threading.Thread(target=self.server.run, kwargs={"sockets": [self.sock]}, daemon=True)

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def start(self, timeout: float = 30.0) -> "ServerThread":
        self.thread.start()
        t0 = time.monotonic()
        while not self.server.started:
            if not self.thread.is_alive() or time.monotonic() - t0 > timeout:
                raise RuntimeError(f"policy server did not start on {self.url}")
            time.sleep(0.02)
        return self

    def stop(self, timeout: float = 10.0) -> None:
        self.server.should_exit = True
        self.thread.join(timeout)
        self.sock.close()

    def __enter__(self) -> "ServerThread":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def serve(service: PolicyService, cfg: ServerConfig) -> None:
    """Serve until interrupted (one uvicorn worker, ``cfg.host``:``cfg.port``)."""
    import uvicorn

    app = create_app(service, cfg)
    sock = bind_socket(cfg.host, cfg.port)  # fails here, before anything says "serving"
    logger.info("serving on http://%s:%d (NavDP endpoints + /v1/plan)", cfg.host, sock.getsockname()[1])
    server = uvicorn.Server(uvicorn.Config(app, log_level=cfg.log_level, workers=1))
    server.run(sockets=[sock])


def bind_socket(host: str, port: int) -> socket.socket:
    """A listening TCP socket on ``host``:``port``; a port in use (or any bind failure) is a
    :class:`~navol.errors.InputError` naming the address."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
        sock.listen(128)
    except OSError as e:
        sock.close()
        raise InputError(f"port: cannot listen on {host}:{port} ({e.strerror or e}); "
                         "is another server running there? choose another --port") from None
    sock.set_inheritable(True)
    return sock
