"""``RayCaster``: Embree (embreex) ray casting over a scene's triangles.

All rays of a call are split into ``num_threads`` contiguous chunks that run
concurrently (embreex releases the GIL), which is how the measured ~13 Mray/s
on two cores is reached. The wrapper avoids trimesh's ray helpers, which are
several times slower in hot paths (one wrapper call per query).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

__all__ = ["RayCaster", "RayHits"]


@dataclass
class RayHits:
    """Result of a cast of R rays.

    t: (R,) float32 hit distance along the (unit or not) direction, ``inf`` for a miss;
    face: (R,) int32 hit triangle index, -1 for a miss;
    normal: (R, 3) float32 geometric normal (not normalised, winding-oriented) or None.
    """

    t: np.ndarray
    face: np.ndarray
    normal: np.ndarray | None = None

    @property
    def hit(self) -> np.ndarray:
        """(R,) bool, True where the ray hit a triangle."""
        return self.face >= 0


class RayCaster:
    """Casts batches of rays against fixed triangles.

    vertices: (V, 3) float [m]; faces: (F, 3) int; num_threads: worker threads
    (default: all cores). Distances are in units of the direction vectors'
    length (use unit directions for metres).
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, num_threads: int | None = None):
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        tris = np.ascontiguousarray(np.asarray(vertices, np.float32)[np.asarray(faces)], dtype=np.float32)
        if tris.shape[0] == 0:
            raise ValueError("RayCaster: no triangles")
        self._scene = rtcore_scene.EmbreeScene()
        self._mesh = TriangleMesh(self._scene, tris)
        self.num_faces = int(tris.shape[0])
        self.num_threads = max(1, int(num_threads or os.cpu_count() or 1))
        self._pool = ThreadPoolExecutor(self.num_threads) if self.num_threads > 1 else None

    @classmethod
    def from_scene(cls, scene, num_threads: int | None = None) -> "RayCaster":
        """Build over all triangles of a :class:`~navol.scenes.Scene` (face ids match the scene's)."""
        return cls(scene.vertices, scene.faces, num_threads)

    def _run(self, o: np.ndarray, d: np.ndarray, tfar: np.ndarray, normals: bool):
        out = self._scene.run(o, d, tfar, output=1)
        return out["tfar"], out["primID"], (out["Ng"] if normals else None)

    def cast(self, origins: np.ndarray, directions: np.ndarray, tfar: np.ndarray | float = np.inf,
             normals: bool = False, min_chunk: int = 4096) -> RayHits:
        """Cast R rays.

        origins, directions: (R, 3) float32 world frame; tfar: (R,) or scalar maximum
        distance (rays never report hits beyond it). Returns :class:`RayHits`.
        """
        o = np.ascontiguousarray(origins, dtype=np.float32).reshape(-1, 3)
        d = np.ascontiguousarray(directions, dtype=np.float32).reshape(-1, 3)
        r = o.shape[0]
        if d.shape[0] != r:
            raise ValueError(f"RayCaster.cast: {r} origins but {d.shape[0]} directions")
        far = np.ascontiguousarray(np.broadcast_to(np.asarray(tfar, np.float32), (r,)), dtype=np.float32)
        far = np.minimum(far, np.float32(3e38)).copy()
        if r == 0:
            return RayHits(np.zeros(0, np.float32), np.zeros(0, np.int32),
                           np.zeros((0, 3), np.float32) if normals else None)
        if self._pool is None or r < 2 * min_chunk:
            t, f, n = self._run(o, d, far, normals)
        else:
            bounds = np.linspace(0, r, self.num_threads + 1).astype(int)
            parts = list(self._pool.map(lambda i: self._run(o[bounds[i]:bounds[i + 1]], d[bounds[i]:bounds[i + 1]],
                                                            far[bounds[i]:bounds[i + 1]], normals),
                                        range(self.num_threads)))
            t = np.concatenate([p[0] for p in parts])
            f = np.concatenate([p[1] for p in parts])
            n = np.concatenate([p[2] for p in parts]) if normals else None
        f = f.astype(np.int32, copy=False)
        t = np.where(f >= 0, t, np.float32(np.inf)).astype(np.float32, copy=False)
        return RayHits(t, f, n)

    def inside_solid(self, points: np.ndarray) -> np.ndarray:
        """(M, 3) world points [m] -> (M,) bool: the point may lie inside a closed solid.

        One of 4 horizontal rays (+-x, +-y) first meets a back face (its normal along the
        ray): a point in a wall or cabinet, or on its side. A point in an open room (under
        a one-sided ceiling, whatever its winding) meets walls from the front, or nothing.
        """
        p = np.asarray(points, np.float32).reshape(-1, 3)
        m = len(p)
        if m == 0:
            return np.zeros(0, bool)
        d = np.tile(np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]], np.float32), (m, 1))
        hits = self.cast(np.repeat(p, 4, axis=0), d, normals=True)
        back = hits.hit & ((hits.normal.astype(np.float64) * d).sum(axis=1) > 0)
        return back.reshape(m, 4).any(axis=1)

    def close(self) -> None:
        """Stop the worker threads."""
        if self._pool is not None:
            self._pool.shutdown(wait=False)
            self._pool = None

    def __del__(self):  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass
