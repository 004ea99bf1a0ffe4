"""``WarpCaster``: ray casting with NVIDIA Warp's ``wp.mesh_query_ray`` (CPU or CUDA).

The same kernel runs on ``cpu`` (one thread here) and ``cuda``; it is the GPU path
of :class:`navol.sim.renderer.Renderer`. Warp is imported lazily (optional extra
``navol[warp]``); kernels are compiled once and cached by Warp on disk.
"""

from __future__ import annotations

import logging

import numpy as np

__all__ = ["WarpCaster"]

logger = logging.getLogger(__name__)

_KERNEL = None


def _kernel():
    """Build (once) the ray-cast kernel: one thread per (camera, pixel) ray."""
    global _KERNEL
    if _KERNEL is not None:
        return _KERNEL
    import warp as wp

    @wp.kernel
    def cast_rays(mesh: wp.uint64, origins: wp.array(dtype=wp.vec3), dirs: wp.array2d(dtype=wp.vec3),
                  tfar: wp.array2d(dtype=wp.float32), t_out: wp.array2d(dtype=wp.float32),
                  f_out: wp.array2d(dtype=wp.int32)):
        c, i = wp.tid()
        q = wp.mesh_query_ray(mesh, origins[c], dirs[c, i], tfar[c, i])
        if q.result:
            t_out[c, i] = q.t
            f_out[c, i] = q.face
        else:
            t_out[c, i] = wp.inf
            f_out[c, i] = -1

    _KERNEL = cast_rays
    return _KERNEL


class WarpCaster:
    """Warp BVH over a triangle mesh.

    vertices: (V, 3) float [m]; faces: (F, 3) int; device: ``cpu`` / ``cuda`` / ``cuda:N``.
    Face indices reported by :meth:`cast` are the rows of ``faces``.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, device: str = "cpu"):
        import warp as wp

        wp.config.quiet = True
        wp.init()
        self.wp = wp
        self.device = device
        self._points = wp.array(np.asarray(vertices, np.float32), dtype=wp.vec3, device=device)
        self._indices = wp.array(np.asarray(faces, np.int32).reshape(-1), dtype=wp.int32, device=device)
        self.mesh = wp.Mesh(points=self._points, indices=self._indices)
        self.kernel = _kernel()

    def cast(self, origins: np.ndarray, dirs: np.ndarray, tfar: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cast N cameras' rays: origins (N, 3), dirs (N, R, 3), tfar (N, R) float32.

        Returns t (N, R) float32 (``inf`` = miss) and face (N, R) int32 (-1 = miss).
        """
        wp = self.wp
        n, r = dirs.shape[:2]
        dev = self.device
        o = wp.array(np.ascontiguousarray(origins, np.float32), dtype=wp.vec3, device=dev)
        d = wp.array(np.ascontiguousarray(dirs, np.float32), dtype=wp.vec3, device=dev)
        tf = wp.array(np.ascontiguousarray(tfar, np.float32), dtype=wp.float32, device=dev)
        t_out = wp.empty((n, r), dtype=wp.float32, device=dev)
        f_out = wp.empty((n, r), dtype=wp.int32, device=dev)
        wp.launch(self.kernel, dim=(n, r), inputs=[self.mesh.id, o, d, tf, t_out, f_out], device=dev)
        return t_out.numpy(), f_out.numpy()
