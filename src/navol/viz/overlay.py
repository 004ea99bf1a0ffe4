"""Camera overlays: sampled trajectories projected into the ego image, coloured by critic value.

A trajectory's waypoints are floor points ``(x, y, 0)`` in the base frame (x
forward, y left, z up, the floor at z = 0). The camera sits above the base origin
at ``height`` [m] with ``pitch`` [rad] (negative looks down, no roll), as in
:func:`navol.geometry.camera_pose`; points are projected with the pinhole
intrinsics (pixel u right, v down). Colours: the critic values of one image are
normalised to [0, 1] and mapped through a red (low) -> green (high) colormap; the
executed (best) trajectory is drawn thicker with a white outline, as in the
paper's figures.
"""

from __future__ import annotations

import numpy as np

from navol.errors import InputError
from navol.geometry import camera_pose

__all__ = ["project_floor_points", "occluded", "value_colors", "overlay_trajectories", "draw_polyline"]


def project_floor_points(points: np.ndarray, intr, height: float, pitch: float,
                         min_depth: float = 0.05) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Project base-frame floor points (..., 2) [m] -> pixels (..., 2) float64 (u, v), (...,) visible
    and (...,) z-depth [m].

    visible: in front of the camera by at least ``min_depth`` [m] (pixels may lie outside the image).
    """
    pts = np.asarray(points, np.float64)
    if pts.shape[-1] < 2:
        raise InputError(f"points: expected (..., 2) base-frame xy, got {pts.shape}")
    t = camera_pose(np.zeros((1, 3)), 0.0, float(height), float(pitch))[0]
    p = np.concatenate([pts[..., :2], np.zeros(pts.shape[:-1] + (1,))], -1)
    pc = (p - t[:3, 3]) @ t[:3, :3]  # optical frame: R^T (p - t)
    z = pc[..., 2]
    zs = np.where(z > min_depth, z, 1.0)
    uv = np.stack([intr.fx * pc[..., 0] / zs + intr.cx, intr.fy * pc[..., 1] / zs + intr.cy], -1)
    return uv, z > min_depth, z


def occluded(uv: np.ndarray, z: np.ndarray, depth: np.ndarray, tol: float = 0.1) -> np.ndarray:
    """(...,) bool: the point at pixel uv (..., 2) with z-depth z is behind the surface of ``depth``
    (H, W) [m] by more than ``tol`` (relative, plus 5 cm); invalid depth (0) never occludes."""
    h, w = depth.shape
    u = np.clip(np.floor(uv[..., 0]), 0, w - 1).astype(np.int64)
    v = np.clip(np.floor(uv[..., 1]), 0, h - 1).astype(np.int64)
    inside = (uv[..., 0] >= 0) & (uv[..., 0] < w) & (uv[..., 1] >= 0) & (uv[..., 1] < h)
    d = depth[v, u]
    return inside & (d > 0) & (z > d * (1 + tol) + 0.05)


def value_colors(values: np.ndarray, cmap: str = "RdYlGn") -> np.ndarray:
    """(S,) critic values -> (S, 3) uint8 colours (min red, max green; all equal/NaN -> yellow)."""
    import matplotlib

    v = np.asarray(values, np.float64)
    finite = np.isfinite(v)
    lo, hi = (v[finite].min(), v[finite].max()) if finite.any() else (0.0, 0.0)
    norm = np.where(finite, (v - lo) / (hi - lo), 0.5) if hi > lo else np.full(v.shape, 0.5)
    rgba = matplotlib.colormaps[cmap](norm)
    return (rgba[:, :3] * 255).astype(np.uint8)


def draw_polyline(draw, uv: np.ndarray, visible: np.ndarray, color, width: int, outline=None) -> None:
    """Draw the visible runs of a projected polyline with PIL ``ImageDraw``."""
    runs, cur = [], []
    for (u, v), ok in zip(uv, visible):
        if ok and abs(u) < 1e5 and abs(v) < 1e5:
            cur.append((float(u), float(v)))
        elif cur:
            runs.append(cur)
            cur = []
    if cur:
        runs.append(cur)
    for run in runs:
        if len(run) < 2:
            continue
        if outline is not None:
            draw.line(run, fill=tuple(outline), width=width + 2, joint="curve")
        draw.line(run, fill=tuple(int(c) for c in color), width=width, joint="curve")


def overlay_trajectories(rgb: np.ndarray, candidates: np.ndarray, values: np.ndarray | None, intr,
                         height: float, pitch: float, best: int | None = None, scale: int = 4,
                         label: str | None = None, depth: np.ndarray | None = None) -> np.ndarray:
    """The ego image with candidate trajectories drawn in it.

    rgb: (H, W, 3) uint8 taken with ``intr`` (H x W); candidates: (S, K, 3) base-frame
    trajectories [m, m, rad]; values: (S,) critic values (None/NaN: uniform colour);
    best: index of the executed candidate; scale: integer upscaling of the output
    (small CPU images); label: text drawn in the corner. Returns (H·scale, W·scale, 3) uint8.
    """
    from PIL import Image, ImageDraw

    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise InputError(f"rgb: expected (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    cand = np.asarray(candidates, np.float64)
    if cand.ndim != 3 or cand.shape[2] < 2:
        raise InputError(f"candidates: expected (S, K, 3), got {cand.shape}")
    s = int(scale)
    img = Image.fromarray(rgb).resize((rgb.shape[1] * s, rgb.shape[0] * s), Image.NEAREST)
    draw = ImageDraw.Draw(img)
    pts = np.concatenate([np.zeros((cand.shape[0], 1, 2)), cand[..., :2]], 1)  # start at the robot
    uv, vis, z = project_floor_points(pts, intr, height, pitch)
    if depth is not None:
        vis = vis & ~occluded(uv, z, np.asarray(depth, np.float64))
    uv = uv * s  # continuous pixel coordinates scale with the image
    colors = value_colors(np.full(len(cand), np.nan) if values is None else values)
    order = np.argsort(np.nan_to_num(np.asarray(values, float), nan=0.0)) if values is not None else range(len(cand))
    width = max(1, s // 2)
    for i in order:
        if best is not None and i == best:
            continue
        draw_polyline(draw, uv[i], vis[i], colors[i], width)
    if best is not None:
        draw_polyline(draw, uv[best], vis[best], colors[best], width + 2, outline=(255, 255, 255))
    if label:
        box = draw.textbbox((4, 2), label)
        draw.rectangle([0, 0, box[2] + 4, box[3] + 2], fill=(0, 0, 0))
        draw.text((4, 2), label, fill=(255, 255, 255))
    return np.asarray(img)
