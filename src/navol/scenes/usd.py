"""USD / USDA / USDC import through usd-core (the optional ``usd`` extra).

Every ``UsdGeom.Mesh`` prim of the stage (instance proxies included, invisible
prims skipped) becomes triangles in NavOL's z-up metre world frame:

* points are taken to world space with each prim's composed local-to-world
  transform (USD uses row vectors: ``p_world = [p, 1] @ M``);
* the stage's ``upAxis`` (``Y`` or ``Z``; ``ImportConfig.up`` overrides it) is
  rotated to z-up and ``metersPerUnit`` scales to metres (times
  ``ImportConfig.scale`` if given); an unauthored ``metersPerUnit`` is USD's
  fallback, 0.01 (centimetres), and an unauthored ``upAxis`` is y;
* polygons are fan-triangulated; ``orientation = "leftHanded"`` and mirroring
  transforms flip the winding so normals stay outward;
* ``primvars:displayColor`` (constant, uniform, vertex or faceVarying; linear
  0..1 values mapped to 0..255 without gamma) becomes face colours; otherwise
  the bound material's UsdPreviewSurface ``diffuseColor``, else the default colour;
* one :class:`Material` per bound USD material (by prim name), ``"default"`` otherwise.

Not read: GeomSubsets (per-face material bindings), hole indices, subdivision,
non-mesh gprims (Cube, Sphere, ...: counted and logged). Animated attributes are
read at the default time, else at their earliest time sample.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import numpy as np

from navol.errors import SceneError
from navol.scenes.importers import (ImportConfig, MeshPart, axis_matrix, check_file, guess_kind,
                                    scene_from_parts)
from navol.scenes.scene import Material, Scene

logger = logging.getLogger(__name__)

__all__ = ["load_usd", "fan_triangulate"]


def _pxr():
    try:
        from pxr import Usd, UsdGeom, UsdShade
    except ImportError:
        return None
    return Usd, UsdGeom, UsdShade


def fan_triangulate(counts: np.ndarray, indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fan-triangulate polygons.

    counts: (P,) int vertices per polygon; indices: (sum(counts),) int vertex indices.
    Returns triangles (T, 3) int64 and, per triangle, its polygon index (T,) int64.
    Polygons with fewer than 3 vertices are dropped.
    """
    counts = np.asarray(counts, np.int64)
    indices = np.asarray(indices, np.int64)
    if counts.sum() != len(indices):
        raise ValueError(f"faceVertexCounts sum {counts.sum()} != {len(indices)} faceVertexIndices")
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    ntri = np.maximum(counts - 2, 0)
    poly = np.repeat(np.arange(len(counts)), ntri)
    k = np.arange(ntri.sum()) - np.repeat(np.cumsum(ntri) - ntri, ntri)  # 0..n-3 within the polygon
    s = starts[poly]
    tris = np.stack([indices[s], indices[s + k + 1], indices[s + k + 2]], axis=1)
    return tris, poly


def _corner_index(counts: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """(T, 3) face-varying corner indices of the fan triangles."""
    counts = np.asarray(counts, np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    ntri = np.maximum(counts - 2, 0)
    k = np.arange(len(poly)) - np.repeat(np.cumsum(ntri) - ntri, ntri)
    s = starts[poly]
    return np.stack([s, s + k + 1, s + k + 2], axis=1)


def _display_colors(mesh, tris, poly, counts, npoints: int) -> np.ndarray | None:
    """(T, 3) float 0..1 face colours from ``primvars:displayColor``, or None."""
    pv = mesh.GetDisplayColorPrimvar()
    if not pv or not pv.HasValue():
        return None
    vals = pv.ComputeFlattened()
    if vals is None or len(vals) == 0:
        return None
    c = np.asarray(vals, np.float64).reshape(-1, 3)
    interp = pv.GetInterpolation()
    if interp == "constant" or len(c) == 1:
        return np.tile(c[0], (len(tris), 1))
    if interp == "uniform" and len(c) == len(counts):
        return c[poly]
    if interp in ("vertex", "varying") and len(c) == npoints:
        return c[tris].mean(axis=1)
    if interp == "faceVarying" and len(c) == int(np.sum(counts)):
        return c[_corner_index(counts, poly)].mean(axis=1)
    return None


def _bound_material(prim, UsdShade) -> tuple[str | None, np.ndarray | None]:
    """Name of the material bound to ``prim`` and its preview-surface diffuse colour (0..1)."""
    try:
        mat, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    except Exception:  # noqa: BLE001 - malformed bindings: treat as unbound
        return None, None
    if not mat:
        return None, None
    color = None
    for child in mat.GetPrim().GetAllChildren():
        shader = UsdShade.Shader(child)
        if not shader:
            continue
        inp = shader.GetInput("diffuseColor")
        if inp and inp.Get() is not None:
            color = np.asarray(inp.Get(), np.float64)[:3]
            break
    return mat.GetPrim().GetName(), color


def _value(attr, Usd):
    """An attribute's default value, else its earliest time sample (None if neither)."""
    v = attr.Get()
    return attr.Get(Usd.TimeCode.EarliestTime()) if v is None else v


def _mesh_part(prim, frame: np.ndarray, cfg: ImportConfig, mods: tuple, source: str) -> MeshPart | None:
    """One USD mesh prim -> a MeshPart in world z-up metres (None if it has no triangles)."""
    Usd, UsdGeom, UsdShade = mods
    mesh = UsdGeom.Mesh(prim)
    pts, counts, idx = (_value(a, Usd) for a in (mesh.GetPointsAttr(), mesh.GetFaceVertexCountsAttr(),
                                                  mesh.GetFaceVertexIndicesAttr()))
    if pts is None or counts is None or idx is None or len(pts) == 0 or len(counts) == 0:
        return None
    pts = np.asarray(pts, np.float64).reshape(-1, 3)
    try:
        tris, poly = fan_triangulate(np.asarray(counts), np.asarray(idx))
    except ValueError as e:
        raise SceneError(source, f"mesh {prim.GetPath()}: {e}") from None
    if len(tris) == 0:
        return None
    if tris.max() >= len(pts) or tris.min() < 0:
        raise SceneError(source, f"mesh {prim.GetPath()}: face vertex index out of range")
    m = np.asarray(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(Usd.TimeCode.Default()), np.float64)
    world = pts @ m[:3, :3] + m[3, :3]
    flip = (np.linalg.det(m[:3, :3]) < 0) != (mesh.GetOrientationAttr().Get() == "leftHanded")
    if flip:
        tris = tris[:, ::-1]
    mat_name, diffuse = _bound_material(prim, UsdShade)
    colors = _display_colors(mesh, tris, poly, np.asarray(counts), len(pts))
    if colors is None and diffuse is not None:
        colors = np.tile(diffuse, (len(tris), 1))
    if colors is None:
        rgb = np.tile(np.asarray(cfg.default_color, np.uint8), (len(tris), 1))
    else:
        rgb = np.clip(np.rint(colors * 255.0), 0, 255).astype(np.uint8)
    name = mat_name or "default"
    base = np.median(rgb, axis=0) if diffuse is None else np.clip(np.rint(diffuse * 255), 0, 255)
    material = Material(name, tuple(int(c) for c in base), kind=guess_kind(name, str(prim.GetPath())))
    return MeshPart(world @ frame.T, tris, material, rgb)


def load_usd(path: str | os.PathLike, cfg: ImportConfig | None = None) -> Scene:
    """Read a USD stage (``.usd``, ``.usda``, ``.usdc``) into a one-level z-up Scene [m].

    Raises :class:`SceneError` naming the file when usd-core is missing
    (``pip install 'navol[usd]'``), the stage cannot be opened, or it holds no meshes.
    """
    cfg = cfg or ImportConfig()
    p = check_file(path)
    mods = _pxr()
    if mods is None:
        raise SceneError(str(p), "reading USD needs usd-core: pip install 'navol[usd]'")
    Usd, UsdGeom, _ = mods
    try:
        stage = Usd.Stage.Open(str(p))
    except Exception as e:  # noqa: BLE001 - pxr raises Tf errors of its own type
        msg = str(e).strip().splitlines()[-1] if str(e).strip() else type(e).__name__
        raise SceneError(str(p), f"cannot be opened as USD: {msg}") from None
    if stage is None:
        raise SceneError(str(p), "cannot be opened as USD")
    stage_up = str(UsdGeom.GetStageUpAxis(stage)).lower()
    up = cfg.up if cfg.up != "auto" else stage_up
    mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
    scale = mpu * float(cfg.scale or 1.0)
    frame = axis_matrix(up) * scale
    parts: list[MeshPart] = []
    other = 0
    for prim in Usd.PrimRange.Stage(stage, Usd.TraverseInstanceProxies()):
        if not prim.IsA(UsdGeom.Gprim):
            continue
        img = UsdGeom.Imageable(prim)
        if img.ComputeVisibility(Usd.TimeCode.Default()) == UsdGeom.Tokens.invisible:
            continue
        if not prim.IsA(UsdGeom.Mesh):
            other += 1
            continue
        part = _mesh_part(prim, frame, cfg, mods, str(p))
        if part is not None:
            parts.append(part)
    if other:
        logger.warning("%s: skipped %d non-mesh gprims (Cube/Sphere/...)", p, other)
    if not parts:
        raise SceneError(str(p), "stage contains no triangle meshes")
    meta: dict[str, Any] = {"source": p.name, "format": "usd", "up": up, "meters_per_unit": mpu,
                            "scale": scale}
    scene = scene_from_parts(parts, str(p), meta)
    logger.info("%s: %d triangles from %d meshes (up=%s, metersPerUnit=%g)", p, scene.num_triangles,
                len(parts), up, mpu)
    return scene
