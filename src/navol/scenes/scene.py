"""The ``Scene``: a triangle mesh with materials, per-face colours and levels.

A scene is what every other part of NavOL reads: the walkable map is ray cast
from it, the renderer shades its faces, the benchmark pins it by its content
hash. World frame: z up, metres.

Storage is a NumPy ``.npz`` archive (open, no pickle) holding the arrays plus a
JSON header with materials, levels and metadata; ``save`` -> ``load``
round-trips bit-exactly.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from navol.atomic import write_atomic
from navol.errors import NotFoundError, SceneError

__all__ = ["Material", "Level", "Scene", "SCENE_FORMAT_VERSION", "PATTERNS"]

SCENE_FORMAT_VERSION = 1
#: Procedural surface patterns the renderer knows (see ``navol.sim``).
PATTERNS = ("solid", "stripes", "checker", "noise", "grid", "wood")


@dataclass(frozen=True)
class Material:
    """A surface material.

    name: label (e.g. ``"wall"``, ``"wood"``); color: base RGB, 3 ints in 0..255;
    pattern: one of :data:`PATTERNS`; pattern_color: second RGB of the pattern;
    pattern_scale: pattern period [m]; kind: semantic class (``floor``, ``wall``,
    ``ceiling``, ``furniture``, ``door``, ``clutter``, ``other``).
    """

    name: str
    color: tuple[int, int, int] = (180, 180, 180)
    pattern: str = "solid"
    pattern_color: tuple[int, int, int] = (120, 120, 120)
    pattern_scale: float = 0.5
    kind: str = "other"

    def __post_init__(self) -> None:
        if self.pattern not in PATTERNS:
            raise ValueError(f"Material.pattern: must be one of {PATTERNS}, got {self.pattern!r}")
        for fname in ("color", "pattern_color"):
            c = getattr(self, fname)
            if len(c) != 3 or any((not 0 <= int(x) <= 255) for x in c):
                raise ValueError(f"Material.{fname}: must be 3 ints in 0..255, got {c!r}")
            object.__setattr__(self, fname, tuple(int(x) for x in c))
        if not self.pattern_scale > 0:
            raise ValueError(f"Material.pattern_scale: must be > 0, got {self.pattern_scale}")
        object.__setattr__(self, "pattern_scale", float(self.pattern_scale))


@dataclass(frozen=True)
class Level:
    """A storey of a scene (or one scene of a compound stack).

    name: label; floor_z: floor height [m] in the world frame; z_min, z_max:
    vertical extent [m] of everything belonging to the level (rays and maps of
    this level never look outside it); bounds: (xmin, ymin, xmax, ymax) [m].
    """

    name: str
    floor_z: float
    z_min: float
    z_max: float
    bounds: tuple[float, float, float, float]

    def __post_init__(self) -> None:
        if not self.z_min <= self.floor_z <= self.z_max:
            raise ValueError(f"Level.floor_z: {self.floor_z} not within [z_min, z_max] = "
                             f"[{self.z_min}, {self.z_max}] of level {self.name!r}")
        object.__setattr__(self, "bounds", tuple(float(b) for b in self.bounds))
        for k in ("floor_z", "z_min", "z_max"):
            object.__setattr__(self, k, float(getattr(self, k)))


@dataclass
class Scene:
    """Triangle-mesh scene.

    vertices: (V, 3) float32 [m], world frame, z up.
    faces: (F, 3) int32 vertex indices, counter-clockwise seen from outside.
    face_material: (F,) int32 index into ``materials``.
    face_colors: (F, 3) uint8 RGB (the material colour, possibly varied per object).
    face_level: (F,) int16 index into ``levels``.
    materials: list of :class:`Material`; levels: list of :class:`Level`.
    metadata: JSON-able dict (generator spec, source file, ...).
    """

    vertices: np.ndarray
    faces: np.ndarray
    face_material: np.ndarray
    face_colors: np.ndarray
    face_level: np.ndarray
    materials: list[Material]
    levels: list[Level]
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float32)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.int32)
        f = self.faces.shape[0]
        self.face_material = np.ascontiguousarray(self.face_material, dtype=np.int32).reshape(f)
        self.face_colors = np.ascontiguousarray(self.face_colors, dtype=np.uint8).reshape(f, 3)
        self.face_level = np.ascontiguousarray(self.face_level, dtype=np.int16).reshape(f)
        self.validate()

    # ------------------------------------------------------------------ checks
    def validate(self, source: str = "<scene>") -> None:
        """Raise :class:`SceneError` if arrays are inconsistent or non-finite."""
        v, fc = self.vertices, self.faces
        if v.ndim != 2 or v.shape[1] != 3:
            raise SceneError(source, f"vertices must be (V, 3), got {v.shape}")
        if fc.ndim != 2 or fc.shape[1] != 3:
            raise SceneError(source, f"faces must be (F, 3), got {fc.shape}")
        if fc.shape[0] == 0 or v.shape[0] == 0:
            raise SceneError(source, "scene is empty (no triangles)")
        if not np.isfinite(v).all():
            bad = int((~np.isfinite(v)).any(axis=1).sum())
            raise SceneError(source, f"{bad} vertices are NaN or infinite")
        if fc.min() < 0 or fc.max() >= v.shape[0]:
            raise SceneError(source, f"face indices out of range [0, {v.shape[0]})")
        if len(self.materials) == 0:
            raise SceneError(source, "scene has no materials")
        if self.face_material.min() < 0 or self.face_material.max() >= len(self.materials):
            raise SceneError(source, "face_material index out of range")
        if len(self.levels) == 0:
            raise SceneError(source, "scene has no levels")
        if self.face_level.min() < 0 or self.face_level.max() >= len(self.levels):
            raise SceneError(source, "face_level index out of range")

    # -------------------------------------------------------------- properties
    @property
    def num_triangles(self) -> int:
        """Number of triangles F."""
        return int(self.faces.shape[0])

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) float32 [[xmin, ymin, zmin], [xmax, ymax, zmax]] [m]."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    def level_index(self, level: int | str) -> int:
        """Index of a level given by index or name.

        Raises :class:`~navol.errors.NotFoundError` (a ``KeyError``) naming the scene and the choices.
        """
        names = [lv.name for lv in self.levels]
        label = self.metadata.get("name", "scene") if isinstance(self.metadata, dict) else "scene"
        if isinstance(level, (int, np.integer)):
            if not 0 <= int(level) < len(self.levels):
                raise NotFoundError(f"{label}: level {level} out of range: the scene has {len(self.levels)} "
                                    f"levels (0..{len(self.levels) - 1}: {names})")
            return int(level)
        for i, lv in enumerate(self.levels):
            if lv.name == level:
                return i
        raise NotFoundError(f"{label}: no level {level!r}; levels are {names} (or an index 0..{len(names) - 1})")

    def triangles(self) -> np.ndarray:
        """(F, 3, 3) float32 triangle corner coordinates [m]."""
        return self.vertices[self.faces]

    def face_normals(self) -> np.ndarray:
        """(F, 3) float32 unit normals from the winding (zero for degenerate faces)."""
        t = self.triangles().astype(np.float64)
        n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        norm = np.linalg.norm(n, axis=1, keepdims=True)
        return np.divide(n, norm, out=np.zeros_like(n), where=norm > 0).astype(np.float32)

    def to_trimesh(self):
        """A ``trimesh.Trimesh`` view (no processing) with face colours."""
        import trimesh

        rgba = np.concatenate([self.face_colors, np.full((self.num_triangles, 1), 255, np.uint8)], 1)
        return trimesh.Trimesh(self.vertices, self.faces, face_colors=rgba, process=False)

    def with_appearance(self, face_colors: np.ndarray, materials: list[Material] | None = None) -> "Scene":
        """Copy with new colours/materials and the same geometry."""
        return dataclasses.replace(self, face_colors=np.asarray(face_colors, np.uint8).copy(),
                                   materials=list(materials if materials is not None else self.materials),
                                   metadata=dict(self.metadata))

    # -------------------------------------------------------------------- hash
    def _header(self) -> dict[str, Any]:
        return {
            "format_version": SCENE_FORMAT_VERSION,
            "materials": [dataclasses.asdict(m) for m in self.materials],
            "levels": [dataclasses.asdict(lv) for lv in self.levels],
            "metadata": self.metadata,
        }

    def geometry_hash(self) -> str:
        """SHA-256 of the geometry alone (vertices, faces, levels): unchanged by re-texturing."""
        h = hashlib.sha256()
        for a in (self.vertices.astype("<f4"), self.faces.astype("<i4"), self.face_level.astype("<i2")):
            h.update(str(a.shape).encode())
            h.update(np.ascontiguousarray(a).tobytes())
        h.update(json.dumps([dataclasses.asdict(lv) for lv in self.levels], sort_keys=True).encode())
        return h.hexdigest()

    def content_hash(self) -> str:
        """SHA-256 over arrays (little-endian) and canonical JSON of materials/levels/metadata.

        Stable across runs and machines: it depends only on the bytes of the
        arrays in a fixed dtype and byte order and on sorted-key JSON.
        """
        h = hashlib.sha256()
        arrays = (self.vertices.astype("<f4"), self.faces.astype("<i4"), self.face_material.astype("<i4"),
                  self.face_colors.astype("u1"), self.face_level.astype("<i2"))
        for a in arrays:
            h.update(str(a.shape).encode())
            h.update(np.ascontiguousarray(a).tobytes())
        h.update(json.dumps(self._header(), sort_keys=True, separators=(",", ":")).encode())
        return h.hexdigest()

    # --------------------------------------------------------------------- I/O
    def save(self, path: str | os.PathLike) -> Path:
        """Write the scene as ``.npz`` (atomically: temp file + rename). Returns the path."""
        path = Path(path)
        if path.suffix != ".npz":
            raise SceneError(str(path), "scene files must end in .npz")
        header = json.dumps(self._header(), sort_keys=True).encode()
        buf = io.BytesIO()
        np.savez_compressed(buf, vertices=self.vertices, faces=self.faces, face_material=self.face_material,
                            face_colors=self.face_colors, face_level=self.face_level,
                            header=np.frombuffer(header, dtype=np.uint8))
        write_atomic(path, buf.getvalue())
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Scene":
        """Read a scene written by :meth:`save`; errors name the file and the problem."""
        path = Path(path)
        if not path.exists():
            raise SceneError(str(path), "file does not exist")
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except (zipfile.BadZipFile, ValueError, OSError, EOFError) as e:
            raise SceneError(str(path), f"not a NavOL scene file ({type(e).__name__}: {e})") from None
        required = ("vertices", "faces", "face_material", "face_colors", "face_level", "header")
        missing = [k for k in required if k not in arrays]
        if missing:
            raise SceneError(str(path), f"not a NavOL scene file: missing arrays {missing}")
        try:
            header = json.loads(arrays["header"].tobytes().decode())
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise SceneError(str(path), f"corrupt header: {e}") from None
        if header.get("format_version") != SCENE_FORMAT_VERSION:
            raise SceneError(str(path), f"unsupported scene format version {header.get('format_version')}")
        mats = [Material(**{**m, "color": tuple(m["color"]), "pattern_color": tuple(m["pattern_color"])})
                for m in header["materials"]]
        levels = [Level(**{**lv, "bounds": tuple(lv["bounds"])}) for lv in header["levels"]]
        try:
            return cls(arrays["vertices"], arrays["faces"], arrays["face_material"], arrays["face_colors"],
                       arrays["face_level"], mats, levels, header.get("metadata", {}))
        except SceneError as e:
            raise SceneError(str(path), e.problem) from None

    def summary(self) -> dict[str, Any]:
        """JSON-able summary: triangles, bounds, levels, materials, hash."""
        b = self.bounds
        return {
            "triangles": self.num_triangles,
            "vertices": int(self.vertices.shape[0]),
            "bounds_min": [round(float(x), 4) for x in b[0]],
            "bounds_max": [round(float(x), 4) for x in b[1]],
            "levels": [{"name": lv.name, "floor_z": lv.floor_z, "z_range": [lv.z_min, lv.z_max],
                        "triangles": int((self.face_level == i).sum())} for i, lv in enumerate(self.levels)],
            "materials": {m.name: int((self.face_material == i).sum()) for i, m in enumerate(self.materials)},
            "hash": self.content_hash(),
            "metadata": self.metadata,
        }
