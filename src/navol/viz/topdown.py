"""Top-down episode map: walkable map, expert path, executed path, start, goal, collisions.

World frame, z up, seen from above: x right, y up, metres on the axes. The map
layer is a :class:`~navol.nav.walkable.WalkableMap`: free space for the agent's
radius (white), walkable floor too close to obstacles for the centre (light
grey), obstacles and holes (dark). Rendered with matplotlib (Agg, no display).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from navol.errors import InputError

__all__ = ["TopdownLayers", "topdown_image", "map_rgb"]


@dataclass
class TopdownLayers:
    """What to draw, all world-frame xy [m].

    expert_path: (P, 2) planned path start -> goal; executed: (T, 2) robot positions;
    start: (3,) pose (x, y, yaw); goal: (2,); collisions: (C, 2) positions where a step
    collided; pose: (3,) current pose (video frames); plan: (K, 2) current plan (video
    frames); title: figure title.
    """

    expert_path: np.ndarray | None = None
    executed: np.ndarray | None = None
    start: np.ndarray | None = None
    goal: np.ndarray | None = None
    collisions: np.ndarray | None = None
    pose: np.ndarray | None = None
    plan: np.ndarray | None = None
    title: str = ""
    extra: dict = field(default_factory=dict)


def map_rgb(wmap) -> np.ndarray:
    """(H, W, 3) uint8 picture of a walkable map: free white, walkable-not-free light grey, rest dark."""
    img = np.full(wmap.shape + (3,), 60, np.uint8)
    img[np.asarray(wmap.walkable, bool)] = (200, 200, 200)
    img[np.asarray(wmap.free, bool)] = (255, 255, 255)
    return img


def _fig_to_array(fig) -> np.ndarray:
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def topdown_image(wmap, layers: TopdownLayers, size_px: int = 480, crop: bool = True,
                  margin: float = 1.0) -> np.ndarray:
    """Draw ``layers`` over ``wmap`` -> (size_px, size_px, 3) uint8 RGB.

    crop: zoom to the drawn paths plus ``margin`` [m] (else the whole map).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if size_px < 64:
        raise InputError(f"size_px: must be >= 64, got {size_px}")
    dpi = 100
    fig = Figure(figsize=(size_px / dpi, size_px / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.1, 0.08, 0.86, 0.84))
    ext = wmap.extent
    ax.imshow(map_rgb(wmap), origin="lower", extent=ext, interpolation="nearest")
    pts = [np.asarray(p, float).reshape(-1, 2) for p in (layers.expert_path, layers.executed, layers.plan)
           if p is not None and np.size(p)]
    pts += [np.asarray(p, float)[None, :2] for p in (layers.start, layers.goal, layers.pose) if p is not None]
    if layers.expert_path is not None and len(layers.expert_path):
        e = np.asarray(layers.expert_path)
        ax.plot(e[:, 0], e[:, 1], "--", color="tab:blue", lw=1.6, label="expert path")
    if layers.executed is not None and len(layers.executed):
        x = np.asarray(layers.executed)
        ax.plot(x[:, 0], x[:, 1], "-", color="tab:orange", lw=1.8, label="executed")
    if layers.plan is not None and len(layers.plan):
        p = np.asarray(layers.plan)
        ax.plot(p[:, 0], p[:, 1], "-", color="tab:green", lw=1.4, label="current plan")
    if layers.collisions is not None and len(layers.collisions):
        c = np.asarray(layers.collisions).reshape(-1, 2)
        ax.scatter(c[:, 0], c[:, 1], marker="x", s=36, color="red", zorder=5, label=f"collisions ({len(c)})")
    if layers.start is not None:
        s = np.asarray(layers.start, float)
        ax.scatter([s[0]], [s[1]], marker="o", s=60, color="tab:blue", edgecolor="k", zorder=6, label="start")
        if s.size >= 3:
            ax.arrow(s[0], s[1], 0.4 * np.cos(s[2]), 0.4 * np.sin(s[2]), width=0.03, color="tab:blue", zorder=6)
    if layers.goal is not None:
        g = np.asarray(layers.goal, float)
        ax.scatter([g[0]], [g[1]], marker="*", s=160, color="gold", edgecolor="k", zorder=6, label="goal")
    if layers.pose is not None:
        q = np.asarray(layers.pose, float)
        ax.arrow(q[0], q[1], 0.35 * np.cos(q[2]), 0.35 * np.sin(q[2]), width=0.05, color="tab:orange", zorder=7)
    if crop and pts:
        allp = np.concatenate(pts)
        lo, hi = allp.min(0) - margin, allp.max(0) + margin
        half = max(hi - lo) / 2
        mid = (lo + hi) / 2
        ax.set_xlim(max(ext[0], mid[0] - half), min(ext[1], mid[0] + half))
        ax.set_ylim(max(ext[2], mid[1] - half), min(ext[3], mid[1] + half))
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.tick_params(labelsize=7)
    if layers.title:
        ax.set_title(layers.title, fontsize=8)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right", fontsize=6, framealpha=0.8)
    return _fig_to_array(fig)
