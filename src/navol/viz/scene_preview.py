"""Top-down preview of a scene level: a floor plan a person can check at a glance.

Only upward-facing triangles are drawn, lowest first (painter's order), so the
picture is what one sees looking straight down with the ceiling removed.
Each drawn face is classified by the clear space under it (one upward ray
from just above the floor below the face centre): *floor* (at floor height,
drawn light), *overhead* (more than ``overhead_z`` clear below: ceilings, door
lintels, wall cabinets; not drawn, so door openings show and the floor under a
ceiling is what one sees: a face high above the floor is a wall or cabinet top
only when horizontal rays from below it meet a solid's sides from behind, so a
one-sided ceiling of either winding, even on the wall tops, is not drawn), *raised* (more
than ``raised_z`` clear: table tops, seats; drawn lighter and hatched: a low
robot can pass under), else *standing* (the ray starts inside a solid or is
blocked low; drawn in its colour, darker when taller; walls near black). Axes are in metres (world
frame, x right, y up); the title names the style, seed, size and hash prefix.
Rooms and doors from procedural metadata are labelled (narrow doors in red).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from navol.scenes.raycaster import RayCaster
from navol.scenes.scene import Scene

__all__ = ["render_preview", "preview_array", "classify_faces"]

FLOOR, STANDING, RAISED, OVERHEAD = 0, 1, 2, 3


def classify_faces(scene: Scene, level: int | str = 0, raised_z: float = 0.2,
                   overhead_z: float = 1.2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Upward faces of a level and their class.

    Returns (faces (M,) int64 indices into scene.faces, top (M,) float32 face height above the floor
    [m], cls (M,) int8 in {FLOOR, STANDING, RAISED, OVERHEAD}). Ceiling-kind materials are dropped.
    """
    li = scene.level_index(level)
    lv = scene.levels[li]
    kinds = np.array([m.kind for m in scene.materials])
    n = scene.face_normals()
    sel = (scene.face_level == li) & (n[:, 2] > 0.5) & (kinds[scene.face_material] != "ceiling")
    idx = np.nonzero(sel)[0]
    tris = scene.triangles()[idx].astype(np.float64)
    cen = tris.mean(axis=1)
    top = (cen[:, 2] - lv.floor_z).astype(np.float32)
    if len(idx) == 0:
        return idx, top, np.zeros(0, np.int8)
    mask = scene.face_level == li
    rc = RayCaster(scene.vertices, scene.faces[mask], num_threads=1)
    o = np.concatenate([cen[:, :2], np.full((len(cen), 1), lv.floor_z + 0.02)], axis=1).astype(np.float32)
    hits = rc.cast(o, np.tile([[0.0, 0.0, 1.0]], (len(o), 1)).astype(np.float32), normals=True)
    # An upward ray from just above the floor that leaves through a back face starts inside a solid
    # standing on the floor; one that meets a front face (or nothing) has that much clear space above.
    inside = hits.hit & (hits.normal[:, 2] > 0)
    clear = np.where(hits.hit, hits.t, top) + 0.02
    # high above the floor, the upward ray cannot tell the top of a wall from a one-sided ceiling
    # (either winding, or coinciding with the wall top): horizontal rays from below the face can
    # (they meet a solid's sides from behind)
    high = np.flatnonzero(clear > overhead_z)
    if high.size:
        pts = np.concatenate([cen[high, :2], np.full((high.size, 1), lv.floor_z + 0.5 * min(overhead_z, 1.0))], 1)
        inside[high] = rc.inside_solid(pts)
    rc.close()
    cls = np.full(len(idx), STANDING, np.int8)
    cls[~inside & (clear > raised_z)] = RAISED
    cls[~inside & (clear > overhead_z)] = OVERHEAD
    cls[top < 0.02] = FLOOR
    return idx, top, cls


def _face_rgb(scene: Scene, idx: np.ndarray, top: np.ndarray, cls: np.ndarray) -> np.ndarray:
    kinds = np.array([m.kind for m in scene.materials])[scene.face_material[idx]]
    rgb = scene.face_colors[idx].astype(np.float64) / 255.0
    out = rgb * (1.0 - 0.3 * np.clip(top / 2.2, 0, 1))[:, None]
    floor = cls == FLOOR
    out[floor] = 0.45 * rgb[floor] + 0.55
    raised = cls == RAISED
    out[raised] = 0.6 * rgb[raised] + 0.4
    wall = (kinds == "wall") & (top > 1.5)
    out[wall] = (0.17, 0.17, 0.19)
    return np.clip(out, 0, 1)


def _title(scene: Scene, li: int) -> str:
    md = scene.metadata
    b = scene.levels[li].bounds
    size = f"{b[2] - b[0]:.1f} x {b[3] - b[1]:.1f} m"
    if md.get("generator") == "navol.procedural":
        spec = md.get("spec", {})
        head = f"{spec.get('style')} seed {spec.get('seed')} (v{md.get('generator_version')})"
    else:
        head = str(md.get("name") or md.get("source") or "scene")
    rooms = f", {len(md['rooms'])} rooms" if "rooms" in md else ""
    return (f"{head} | level {scene.levels[li].name} | {size}{rooms} | {scene.num_triangles} tris | "
            f"hash {scene.content_hash()[:10]}")


def _annotate(ax, scene: Scene) -> None:
    md = scene.metadata
    lo = (md.get("spec") or {}).get("door_width", [0.62])[0]
    for d in md.get("doors", []):
        (cx, cy), hw = d["center"], d["width"] / 2
        xs, ys = ([cx, cx], [cy - hw, cy + hw]) if d["normal"] == "x" else ([cx - hw, cx + hw], [cy, cy])
        narrow = d["kind"] == "door" and d["width"] <= lo + 0.1 + 1e-6
        ax.plot(xs, ys, color="red" if narrow else ("tab:green" if d["kind"] == "opening" else "tab:orange"),
                lw=2.0, solid_capstyle="butt", zorder=5)
    for r in md.get("rooms", []):
        x0, y0, x1, y1 = r["rect"]
        ax.text((x0 + x1) / 2, (y0 + y1) / 2, r["name"], ha="center", va="center", fontsize=7, zorder=6,
                bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.65))


def _figure(scene: Scene, level: int | str, dpi: int, annotate: bool):
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.collections import PolyCollection
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    li = scene.level_index(level)
    idx, top, cls = classify_faces(scene, li)
    keep = cls != OVERHEAD
    idx, top, cls = idx[keep], top[keep], cls[keep]
    order = np.lexsort((idx, top))
    idx, top, cls = idx[order], top[order], cls[order]
    polys = scene.triangles()[idx][:, :, :2]
    rgb = _face_rgb(scene, idx, top, cls)
    b = scene.levels[li].bounds
    w, h = max(b[2] - b[0], 1.0), max(b[3] - b[1], 1.0)
    scale = 9.0 / max(w, h)
    fig = Figure(figsize=(w * scale + 1.6, h * scale + 1.9), dpi=dpi)
    ax = fig.add_axes((0.09, 0.12, 0.88, 0.8))
    ax.add_collection(PolyCollection(polys, facecolors=rgb, edgecolors=rgb, linewidths=0.25, zorder=1))
    raised = cls == RAISED
    if raised.any():
        ax.add_collection(PolyCollection(polys[raised], facecolors="none", edgecolors=(0.2, 0.2, 0.2, 0.55),
                                         linewidths=0.0, hatch="////", zorder=2))
    if annotate:
        _annotate(ax, scene)
    ax.set_xlim(b[0] - 0.3, b[2] + 0.3)
    ax.set_ylim(b[1] - 0.3, b[3] + 0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, color="0.85", lw=0.4, zorder=0)
    ax.set_axisbelow(True)
    ax.set_title(_title(scene, li), fontsize=8)
    legend = [Patch(fc=(0.17, 0.17, 0.19), label="wall"), Patch(fc=(0.6, 0.45, 0.35), label="standing (darker = taller)"),
              Patch(fc=(0.85, 0.8, 0.75), hatch="////", ec="0.3", label="raised, clear below (tables, seats)")]
    if annotate and scene.metadata.get("doors"):
        from matplotlib.lines import Line2D
        legend += [Line2D([], [], color="tab:orange", lw=2, label="door"),
                   Line2D([], [], color="red", lw=2, label="narrow door"),
                   Line2D([], [], color="tab:green", lw=2, label="opening")]
    fig.legend(handles=legend, loc="lower center", ncol=3, fontsize=7, frameon=False)
    return fig


def preview_array(scene: Scene, level: int | str = 0, dpi: int = 100, annotate: bool = True) -> np.ndarray:
    """The preview as an (H, W, 3) uint8 RGB image."""
    fig = _figure(scene, level, dpi, annotate)
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def render_preview(scene: Scene, path: str | os.PathLike, level: int | str = 0, dpi: int = 120,
                   annotate: bool = True) -> Path:
    """Write the top-down preview of ``level`` as a PNG at ``path``; returns the path."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = _figure(scene, level, dpi, annotate)
    FigureCanvasAgg(fig)
    fig.savefig(path, format="png")
    return path
