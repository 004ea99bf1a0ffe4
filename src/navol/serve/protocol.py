"""Request/response schemas of the server and their checks (NavDP-compatible and native).

The native request states everything NavDP leaves implicit: the depth unit
(metres by default; ``"mm"`` is converted), the goal type and the goal's frame,
the intrinsics, the sampler and step count. Pydantic models give the OpenAPI
schema; :func:`native_plan_input` then checks shapes, dtypes, units and
consistency and raises :class:`~navol.errors.InputError` whose message starts
with the field's dotted name. Imports pydantic: load lazily (the server does).
"""

from __future__ import annotations

import math
from typing import Any, Literal, Optional, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from navol.errors import InputError
from navol.geometry import world_to_base
from navol.serve.codec import decode_array
from navol.serve.service import PlanInput, PlanOutput

__all__ = ["ArrayPayload", "IntrinsicsPayload", "GoalPayload", "PlanRequest", "ResetRequest",
           "NavDPReset", "NavDPResetEnv", "native_plan_input", "check_intrinsics", "check_depth_range", "check_valid_pixels",
           "check_navdp_depth", "navdp_response", "native_response", "GOAL_TYPES", "SESSION_PATTERN"]

GOAL_TYPES = ("point", "none", "image", "pixel")
SESSION_PATTERN = r"^[A-Za-z0-9_.\-]{1,64}$"


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ArrayPayload(_Strict):
    """A typed array: C-order ``shape``, ``dtype``, and data as base64 of the raw
    little-endian bytes (``encoding="base64"``) or nested JSON lists (``"list"``)."""

    shape: list[int] = Field(description="array shape, C order", max_length=8)
    dtype: Literal["float32", "uint8"]
    encoding: Literal["base64", "list"] = "base64"
    data: Union[str, list] = Field(description="base64 string of the raw bytes, or nested lists")


class IntrinsicsPayload(_Strict):
    """Pinhole intrinsics of the images [px]; pixel (u right, v down)."""

    fx: float = Field(gt=0)
    fy: float = Field(gt=0)
    cx: float
    cy: float


class GoalPayload(_Strict):
    """The goal: ``type`` point (``point`` (B, 2) [m] in ``frame``), pixel (``pixel`` (B, 2)
    (u, v) [px] of the rgb image), image (``image`` (B, H, W, 3) uint8) or none.
    ``frame="world"`` needs ``base_pose`` (B, 3) world (x, y, yaw) of the base when the
    images were taken; the goal is then expressed in that base frame."""

    type: Literal["point", "none", "image", "pixel"]
    frame: Literal["base", "world"] = "base"
    point: Optional[list[list[float]]] = None
    pixel: Optional[list[list[float]]] = None
    image: Optional[ArrayPayload] = None
    base_pose: Optional[list[list[float]]] = None


class PlanRequest(_Strict):
    """Native ``POST /v1/plan``: a batch of B envs' RGB-D frames and goals of one session."""

    session: str = Field("default", pattern=SESSION_PATTERN, description="memory namespace of the client")
    rgb: ArrayPayload = Field(description="(B, H, W, 3) uint8 RGB")
    depth: ArrayPayload = Field(description="(B, H, W) float32 z-depth, 0 = invalid")
    depth_unit: Literal["m", "mm"] = Field("m", description="unit of depth; mm is converted to metres")
    intrinsics: IntrinsicsPayload
    goal: GoalPayload
    sampler: Optional[Literal["ddpm", "ddim"]] = None
    steps: Optional[int] = Field(None, ge=1, le=1000)
    num_samples: Optional[int] = Field(None, ge=1, le=256)
    stop_threshold: Optional[float] = None
    reset: Optional[list[bool]] = Field(None, description="(B,) clear these envs' RGB memory first")
    seed: Optional[int] = Field(None, ge=0, le=2 ** 63 - 1)
    return_candidates: bool = True


class ResetRequest(_Strict):
    """Native ``POST /v1/reset``: clear a session (``env_ids`` None = all envs)."""

    session: str = Field("default", pattern=SESSION_PATTERN)
    batch_size: Optional[int] = Field(None, ge=1)
    env_ids: Optional[list[int]] = None


class NavDPReset(BaseModel):
    """NavDP ``/navigator_reset`` JSON."""

    intrinsic: list[list[float]]
    stop_threshold: float = -3.0
    batch_size: int = 1


class NavDPResetEnv(BaseModel):
    """NavDP ``/navigator_reset_env`` JSON."""

    env_id: int


# ------------------------------------------------------------------------------------ checks
def check_intrinsics(k: np.ndarray, width: int, height: int, field: str = "intrinsics") -> None:
    """(3, 3) pinhole K with positive finite focal lengths and the principal point inside the image."""
    k = np.asarray(k, np.float64)
    if k.shape != (3, 3) or not np.all(np.isfinite(k)):
        raise InputError(f"{field}: expected a finite 3x3 matrix, got shape {k.shape}")
    fx, fy, cx, cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
    if fx <= 0 or fy <= 0:
        raise InputError(f"{field}: focal lengths must be > 0, got fx={fx}, fy={fy}")
    if not (0 <= cx <= width and 0 <= cy <= height):
        raise InputError(f"{field}: principal point ({cx}, {cy}) outside the {width}x{height} image")


def check_depth_range(depth: np.ndarray, limit: float, field: str = "depth") -> None:
    """Reject NaN, negative and implausibly far depth (wrong units) [m]."""
    if np.isnan(depth).any():
        raise InputError(f"{field}: contains NaN (use 0 for invalid pixels)")
    finite = depth[np.isfinite(depth)]
    if finite.size and float(finite.min()) < 0:
        raise InputError(f"{field}: negative values (min {float(finite.min()):.4g}); expected z-depth in metres")
    if finite.size and float(finite.max()) > limit:
        raise InputError(f"{field}: values up to {float(finite.max()):.6g} exceed {limit} m; expected metres "
                         "(millimetres given? set depth_unit='mm')")


def check_valid_pixels(depth: np.ndarray, field: str = "depth") -> None:
    """Every env's frame needs at least one valid depth pixel (finite and > 0; 0 = invalid).

    depth: (B, H, W) float [m]. A frame with none (a covered or unplugged sensor) would be planned
    on as if the robot saw nothing ahead.
    """
    d = np.asarray(depth)
    ok = (np.isfinite(d) & (d > 0)).reshape(d.shape[0], -1).any(axis=1) if d.ndim == 3 else np.ones(0, bool)
    bad = np.flatnonzero(~ok)
    if bad.size:
        raise InputError(f"{field}: no valid pixel (every value 0 = invalid) in the frame of env(s) "
                         f"{bad[:8].tolist()}{' ...' if bad.size > 8 else ''}")


def check_navdp_depth(depth: np.ndarray, depth_min: float, field: str = "depth",
                      max_saturated: float = 0.9) -> None:
    """Catch NavDP depth PNGs in the wrong units: every non-zero value below ``depth_min``
    (metres sent without × 10000) or more than ``max_saturated`` of the pixels at the 16-bit
    ceiling of 6.5535 m (millimetres × 10000 saturate everything beyond 6.5 mm; a real
    scene rarely has 90 % of its pixels beyond 6.5 m)."""
    nz = depth[depth > 0]
    if nz.size and float(nz.max()) < depth_min:
        raise InputError(f"{field}: every non-zero value is below {depth_min} m (max {float(nz.max()):.4g} m); "
                         "the PNG must hold depth in metres x 10000")
    if depth.size and float((depth >= 6.5535).mean()) > max_saturated:
        raise InputError(f"{field}: more than {max_saturated:.0%} of the pixels saturate the 16-bit range "
                         "(6.5535 m); the PNG must hold depth in metres x 10000 (millimetres x 10000 given?)")


def _matrix(rows: list[list[float]] | None, field: str, b: int, cols: int) -> np.ndarray:
    if rows is None:
        raise InputError(f"{field}: required for this goal type")
    arr = np.asarray(rows, np.float64) if all(len(r) == cols for r in rows) else None
    if arr is None or arr.shape != (b, cols):
        raise InputError(f"{field}: expected shape ({b}, {cols}), got {len(rows)} rows")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{field}: contains NaN or inf")
    return arr


def _goal(req: PlanRequest, b: int, h: int, w: int, max_elements: int) -> tuple[Any, Any]:
    g = req.goal
    if g.type == "point":
        pt = _matrix(g.point, "goal.point", b, 2)
        if g.frame == "world":
            pose = _matrix(g.base_pose, "goal.base_pose", b, 3)
            pt = world_to_base(pt, pose)
        return pt.astype(np.float32), None
    if g.type == "pixel":
        uv = _matrix(g.pixel, "goal.pixel", b, 2)
        outside = ~((uv[:, 0] >= 0) & (uv[:, 0] <= w) & (uv[:, 1] >= 0) & (uv[:, 1] <= h))
        if outside.any():
            i = int(np.flatnonzero(outside)[0])
            raise InputError(f"goal.pixel: (u, v) = ({uv[i, 0]:.6g}, {uv[i, 1]:.6g}) of env {i} is outside the "
                             f"{w}x{h} image (expected 0 <= u <= {w}, 0 <= v <= {h} px)")
        return uv.astype(np.float32), None
    if g.type == "image":
        if g.image is None:
            raise InputError("goal.image: required for goal type 'image'")
        img = decode_array(g.image.model_dump(), "goal.image", "uint8", 4, max_elements, last_dim=3)
        if img.shape != (b, h, w, 3):
            raise InputError(f"goal.image.shape: expected {[b, h, w, 3]} (as rgb), got {list(img.shape)}")
        return None, img
    return None, None


def native_plan_input(req: PlanRequest, depth_limit: float, max_elements: int) -> PlanInput:
    """Decode and check a native request -> :class:`PlanInput` (InputError names the field)."""
    rgb = decode_array(req.rgb.model_dump(), "rgb", "uint8", 4, max_elements, last_dim=3)
    b, h, w = rgb.shape[:3]
    depth = decode_array(req.depth.model_dump(), "depth", "float32", 3, max_elements)
    if depth.shape != (b, h, w):
        raise InputError(f"depth.shape: expected {[b, h, w]} (rgb's B, H, W), got {list(depth.shape)}")
    if req.depth_unit == "mm":
        depth = depth / np.float32(1000.0)
    check_depth_range(depth, depth_limit)
    check_valid_pixels(depth)
    k = req.intrinsics
    check_intrinsics(np.array([[k.fx, 0, k.cx], [0, k.fy, k.cy], [0, 0, 1]]), w, h)
    goal, image_goal = _goal(req, b, h, w, max_elements)
    reset = None
    if req.reset is not None:
        if len(req.reset) != b:
            raise InputError(f"reset: expected {b} flags (one per env), got {len(req.reset)}")
        reset = np.asarray(req.reset, bool)
    if req.stop_threshold is not None and not math.isfinite(req.stop_threshold):
        raise InputError("stop_threshold: must be finite")
    return PlanInput(rgb, depth.astype(np.float32), req.goal.type, goal, image_goal, reset, req.sampler, req.steps,
                     req.num_samples, req.stop_threshold, req.seed)


# ------------------------------------------------------------------------------------ responses
def navdp_response(out: PlanOutput) -> dict[str, Any]:
    """NavDP's JSON: trajectory (B, K, 3), all_trajectory (B, S, K, 3), all_values (B, S)."""
    return {"trajectory": out.trajectory.tolist(), "all_trajectory": out.candidates.tolist(),
            "all_values": out.values.tolist()}


def native_response(out: PlanOutput, timings_ms: dict[str, float], return_candidates: bool = True) -> dict[str, Any]:
    """Native JSON: NavDP's fields (candidates optional) plus best, stopped, frame, units, settings, timings
    and ``batch_envs`` (envs planned in the same batched call, all clients together)."""
    resp = {"trajectory": out.trajectory.tolist(), "best": out.best.tolist(), "stopped": out.stopped.tolist(),
            "frame": "base", "units": ["m", "m", "rad"], "sampler": out.sampler, "steps": out.steps,
            "num_samples": out.num_samples, "timings_ms": {k: round(v, 3) for k, v in timings_ms.items()},
            "batch_envs": out.batch_envs}
    if return_candidates:
        resp["all_trajectory"] = out.candidates.tolist()
        resp["all_values"] = out.values.tolist()
    return resp
