"""Importers: mesh files (GLB/GLTF/OBJ/PLY) into a :class:`Scene`, and what every importer shares.

``load_mesh_file`` reads GLB/GLTF/OBJ/PLY through trimesh and turns every
source material into one :class:`Material`; face colours come from vertex
colours, from textures sampled at the vertices' UVs (times the glTF base
colour factor), or from the material's base colour, in that order of
preference. Axes are converted to NavOL's z-up world frame:

* GLB/GLTF are y-up by the glTF specification, so ``up="auto"`` means y-up;
* OBJ has no convention; ``up="auto"`` assumes y-up, which is what Blender,
  most modelling tools and 3D-FUTURE export;
* PLY ``up="auto"`` assumes z-up, the convention of scan datasets (ScanNet,
  Matterport3D, Replica).

``up="y"`` / ``up="z"`` override the convention (for files that break it).
The y-up -> z-up conversion is the proper rotation ``(x, y, z) -> (x, -z, y)``
(+90 deg about x), so winding and handedness are kept.

``check_file`` checks that a file exists, is not empty and that its first bytes
match its extension; :class:`ImportConfig`, :class:`MeshPart`, ``scene_from_parts``,
``guess_kind`` and ``axis_matrix`` are shared by the USD (:mod:`navol.scenes.usd`),
3D-FRONT (:mod:`navol.scenes.front3d`) and Gazebo SDF (:mod:`navol.scenes.sdf`)
importers; the dispatcher over every format is :func:`navol.scenes.loader.load_scene_any`. Every problem is one :class:`SceneError` naming
the file. Imported scenes are raw: run :func:`navol.scenes.repair.repair_scene`
to clean them and put the floor at z = 0.
"""

from __future__ import annotations

import dataclasses
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from navol.config import check, check_choice
from navol.errors import SceneError
from navol.scenes.scene import Level, Material, Scene

logger = logging.getLogger(__name__)

__all__ = ["ImportConfig", "MeshPart", "load_mesh_file", "scene_from_parts", "trimesh_parts",
           "guess_kind", "axis_matrix", "MESH_SUFFIXES", "USD_SUFFIXES", "SDF_SUFFIXES",
           "SUPPORTED_SUFFIXES"]

MESH_SUFFIXES = (".glb", ".gltf", ".obj", ".ply")
USD_SUFFIXES = (".usd", ".usda", ".usdc")
SDF_SUFFIXES = (".sdf", ".world")  # Gazebo worlds / models (navol.scenes.sdf)
SUPPORTED_SUFFIXES = (".npz",) + MESH_SUFFIXES + USD_SUFFIXES + (".json",) + SDF_SUFFIXES

#: y-up -> z-up: +90 deg about x, (x, y, z) -> (x, -z, y). Row-vector convention: v @ M.T.
_Y_TO_Z = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])

_KIND_WORDS = (
    ("floor", ("floor", "ground", "carpet", "rug")),
    ("ceiling", ("ceiling", "ceil", "roof")),
    ("wall", ("wall", "baseboard", "column", "pillar", "beam", "slab")),
    ("door", ("door", "window", "pocket")),
    ("furniture", ("table", "desk", "chair", "sofa", "bed", "cabinet", "shelf", "shelves", "wardrobe",
                   "stool", "bench", "furniture", "lamp", "armchair", "nightstand", "stand")),
    ("clutter", ("plant", "box", "clutter", "bottle", "vase", "book")),
)


@dataclass(frozen=True)
class ImportConfig:
    """How mesh files are read into a Scene (see the module docstring for axis conventions)."""

    up: str = "auto"  # up axis of the file: auto (by format: GLB/GLTF/OBJ y-up, PLY z-up) | y | z
    scale: float | None = None  # multiply coordinates by this factor after axis
                                # conversion (e.g. 0.01 for cm); none = as stored
    texture_colors: bool = True  # sample textures at vertex UVs for face colours (false: material base colour)
    default_color: tuple[int, int, int] = (180, 180, 180)  # RGB (0-255) of faces that carry no colour information

    def __post_init__(self) -> None:
        check_choice(self, "up", ("auto", "y", "z"))
        if self.scale is not None:
            check(np.isfinite(self.scale) and self.scale > 0, "ImportConfig", "scale",
                  f"must be a positive finite number or None, got {self.scale!r}")
        check(len(self.default_color) == 3 and all(0 <= int(c) <= 255 for c in self.default_color),
              "ImportConfig", "default_color", f"must be 3 ints in 0..255, got {self.default_color!r}")


@dataclass
class MeshPart:
    """One piece of an imported scene, already in the z-up world frame.

    vertices: (V, 3) float64 [m]; faces: (F, 3) int; material: its :class:`Material`;
    face_colors: (F, 3) uint8 RGB.
    """

    vertices: np.ndarray
    faces: np.ndarray
    material: Material
    face_colors: np.ndarray


def guess_kind(*names: str) -> str:
    """Semantic material kind (floor, wall, ceiling, door, furniture, clutter, other) from names."""
    text = " ".join(n for n in names if n).lower()
    for kind, words in _KIND_WORDS:
        if any(w in text for w in words):
            return kind
    return "other"


def axis_matrix(up: str) -> np.ndarray:
    """(3, 3) rotation taking a file's frame with the given up axis (``"y"``/``"z"``) to z-up."""
    if up == "y":
        return _Y_TO_Z.copy()
    if up == "z":
        return np.eye(3)
    raise ValueError(f"up must be 'y' or 'z', got {up!r}")


def scene_from_parts(parts: Sequence[MeshPart], source: str, metadata: dict[str, Any] | None = None,
                     level_name: str = "0") -> Scene:
    """Assemble parts into a one-level Scene (equal materials shared; a different one under a
    name already taken is renamed ``name#2``, ``name#3``, ...).

    The level's floor_z is the lowest vertex z; :func:`navol.scenes.repair.repair_scene`
    detects the real floor. Raises :class:`SceneError` naming ``source`` for empty or
    non-finite geometry.
    """
    parts = [p for p in parts if len(p.faces)]
    if not parts:
        raise SceneError(source, "contains no triangles")
    mats: list[Material] = []
    index: dict[str, int] = {}
    verts, faces, fmat, fcol = [], [], [], []
    nv = 0
    for p in parts:
        v = np.asarray(p.vertices, np.float64)
        if not np.isfinite(v).all():
            bad = int((~np.isfinite(v)).any(axis=1).sum())
            raise SceneError(source, f"{bad} vertices are NaN or infinite (in {p.material.name!r})")
        f = np.asarray(p.faces, np.int64)
        if f.min() < 0 or f.max() >= len(v):
            raise SceneError(source, f"face indices out of range in {p.material.name!r}")
        mat = p.material
        key = mat.name
        if key in index and mats[index[key]] != mat:  # another source material under the same name
            k = 2
            while f"{mat.name}#{k}" in index and mats[index[f"{mat.name}#{k}"]] != mat:
                k += 1
            key = f"{mat.name}#{k}"
        if key not in index:
            index[key] = len(mats)
            mats.append(mat if key == mat.name else dataclasses.replace(mat, name=key))
        verts.append(v)
        faces.append(f + nv)
        fmat.append(np.full(len(f), index[key], np.int32))
        fcol.append(np.asarray(p.face_colors, np.uint8).reshape(len(f), 3))
        nv += len(v)
    v = np.concatenate(verts)
    f_all = np.concatenate(faces)
    lo, hi = v.min(0), v.max(0)
    if np.abs(v).max() > 1e30:
        raise SceneError(source, f"coordinates too large ({np.abs(v).max():.3g})")
    level = Level(level_name, float(lo[2]), float(lo[2]), float(hi[2]),
                  (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])))
    try:
        return Scene(v.astype(np.float32), f_all, np.concatenate(fmat),
                     np.concatenate(fcol), np.zeros(len(f_all), np.int16),
                     mats, [level], dict(metadata or {}))
    except SceneError as e:
        raise SceneError(source, e.problem) from None


# ----------------------------------------------------------------- file checks
_MAGIC = {
    ".glb": (b"glTF",), ".npz": (b"PK\x03\x04", b"PK\x05\x06"), ".ply": (b"ply",),
    ".usdc": (b"PXR-USDC",), ".usda": (b"#usda",), ".usd": (b"PXR-USDC", b"#usda"),
}


def _sniff(head: bytes) -> str:
    """Best guess of a file's format from its first bytes (``"unknown"`` if none fits)."""
    for fmt, magics in (("GLB", (b"glTF",)), ("NPZ/zip", (b"PK\x03\x04",)), ("PLY", (b"ply",)),
                        ("USDC", (b"PXR-USDC",)), ("USDA", (b"#usda",))):
        if head.startswith(magics):
            return fmt
    text = head.lstrip()
    if text.startswith((b"{", b"[")):
        return "JSON"
    if text.startswith((b"<", b"\xef\xbb\xbf<")):  # (a UTF-8 byte order mark may lead)
        return "XML"
    try:
        lines = text.decode("utf-8").splitlines()
    except UnicodeDecodeError:
        return "binary data"
    if any(ln.startswith(("v ", "f ", "vn ", "vt ", "o ", "g ", "mtllib", "usemtl")) for ln in lines):
        return "OBJ"
    return "text"


def check_file(path: str | os.PathLike) -> Path:
    """Check ``path`` exists, is a readable non-empty file whose first bytes fit its extension."""
    p = Path(path)
    if not p.exists():
        raise SceneError(str(p), "file does not exist")
    if p.is_dir():
        raise SceneError(str(p), "is a directory, not a scene file")
    suffix = p.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise SceneError(str(p), f"unknown scene format {p.suffix or '(no extension)'!r}; "
                                 f"supported: {', '.join(SUPPORTED_SUFFIXES)}")
    try:
        size = p.stat().st_size
        with open(p, "rb") as fh:
            head = fh.read(512)
    except OSError as e:
        raise SceneError(str(p), f"cannot be read ({e.strerror or e})") from None
    if size == 0:
        raise SceneError(str(p), "file is empty (0 bytes)")
    found = _sniff(head)
    expected = _MAGIC.get(suffix)
    ok = head.startswith(expected) if expected else {
        ".gltf": found == "JSON", ".json": found == "JSON", ".obj": found in ("OBJ", "text"),
        ".sdf": found == "XML", ".world": found == "XML"}[suffix]
    if suffix == ".obj" and found == "text":
        ok = False
    if not ok:
        raise SceneError(str(p), f"content does not match its extension {p.suffix!r} "
                                 f"(the file looks like {found})")
    return p


# ------------------------------------------------------------------ mesh files
def _visual_colors(geom, cfg: ImportConfig) -> tuple[np.ndarray, str | None, np.ndarray | None]:
    """(F, 3) uint8 face colours, source material name (or None) and base RGB (or None)."""
    nf = len(geom.faces)
    vis = geom.visual
    default = np.tile(np.asarray(cfg.default_color, np.uint8), (nf, 1))
    kind = getattr(vis, "kind", None)
    if kind == "texture":
        mat = vis.material
        base = None
        try:
            base = np.asarray(mat.main_color, np.float64)[:3]
        except Exception:  # noqa: BLE001 - odd material types: fall back to default colour
            base = None
        colors = _texture_face_colors(geom, mat, cfg) if cfg.texture_colors else None
        if colors is None:
            colors = default if base is None else np.tile(np.clip(base, 0, 255).astype(np.uint8), (nf, 1))
        name = getattr(mat, "name", None)
        return colors, (str(name) if name else None), base
    if kind in ("vertex", "face"):
        return np.asarray(vis.face_colors, np.uint8)[:, :3].copy(), None, None
    return default, None, None


def _texture_face_colors(geom, mat, cfg: ImportConfig) -> np.ndarray | None:
    """Face colours sampled from the material's texture at the vertex UVs, or None."""
    uv = getattr(geom.visual, "uv", None)
    image = getattr(mat, "baseColorTexture", None) or getattr(mat, "image", None)
    if uv is None or image is None or len(uv) != len(geom.vertices):
        return None
    try:
        vc = np.asarray(mat.to_color(np.asarray(uv, np.float64)), np.float64)
    except Exception as e:  # noqa: BLE001 - a broken texture should not abort the import
        logger.warning("texture of material %r unreadable (%s); using its base colour", mat.name, e)
        return None
    if vc.ndim != 2 or len(vc) != len(geom.vertices):
        return None
    factor = getattr(mat, "baseColorFactor", None)
    if factor is not None:  # glTF: texture * factor
        vc[:, :3] *= np.asarray(factor, np.float64)[:3] / 255.0
    fc = vc[np.asarray(geom.faces)][:, :, :3].mean(axis=1)
    return np.clip(np.rint(fc), 0, 255).astype(np.uint8)


def _resolve_up(path: Path, up: str) -> str:
    if up != "auto":
        return up
    return "z" if path.suffix.lower() == ".ply" else "y"


def trimesh_parts(tscene, path: Path, up: str, scale: float, cfg: ImportConfig) -> list[MeshPart]:
    """Every triangle geometry of a trimesh scene graph, transformed to z-up world metres."""
    import trimesh

    rot = axis_matrix(up) * scale
    parts: list[MeshPart] = []
    skipped = 0
    for node in tscene.graph.nodes_geometry:
        transform, geom_name = tscene.graph[node]
        geom = tscene.geometry.get(geom_name)
        if not isinstance(geom, trimesh.Trimesh):
            skipped += 1
            continue
        if len(geom.faces) == 0:
            continue
        v = np.asarray(geom.vertices, np.float64)
        v = v @ np.asarray(transform, np.float64)[:3, :3].T + np.asarray(transform, np.float64)[:3, 3]
        if np.linalg.det(np.asarray(transform, np.float64)[:3, :3]) < 0:  # mirrored node: keep outward winding
            faces = np.asarray(geom.faces)[:, ::-1]
        else:
            faces = np.asarray(geom.faces)
        colors, mat_name, base = _visual_colors(geom, cfg)
        name = mat_name or (f"{geom_name}" if len(tscene.geometry) > 1 else "default")
        if base is None:
            base = np.median(colors, axis=0)
        mat = Material(name, tuple(int(c) for c in np.clip(np.rint(base), 0, 255)),
                       kind=guess_kind(name, str(node), str(geom_name)))
        parts.append(MeshPart(v @ rot.T, faces, mat, colors))
    if skipped:
        logger.info("%s: skipped %d non-triangle geometries (points/lines)", path, skipped)
    return parts


def load_mesh_file(path: str | os.PathLike, up: str | None = None, scale: float | None = None,
                   cfg: ImportConfig | None = None) -> Scene:
    """Read a GLB/GLTF/OBJ/PLY file into a one-level, z-up :class:`Scene` (metres if the file is).

    ``up`` and ``scale`` override the fields of ``cfg`` (see :class:`ImportConfig`).
    Vertices: (V, 3) float32 world frame; one Material per source material; the
    scene is not repaired. Errors: :class:`SceneError` naming the file.
    """
    cfg = cfg or ImportConfig()
    over = {k: v for k, v in (("up", up), ("scale", scale)) if v is not None}
    cfg = dataclasses.replace(cfg, **over) if over else cfg
    p = check_file(path)
    if p.suffix.lower() not in MESH_SUFFIXES:
        raise SceneError(str(p), f"not a mesh file ({', '.join(MESH_SUFFIXES)})")
    import trimesh

    try:
        tscene = trimesh.load_scene(str(p), process=False)
    except Exception as e:  # noqa: BLE001 - every reader failure becomes one SceneError
        raise SceneError(str(p), f"cannot be read as {p.suffix[1:].upper()}: {type(e).__name__}: {e}") from None
    axis = _resolve_up(p, cfg.up)
    parts = trimesh_parts(tscene, p, axis, float(cfg.scale or 1.0), cfg)
    if not parts:
        raise SceneError(str(p), "contains no triangle meshes")
    meta = {"source": p.name, "format": p.suffix[1:].lower(), "up": axis, "scale": float(cfg.scale or 1.0)}
    scene = scene_from_parts(parts, str(p), meta)
    logger.info("%s: %d triangles, %d materials (up=%s)", p, scene.num_triangles, len(scene.materials), axis)
    return scene
