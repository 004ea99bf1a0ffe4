"""3D-FRONT house JSON import (architecture from the JSON, furniture from 3D-FUTURE or boxes).

The fields read (as the official 3D-FRONT toolbox and BlenderProc read them):

* ``mesh[]``: architecture embedded in the JSON: ``uid``, ``type`` (``Floor``,
  ``WallInner``, ``WallOuter``, ``Ceiling``, ``Baseboard``, ``Door``,
  ``Window``, ``SlabSide``, ...), ``xyz`` (flat list, house coordinates, y-up,
  metres), ``faces`` (flat list of triangle vertex indices) and ``material``
  (a ``material[].uid``). Every mesh of the list is loaded, untransformed.
* ``material[]``: ``uid`` and ``color`` (RGBA 0..255) -> face colours.
* ``furniture[]``: ``uid``, ``jid`` (the 3D-FUTURE model id), ``category`` /
  ``title`` (material name), optional ``bbox`` or ``size`` (see below), ``valid``.
* ``scene.room[]``: ``type``, ``instanceid`` and ``children[]`` with ``ref``
  (a furniture or mesh uid), ``pos`` (3), ``rot`` (quaternion ``[x, y, z, w]``)
  and ``scale`` (3). A furniture vertex ``v`` of the model frame lands at
  ``R(rot) @ (scale * v) + pos`` in the house frame.

Furniture geometry, per instance:

* with ``Front3DConfig.future_dir``: ``<future_dir>/<jid>/raw_model.obj`` (y-up
  metres, with its ``model.mtl`` / ``texture.png`` colours); a missing model falls
  back to a box (``missing_model="box"``), is skipped, or raises;
* otherwise a box. Its extents are the furniture entry's ``bbox`` or ``size``:
  three numbers = full extents along the model's x, y (up), z in metres, or six =
  ``[xmin, ymin, zmin, xmax, ymax, zmax]``; values over 20 are taken as
  centimetres. Without either, ``Front3DConfig.default_box``. A 3-number box is
  centred on the model's x/z origin and stands on y = 0.

Finally the house is rotated from y-up to z-up (``(x, y, z) -> (x, -z, y)``) and
scaled by ``ImportConfig.scale`` if given.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from navol.config import check, check_choice
from navol.errors import SceneError
from navol.scenes.builder import box_mesh
from navol.scenes.importers import (ImportConfig, MeshPart, axis_matrix, check_file, guess_kind,
                                    load_mesh_file, scene_from_parts)
from navol.scenes.scene import Material, Scene

logger = logging.getLogger(__name__)

__all__ = ["Front3DConfig", "load_front3d", "quaternion_matrix"]


@dataclass(frozen=True)
class Front3DConfig:
    """Options of the 3D-FRONT importer."""

    future_dir: str | None = None  # 3D-FUTURE-model folder holding <jid>/raw_model.obj; none: furniture as boxes
    include_ceiling: bool = True  # keep Ceiling meshes (false drops every mesh whose type names a ceiling)
    missing_model: str = "box"  # a furniture model missing from future_dir: box | skip | raise
    default_box: tuple[float, float, float] = (0.6, 0.8, 0.6)  # extents [m] (x, height, z) of a furniture
        # box without bbox/size information
    furniture_color: tuple[int, int, int] = (150, 120, 90)  # RGB of furniture boxes and uncoloured models
    architecture_color: tuple[int, int, int] = (200, 200, 200)  # RGB of architecture meshes whose
        # material has no colour

    def __post_init__(self) -> None:
        check_choice(self, "missing_model", ("box", "skip", "raise"))
        check(len(self.default_box) == 3 and all(float(x) > 0 for x in self.default_box),
              "Front3DConfig", "default_box", f"must be 3 positive extents [m], got {self.default_box!r}")
        for name in ("furniture_color", "architecture_color"):
            c = getattr(self, name)
            check(len(c) == 3 and all(0 <= int(x) <= 255 for x in c), "Front3DConfig", name,
                  f"must be 3 ints in 0..255, got {c!r}")


def quaternion_matrix(q) -> np.ndarray:
    """(3, 3) rotation of a quaternion given as ``[x, y, z, w]`` (normalised here)."""
    x, y, z, w = (float(c) for c in q)
    n = np.sqrt(x * x + y * y + z * z + w * w)
    if not n > 0 or not np.isfinite(n):
        raise ValueError(f"invalid quaternion {list(q)}")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _read_json(p: Path) -> dict[str, Any]:
    try:
        with open(p, encoding="utf-8") as fh:
            data = json.load(fh)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise SceneError(str(p), f"not valid JSON: {e}") from None
    except OSError as e:
        raise SceneError(str(p), f"cannot be read ({e.strerror or e})") from None
    if not isinstance(data, dict):
        raise SceneError(str(p), "not a 3D-FRONT house: the JSON is not an object")
    for key in ("mesh", "scene"):
        if key not in data:
            raise SceneError(str(p), f"not a 3D-FRONT house: missing key {key!r}")
    if not isinstance(data["scene"], dict) or not isinstance(data["scene"].get("room", []), list):
        raise SceneError(str(p), "not a 3D-FRONT house: 'scene.room' must be a list")
    return data


def _rgb(color, fallback) -> tuple[int, int, int]:
    """RGB 0..255 of a 3D-FRONT ``color`` (RGBA 0..255), else ``fallback``."""
    if isinstance(color, (list, tuple)) and len(color) >= 3:
        try:
            vals = [float(c) for c in color[:3]]
        except (TypeError, ValueError):
            return tuple(fallback)
        return tuple(int(np.clip(round(v), 0, 255)) for v in vals)
    return tuple(fallback)


def _architecture(data: dict, p: Path, cfg: Front3DConfig) -> list[MeshPart]:
    """Architecture meshes (house frame, y-up) as parts, one Material per mesh type."""
    colors = {m.get("uid"): _rgb(m.get("color"), cfg.architecture_color)
              for m in data.get("material", []) if isinstance(m, dict)}
    parts = []
    for i, mesh in enumerate(data["mesh"]):
        uid = mesh.get("uid", f"#{i}")
        mtype = str(mesh.get("type", "")).strip() or "Other"
        kind = guess_kind(mtype)
        if kind == "ceiling" and not cfg.include_ceiling:
            continue
        try:
            v = np.asarray(mesh["xyz"], np.float64).reshape(-1, 3)
            f = np.asarray(mesh["faces"], np.int64).reshape(-1, 3)
        except (KeyError, ValueError, TypeError) as e:
            raise SceneError(str(p), f"mesh {uid!r} ({mtype}): bad 'xyz'/'faces' ({type(e).__name__}: {e})") from None
        if len(f) == 0:
            continue
        if f.min() < 0 or f.max() >= len(v):
            raise SceneError(str(p), f"mesh {uid!r} ({mtype}): face index out of range [0, {len(v)})")
        col = colors.get(mesh.get("material"), tuple(cfg.architecture_color))
        mat = Material(mtype, col, kind=kind)
        parts.append(MeshPart(v, f, mat, np.tile(np.asarray(col, np.uint8), (len(f), 1))))
    return parts


def _box_extents(entry: dict, cfg: Front3DConfig) -> tuple[np.ndarray, np.ndarray]:
    """Model-frame box corners (lo, hi) [m] of a furniture entry (y up)."""
    raw = entry.get("bbox", entry.get("size"))
    vals = None
    if isinstance(raw, (list, tuple)) and len(raw) in (3, 6):
        try:
            vals = np.asarray(raw, np.float64)
        except (TypeError, ValueError):
            vals = None
    if vals is None or not np.isfinite(vals).all():
        ext = np.asarray(cfg.default_box, np.float64)
        return np.array([-ext[0] / 2, 0.0, -ext[2] / 2]), np.array([ext[0] / 2, ext[1], ext[2] / 2])
    if np.abs(vals).max() > 20.0:
        vals = vals * 0.01
    if len(vals) == 6:
        lo, hi = vals[:3], vals[3:]
    else:
        ext = np.abs(vals)
        lo, hi = np.array([-ext[0] / 2, 0.0, -ext[2] / 2]), np.array([ext[0] / 2, ext[1], ext[2] / 2])
    hi = np.maximum(hi, lo + 1e-3)
    return lo, hi


def _furniture_name(entry: dict) -> str:
    name = entry.get("category") or entry.get("title") or entry.get("super-category") or "furniture"
    return str(name).split("/")[0].strip() or "furniture"


def _model_parts(entry: dict, cfg: Front3DConfig, cache: dict, source: str) -> list[MeshPart] | None:
    """Parts of a furniture model in its own (y-up) frame, or None when it is not available."""
    jid = str(entry.get("jid", ""))
    if cfg.future_dir is None or not jid:
        return None
    if jid in cache:
        return cache[jid]
    obj = Path(cfg.future_dir) / jid / "raw_model.obj"
    parts = None
    if obj.exists():
        try:
            s = load_mesh_file(obj, up="z")  # "z": keep the model's own y-up frame untouched
        except SceneError as e:
            if cfg.missing_model == "raise":
                raise
            logger.warning("%s: furniture model unreadable (%s); using %s", source, e, cfg.missing_model)
        else:
            name = _furniture_name(entry)
            parts = []
            for mi, m in enumerate(s.materials):
                sel = s.face_material == mi
                parts.append(MeshPart(s.vertices.astype(np.float64), s.faces[sel],
                                      dataclasses.replace(m, name=f"{name}/{m.name}", kind="furniture"),
                                      s.face_colors[sel]))
    elif cfg.missing_model == "raise":
        raise SceneError(source, f"furniture model {obj} (jid {jid}) does not exist")
    cache[jid] = parts
    return parts


def _instance_transform(child: dict, source: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    try:
        pos = np.asarray(child.get("pos", [0, 0, 0]), np.float64).reshape(3)
        scale = np.asarray(child.get("scale", [1, 1, 1]), np.float64).reshape(3)
        rot = quaternion_matrix(child.get("rot", [0, 0, 0, 1]))
    except (ValueError, TypeError) as e:
        raise SceneError(source, f"instance {child.get('instanceid', child.get('ref'))!r}: bad pos/rot/scale "
                                 f"({e})") from None
    return pos, rot, scale


def _furniture(data: dict, p: Path, cfg: Front3DConfig) -> tuple[list[MeshPart], dict[str, int]]:
    """Placed furniture instances (house frame, y-up) and counts by source."""
    furn = {f.get("uid"): f for f in data.get("furniture", []) if isinstance(f, dict)}
    cache: dict[str, Any] = {}
    parts, counts = [], {"models": 0, "boxes": 0, "skipped": 0}
    col = np.asarray(cfg.furniture_color, np.uint8)
    for room in data["scene"].get("room", []):
        for child in room.get("children", []) or []:
            entry = furn.get(child.get("ref"))
            if entry is None or entry.get("valid", True) is False:
                continue
            pos, rot, scale = _instance_transform(child, str(p))
            model = _model_parts(entry, cfg, cache, str(p))
            if model is None and cfg.future_dir is not None and cfg.missing_model == "skip":
                counts["skipped"] += 1
                continue
            if model is None:
                lo, hi = _box_extents(entry, cfg)
                v, f = box_mesh(lo, hi)
                name = _furniture_name(entry)
                model = [MeshPart(v, f, Material(name, tuple(cfg.furniture_color), kind="furniture"),
                                  np.tile(col, (len(f), 1)))]
                counts["boxes"] += 1
            else:
                counts["models"] += 1
            flip = np.prod(np.sign(scale)) < 0
            for part in model:
                v = (part.vertices * scale) @ rot.T + pos
                faces = part.faces[:, ::-1] if flip else part.faces
                parts.append(MeshPart(v, faces, part.material, part.face_colors))
    return parts, counts


def load_front3d(path: str | os.PathLike, cfg: Front3DConfig | None = None,
                 import_cfg: ImportConfig | None = None) -> Scene:
    """Read a 3D-FRONT house JSON into a one-level z-up Scene [m] (not repaired).

    ``import_cfg.scale`` rescales the result; ``import_cfg.up="z"`` disables the
    y-up -> z-up rotation (3D-FRONT is y-up). Errors: :class:`SceneError` naming the file.
    """
    cfg = cfg or Front3DConfig()
    icfg = import_cfg or ImportConfig()
    p = check_file(path)
    if cfg.future_dir is not None and not Path(cfg.future_dir).is_dir():
        raise SceneError(str(cfg.future_dir), "3D-FUTURE model folder (Front3DConfig.future_dir) does not exist")
    data = _read_json(p)
    parts = _architecture(data, p, cfg)
    furn, counts = _furniture(data, p, cfg)
    parts += furn
    if not parts:
        raise SceneError(str(p), "house has no architecture meshes and no furniture")
    frame = axis_matrix("z" if icfg.up == "z" else "y") * float(icfg.scale or 1.0)
    parts = [dataclasses.replace(q, vertices=q.vertices @ frame.T) for q in parts]
    rooms = [{"type": r.get("type"), "instanceid": r.get("instanceid")} for r in data["scene"].get("room", [])]
    meta = {"source": p.name, "format": "3d-front", "uid": data.get("uid"), "rooms": rooms,
            "furniture": counts, "future_dir": cfg.future_dir}
    scene = scene_from_parts(parts, str(p), meta)
    logger.info("%s: %d triangles, %d rooms, furniture %s", p, scene.num_triangles, len(rooms), counts)
    return scene
