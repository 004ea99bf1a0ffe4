"""``MeshBuilder``: accumulate boxes, cylinders and raw meshes into a ``Scene``.

Used by the procedural generator, importers and tests to make scenes from
parts. Coordinates are world metres, z up; faces are wound counter-clockwise
seen from outside so normals point out.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from navol.scenes.scene import Level, Material, Scene

__all__ = ["MeshBuilder", "box_mesh", "cylinder_mesh"]

_BOX_FACES = np.array([
    [0, 2, 1], [0, 3, 2],  # bottom (z-)
    [4, 5, 6], [4, 6, 7],  # top (z+)
    [0, 1, 5], [0, 5, 4],  # y-
    [2, 3, 7], [2, 7, 6],  # y+
    [1, 2, 6], [1, 6, 5],  # x+
    [3, 0, 4], [3, 4, 7],  # x-
], dtype=np.int32)


def box_mesh(lo: Sequence[float], hi: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box from corner ``lo`` to ``hi`` [m] -> (8, 3) vertices, (12, 3) faces."""
    x0, y0, z0 = (float(v) for v in lo)
    x1, y1, z1 = (float(v) for v in hi)
    if not (x1 > x0 and y1 > y0 and z1 > z0):
        raise ValueError(f"box_mesh: hi {tuple(hi)} must exceed lo {tuple(lo)} on every axis")
    v = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                  [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], dtype=np.float64)
    return v, _BOX_FACES.copy()


def cylinder_mesh(center_xy: Sequence[float], radius: float, z0: float, z1: float,
                  segments: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Closed vertical cylinder (prism with ``segments`` sides) -> vertices, faces."""
    cx, cy = float(center_xy[0]), float(center_xy[1])
    a = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    ring = np.stack([cx + radius * np.cos(a), cy + radius * np.sin(a)], 1)
    bottom = np.concatenate([ring, np.full((segments, 1), z0)], 1)
    top = np.concatenate([ring, np.full((segments, 1), z1)], 1)
    v = np.concatenate([bottom, top, [[cx, cy, z0], [cx, cy, z1]]])
    cb, ct = 2 * segments, 2 * segments + 1
    faces = []
    for i in range(segments):
        j = (i + 1) % segments
        faces += [[i, j, segments + j], [i, segments + j, segments + i]]
        faces += [[cb, j, i], [ct, segments + i, segments + j]]
    return v, np.asarray(faces, dtype=np.int32)


class MeshBuilder:
    """Collects geometry with a material, colour and level per face, then builds a Scene."""

    def __init__(self) -> None:
        self._verts: list[np.ndarray] = []
        self._faces: list[np.ndarray] = []
        self._mat: list[np.ndarray] = []
        self._col: list[np.ndarray] = []
        self._lvl: list[np.ndarray] = []
        self._nv = 0
        self.materials: list[Material] = []
        self._mat_index: dict[str, int] = {}

    def material(self, mat: Material) -> int:
        """Register ``mat`` (by name; re-registering the same name returns its index)."""
        if mat.name in self._mat_index:
            return self._mat_index[mat.name]
        self._mat_index[mat.name] = len(self.materials)
        self.materials.append(mat)
        return self._mat_index[mat.name]

    def add_mesh(self, vertices: np.ndarray, faces: np.ndarray, material: Material | int,
                 color: Sequence[int] | None = None, level: int = 0) -> None:
        """Append a mesh; ``color`` defaults to the material colour."""
        mid = material if isinstance(material, int) else self.material(material)
        col = self.materials[mid].color if color is None else tuple(int(c) for c in color)
        vertices = np.asarray(vertices, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
        nf = faces.shape[0]
        self._verts.append(vertices)
        self._faces.append(faces + self._nv)
        self._mat.append(np.full(nf, mid, np.int32))
        self._col.append(np.tile(np.asarray(col, np.uint8), (nf, 1)))
        self._lvl.append(np.full(nf, level, np.int16))
        self._nv += vertices.shape[0]

    def add_box(self, lo: Sequence[float], hi: Sequence[float], material: Material | int,
                color: Sequence[int] | None = None, level: int = 0) -> None:
        """Append an axis-aligned box from ``lo`` to ``hi`` [m]."""
        v, f = box_mesh(lo, hi)
        self.add_mesh(v, f, material, color, level)

    def add_cylinder(self, center_xy: Sequence[float], radius: float, z0: float, z1: float,
                     material: Material | int, color: Sequence[int] | None = None, level: int = 0,
                     segments: int = 12) -> None:
        """Append a vertical cylinder."""
        v, f = cylinder_mesh(center_xy, radius, z0, z1, segments)
        self.add_mesh(v, f, material, color, level)

    @property
    def num_faces(self) -> int:
        """Faces added so far."""
        return int(sum(f.shape[0] for f in self._faces))

    def build(self, levels: list[Level] | None = None, metadata: dict[str, Any] | None = None) -> Scene:
        """Make the Scene; with ``levels=None`` one level ``"0"`` at floor z = 0 spans the mesh."""
        v = np.concatenate(self._verts) if self._verts else np.zeros((0, 3))
        f = np.concatenate(self._faces) if self._faces else np.zeros((0, 3), np.int64)
        if levels is None:
            lo, hi = (v.min(0), v.max(0)) if len(v) else (np.zeros(3), np.zeros(3))
            levels = [Level("0", 0.0, min(float(lo[2]), 0.0), max(float(hi[2]), 0.0),
                            (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])))]
        return Scene(v.astype(np.float32), f.astype(np.int32),
                     np.concatenate(self._mat) if self._mat else np.zeros(0, np.int32),
                     np.concatenate(self._col) if self._col else np.zeros((0, 3), np.uint8),
                     np.concatenate(self._lvl) if self._lvl else np.zeros(0, np.int16),
                     list(self.materials), levels, dict(metadata or {}))
