"""Python clients of the policy server: NavDP-style (multipart) and native (typed JSON).

:class:`NavDPClient` builds requests the way NavDP's ``client_utils`` does (RGB
stacked vertically as JPEG with NavDP's channel convention, depth as a 16-bit
PNG of metres x 10000, goals as ``goal_data`` JSON), so it can also talk to
NavDP's own server. :class:`NativeClient` sends float32 depth in metres with
explicit shapes, the intrinsics and goal frame, and gets per-stage timings back.

Both raise :class:`ServerError` (status code + the server's message) on a 4xx/5xx.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from navol.errors import NavolError
from navol.serve.codec import encode_array, encode_depth_png, encode_jpeg_stack

__all__ = ["ServerError", "NavDPClient", "NativeClient", "PlanReply"]


class ServerError(NavolError):
    """The server answered with an error status; ``status`` and ``message`` say why."""

    def __init__(self, status: int, message: str):
        self.status, self.message = int(status), message
        super().__init__(f"server error {status}: {message}")


@dataclass
class PlanReply:
    """A plan: trajectory (B, K, 3), all_trajectory (B, S, K, 3), all_values (B, S) float32,
    base frame (x [m], y [m], yaw [rad]); extra: the rest of the JSON (timings, best, ...)."""

    trajectory: np.ndarray
    all_trajectory: np.ndarray | None
    all_values: np.ndarray | None
    extra: dict[str, Any]


def _reply(resp) -> dict[str, Any]:
    if resp.status_code >= 400:
        try:
            msg = resp.json().get("error", resp.text)
        except ValueError:
            msg = resp.text
        raise ServerError(resp.status_code, str(msg))
    return resp.json()


def _plan_reply(data: dict[str, Any]) -> PlanReply:
    def arr(key):
        return np.asarray(data[key], np.float32) if key in data else None
    rest = {k: v for k, v in data.items() if k not in ("trajectory", "all_trajectory", "all_values")}
    return PlanReply(arr("trajectory"), arr("all_trajectory"), arr("all_values"), rest)


class _Base:
    def __init__(self, url: str = "http://127.0.0.1:8888", timeout: float = 60.0, http=None):
        import httpx

        self.url = url.rstrip("/")
        self.http = http or httpx.Client(timeout=timeout)

    def close(self) -> None:
        self.http.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class NavDPClient(_Base):
    """NavDP's protocol: ``reset`` once, then ``*_step`` with (B, H, W, 3) uint8 RGB and (B, H, W) depth [m]."""

    def reset(self, intrinsic: np.ndarray, batch_size: int, stop_threshold: float = -3.0) -> str:
        """``/navigator_reset``: intrinsic (3, 3) [px]; returns the server's ``algo``."""
        body = {"intrinsic": np.asarray(intrinsic, float).tolist(), "stop_threshold": float(stop_threshold),
                "batch_size": int(batch_size)}
        return _reply(self.http.post(f"{self.url}/navigator_reset", json=body))["algo"]

    def reset_env(self, env_id: int) -> str:
        """``/navigator_reset_env``: clear env ``env_id``'s memory."""
        return _reply(self.http.post(f"{self.url}/navigator_reset_env", json={"env_id": int(env_id)}))["algo"]

    def _step(self, path: str, rgb, depth, goal_data=None, goal_image=None, goal_field: str = "goal") -> PlanReply:
        files = {"image": ("image.jpg", encode_jpeg_stack(rgb), "image/jpeg"),
                 "depth": ("depth.png", encode_depth_png(depth), "image/png")}
        if goal_image is not None:
            files[goal_field] = ("goal.jpg", encode_jpeg_stack(goal_image), "image/jpeg")
        data = {} if goal_data is None else {"goal_data": json.dumps(goal_data)}
        return _plan_reply(_reply(self.http.post(f"{self.url}{path}", files=files, data=data)))

    def pointgoal_step(self, goals: np.ndarray, rgb: np.ndarray, depth: np.ndarray) -> PlanReply:
        """goals (B, 2) base-frame (x, y) [m]."""
        g = np.asarray(goals, float)
        return self._step("/pointgoal_step", rgb, depth, {"goal_x": g[:, 0].tolist(), "goal_y": g[:, 1].tolist()})

    def pixelgoal_step(self, pixels: np.ndarray, rgb: np.ndarray, depth: np.ndarray) -> PlanReply:
        """pixels (B, 2) (u, v) [px] of the goal in each env's image."""
        g = np.asarray(pixels, float)
        return self._step("/pixelgoal_step", rgb, depth, {"goal_x": g[:, 0].tolist(), "goal_y": g[:, 1].tolist()})

    def nogoal_step(self, rgb: np.ndarray, depth: np.ndarray) -> PlanReply:
        return self._step("/nogoal_step", rgb, depth)

    def imagegoal_step(self, goal_images: np.ndarray, rgb: np.ndarray, depth: np.ndarray) -> PlanReply:
        """goal_images (B, H, W, 3) uint8, the same size as rgb."""
        return self._step("/imagegoal_step", rgb, depth, goal_image=goal_images)

    def mixgoal_step(self, goals: np.ndarray, goal_images: np.ndarray, rgb: np.ndarray,
                     depth: np.ndarray) -> PlanReply:
        """NavDP's ``/navdp_step_ip_mixgoal``: point goals (B, 2) [m] and goal images (B, H, W, 3) uint8."""
        g = np.asarray(goals, float)
        return self._step("/navdp_step_ip_mixgoal", rgb, depth, {"goal_x": g[:, 0].tolist(),
                                                                 "goal_y": g[:, 1].tolist()},
                          goal_image=goal_images, goal_field="image_goal")


class NativeClient(_Base):
    """The native protocol: typed arrays, stated units and frames, per-stage timings."""

    def __init__(self, url: str = "http://127.0.0.1:8888", session: str = "default", timeout: float = 60.0,
                 http=None):
        super().__init__(url, timeout, http)
        self.session = session

    def info(self) -> dict[str, Any]:
        """``GET /v1/info``: goal types, defaults, units of the served checkpoint."""
        return _reply(self.http.get(f"{self.url}/v1/info"))

    def reset(self, batch_size: int | None = None, env_ids=None) -> None:
        """Clear this session (all envs, or ``env_ids``); ``batch_size`` (re)creates it."""
        body = {"session": self.session, "batch_size": batch_size,
                "env_ids": None if env_ids is None else [int(i) for i in np.atleast_1d(env_ids)]}
        _reply(self.http.post(f"{self.url}/v1/reset", json=body))

    @staticmethod
    def request(rgb: np.ndarray, depth: np.ndarray, intrinsics, goal_type: str = "point", goal=None,
                frame: str = "base", base_pose=None, encoding: str = "base64", **options: Any) -> dict[str, Any]:
        """The JSON body of a plan request.

        rgb (B, H, W, 3) uint8; depth (B, H, W) float32 z-depth [m]; intrinsics: an
        object with fx, fy, cx, cy (e.g. :class:`navol.sim.camera.Intrinsics`) or a 3x3 K;
        goal: (B, 2) point [m] / pixel [px], or (B, H, W, 3) uint8 image; frame "base" or
        "world" (then base_pose (B, 3)); options: sampler, steps, num_samples, reset, seed, ...
        """
        if hasattr(intrinsics, "fx"):
            k = {"fx": float(intrinsics.fx), "fy": float(intrinsics.fy), "cx": float(intrinsics.cx),
                 "cy": float(intrinsics.cy)}
        else:
            m = np.asarray(intrinsics, float)
            k = {"fx": m[0, 0], "fy": m[1, 1], "cx": m[0, 2], "cy": m[1, 2]}
        g: dict[str, Any] = {"type": goal_type, "frame": frame}
        if goal_type in ("point", "pixel"):
            g[goal_type] = np.asarray(goal, float).tolist()
        elif goal_type == "image":
            g["image"] = encode_array(np.asarray(goal, np.uint8), encoding)
        if base_pose is not None:
            g["base_pose"] = np.asarray(base_pose, float).tolist()
        body = {"rgb": encode_array(np.asarray(rgb, np.uint8), encoding),
                "depth": encode_array(np.asarray(depth, np.float32), encoding), "intrinsics": k, "goal": g}
        if "reset" in options and options["reset"] is not None:
            options["reset"] = [bool(x) for x in np.atleast_1d(options["reset"])]
        body.update({k2: v for k2, v in options.items() if v is not None})
        return body

    def plan(self, rgb: np.ndarray, depth: np.ndarray, intrinsics, goal_type: str = "point", goal=None,
             **kw: Any) -> PlanReply:
        """``POST /v1/plan`` for this session; see :meth:`request` for the arguments."""
        body = self.request(rgb, depth, intrinsics, goal_type, goal, **kw)
        body["session"] = self.session
        return _plan_reply(_reply(self.http.post(f"{self.url}/v1/plan", json=body)))
