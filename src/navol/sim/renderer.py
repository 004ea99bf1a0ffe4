"""``Renderer``: batched ray-cast RGB-D cameras over a (compound) scene.

Two backends behind one interface (``RendererConfig.backend``):

* ``embree`` (CPU default): every camera's rays go to Embree in **one**
  :meth:`navol.scenes.raycaster.RayCaster.cast` call, which splits them over
  all cores.
* ``warp``: NVIDIA Warp ``wp.mesh_query_ray`` in a kernel (the way Isaac Lab's
  ray-caster camera works); the same kernel runs on ``cpu`` and ``cuda``.

Both backends return the hit parameter and triangle of each ray; shading is
shared (:mod:`navol.sim.shading`), so both produce the same images.

Levels: each camera renders one level of the scene. Rays are clipped to that
level's ``[z_min, z_max]`` slab (the per-ray ``tfar`` is where the ray leaves
the slab), so geometry of other levels of a compound stack is never seen.

Outputs: ``rgb (N, H, W, 3) uint8`` and ``depth (N, H, W) float32`` z-depth [m]
(distance to the image plane, not ray length), ``0`` for misses and for hits
outside ``[min_depth, max_depth]``.
"""

from __future__ import annotations

import logging
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from navol.config import check, check_choice, check_range
from navol.errors import InputError
from navol.sim.camera import Intrinsics, world_rays
from navol.sim.shading import Lighting, Shader

__all__ = ["RendererConfig", "Renderer", "RenderCast"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class RendererConfig:
    """How images are rendered."""

    backend: str = "embree"  # ray caster: 'embree' (CPU, default) or 'warp' (CPU or CUDA)
    device: str = "cpu"  # warp device: 'cpu', 'cuda' or 'cuda:N' (ignored by embree)
    num_threads: int = 0  # worker threads for casting and shading (0 = all cores)
    chunk_rays: int = 65536  # rays per work item (small chunks stay in cache)
    pipeline: bool = True  # embree: each worker casts and shades its own camera chunk (one batched cast per
                           # chunk, cache-friendly); off: one cast call for all rays, then chunked shading
    min_depth: float = 0.0  # z-depth below this [m] is reported as 0 (invalid)
    max_depth: float = 10.0  # z-depth above this [m] is reported as 0 (invalid)
    max_range: float = 50.0  # rays stop at this z-depth [m] (RGB sees up to here; >= max_depth)
    background: tuple[int, int, int] = (0, 0, 0)  # RGB of pixels whose ray hits nothing

    def __post_init__(self) -> None:
        check_choice(self, "backend", ("embree", "warp"))
        check(self.device == "cpu" or self.device.startswith("cuda"), "RendererConfig", "device",
              f"must be 'cpu', 'cuda' or 'cuda:N', got {self.device!r}")
        check_range(self, "num_threads", 0, 256)
        check_range(self, "chunk_rays", 256)
        check_range(self, "min_depth", 0.0)
        check_range(self, "max_depth", self.min_depth, lo_open=True)
        check_range(self, "max_range", self.max_depth)
        check(len(self.background) == 3 and all(0 <= int(c) <= 255 for c in self.background),
              "RendererConfig", "background", f"must be 3 ints in 0..255, got {self.background!r}")


@dataclass
class RenderCast:
    """Raw result of casting N cameras' rays.

    origins: (N, 3) float32 [m] world; dirs: (N, H*W, 3) float32 world, scaled so the
    ray parameter is z-depth; t: (N, H*W) float32 z-depth [m] of the hit, ``inf`` for a
    miss; face: (N, H*W) int32 scene triangle index, -1 for a miss.
    """

    origins: np.ndarray
    dirs: np.ndarray
    t: np.ndarray
    face: np.ndarray


class Renderer:
    """Renders RGB-D images of many cameras of one scene in one batched call.

    scene: the :class:`~navol.scenes.Scene` (compound scenes: one level per stacked scene);
    cfg: :class:`RendererConfig`; caster: an existing Embree ``RayCaster`` of the scene to
    share (optional, embree backend only).
    """

    def __init__(self, scene, cfg: RendererConfig | None = None, caster=None):
        self.scene = scene
        self.cfg = cfg or RendererConfig()
        self.shader = Shader(scene, self.cfg.background)
        self._slabs = np.array([[lv.z_min, lv.z_max] for lv in scene.levels], np.float32)
        self._caster = caster
        self._warp = None
        self.num_threads = max(1, int(self.cfg.num_threads or os.cpu_count() or 1))
        self._pool = ThreadPoolExecutor(self.num_threads) if self.num_threads > 1 else None
        if self.cfg.backend == "embree" and self._caster is None:
            from navol.scenes.raycaster import RayCaster

            # pipelined: the renderer's workers parallelise, so the caster runs in the caller
            threads = 1 if self.cfg.pipeline else (self.cfg.num_threads or None)
            self._caster = RayCaster.from_scene(scene, threads)
        elif self.cfg.backend == "warp":
            from navol.sim.warp_caster import WarpCaster

            self._warp = WarpCaster(scene.vertices, scene.faces, self.cfg.device)

    # ---------------------------------------------------------------- casting
    def _check(self, cam_poses: np.ndarray, level_ids) -> tuple[np.ndarray, np.ndarray]:
        cam_poses = np.asarray(cam_poses)
        if cam_poses.ndim != 3 or cam_poses.shape[1:] != (4, 4):
            raise InputError(f"Renderer: cam_poses must be (N, 4, 4), got {cam_poses.shape}")
        n = cam_poses.shape[0]
        lv = np.broadcast_to(np.asarray(level_ids, dtype=np.int64), (n,))
        if n and (lv.min() < 0 or lv.max() >= len(self._slabs)):
            raise InputError(f"Renderer: level_ids must be in [0, {len(self._slabs)}), got "
                             f"[{lv.min()}, {lv.max()}]")
        return cam_poses, lv

    def ray_limits(self, origins: np.ndarray, dirs: np.ndarray, level_ids: np.ndarray) -> np.ndarray:
        """(N, R) float32 per-ray ``tfar``: where each ray leaves its level's z slab, capped at
        ``max_range``. Origins (N, 3), dirs (N, R, 3), level_ids (N,)."""
        slab = self._slabs[level_ids]  # (N, 2)
        dz = dirs[..., 2]
        oz = origins[:, 2:3]
        with np.errstate(divide="ignore", invalid="ignore"):
            zb = np.where(dz > 0, slab[:, 1:2], slab[:, 0:1])
            tf = (zb - oz) / dz
        tf = np.where(np.abs(dz) > 1e-12, tf, np.float32(np.inf))
        # A camera outside its slab sees nothing (tfar ~ 0 instead of negative).
        return np.clip(tf, np.float32(1e-6), np.float32(self.cfg.max_range)).astype(np.float32, copy=False)

    def cast(self, cam_poses: np.ndarray, intrinsics: Intrinsics, level_ids) -> RenderCast:
        """Cast every pixel ray of N cameras (see :class:`RenderCast`).

        cam_poses: (N, 4, 4) optical-to-world transforms [m]; intrinsics: shared by all
        cameras; level_ids: (N,) int level each camera renders (scalar broadcasts).
        """
        cam_poses, lv = self._check(cam_poses, level_ids)
        origins, dirs = world_rays(cam_poses, intrinsics)
        tfar = self.ray_limits(origins, dirs, lv)
        n, r = dirs.shape[:2]
        if self._warp is not None:
            t, face = self._warp.cast(origins, dirs, tfar)
        else:
            t = np.empty((n, r), np.float32)
            face = np.empty((n, r), np.int32)

            def work(ab):
                a, b = ab
                hits = self._caster.cast(np.repeat(origins[a:b], r, axis=0), dirs[a:b].reshape(-1, 3),
                                         tfar[a:b].reshape(-1))
                t[a:b], face[a:b] = hits.t.reshape(b - a, r), hits.face.reshape(b - a, r)

            # pipelined mode: the caster is single-threaded, so the chunks run on our workers
            self._map(work, self._chunks(n, r) if self.cfg.pipeline else [(0, n)])
        return RenderCast(origins, dirs, t, face)

    # -------------------------------------------------------------- rendering
    def render(self, cam_poses: np.ndarray, intrinsics: Intrinsics, level_ids,
               lighting: Lighting | None = None, tint: np.ndarray | None = None,
               ) -> tuple[np.ndarray, np.ndarray]:
        """Render N cameras.

        cam_poses: (N, 4, 4) optical-to-world [m]; intrinsics: :class:`Intrinsics` (H x W);
        level_ids: (N,) int; lighting: per-camera :class:`Lighting` (default light if None);
        tint: optional (N, M, 3) float32 per-material RGB gain (appearance palette), M =
        number of scene materials.
        Returns rgb (N, H, W, 3) uint8 and depth (N, H, W) float32 z-depth [m], 0 = invalid.
        """
        cam_poses, lv = self._check(cam_poses, level_ids)
        n = cam_poses.shape[0]
        h, w = intrinsics.height, intrinsics.width
        lighting = lighting if lighting is not None else Lighting.default(n)
        if lighting.num != n:
            raise InputError(f"Renderer.render: lighting is for {lighting.num} cameras, not {n}")
        if tint is not None:
            tint = np.asarray(tint, np.float32)
            want = (n, len(self.scene.materials), 3)
            if tint.shape != want:
                raise InputError(f"Renderer.render: tint must be {want}, got {tint.shape}")
        if self.cfg.pipeline and self._warp is None:
            rgb, depth = self._render_pipelined(cam_poses, intrinsics, lv, lighting, tint)
        else:
            rc = self.cast(cam_poses, intrinsics, lv)
            rgb = self._shade(rc, lighting, tint)
            depth = self._valid_depth(rc.t)
        return rgb.reshape(n, h, w, 3), depth.reshape(n, h, w)

    def _valid_depth(self, t: np.ndarray) -> np.ndarray:
        valid = (t >= self.cfg.min_depth) & (t <= self.cfg.max_depth)
        return np.where(valid, t, np.float32(0.0))

    def _render_pipelined(self, cam_poses, intrinsics, lv, lighting, tint):
        """Each worker generates, casts (one batched Embree call per chunk) and shades a chunk."""
        n, r = cam_poses.shape[0], intrinsics.width * intrinsics.height
        rgb = np.empty((n, r, 3), np.uint8)
        depth = np.empty((n, r), np.float32)

        def work(ab):
            a, b = ab
            o, d = world_rays(cam_poses[a:b], intrinsics)
            tf = self.ray_limits(o, d, lv[a:b])
            hits = self._caster.cast(np.repeat(o, r, axis=0), d.reshape(-1, 3), tf.reshape(-1))
            rc = RenderCast(o, d, hits.t.reshape(b - a, r), hits.face.reshape(b - a, r))
            rgb[a:b] = self.shader.shade(rc.origins, rc.dirs, rc.t, rc.face, lighting.take(np.arange(a, b)),
                                         None if tint is None else tint[a:b])
            depth[a:b] = self._valid_depth(rc.t)

        self._map(work, self._chunks(n, r))
        return rgb, depth

    def _chunks(self, n: int, r: int) -> list[tuple[int, int]]:
        """Camera ranges of about ``chunk_rays`` rays each, and at least one per worker thread
        (16 cameras of 64 x 64 fit one 64 k-ray chunk: without the split one core renders them)."""
        per = max(1, min(self.cfg.chunk_rays // max(r, 1), -(-n // self.num_threads)))
        return [(a, min(a + per, n)) for a in range(0, n, per)]

    def _map(self, fn, items):
        if self._pool is None or len(items) < 2:
            return [fn(it) for it in items]
        return list(self._pool.map(fn, items))

    def _shade(self, rc: RenderCast, lighting: Lighting, tint: np.ndarray | None) -> np.ndarray:
        """(N, R, 3) uint8 colours, shaded camera chunk by camera chunk on the worker threads."""
        n, r = rc.face.shape
        out = np.empty((n, r, 3), np.uint8)

        def work(ab):
            a, b = ab
            out[a:b] = self.shader.shade(rc.origins[a:b], rc.dirs[a:b], rc.t[a:b], rc.face[a:b],
                                         lighting.take(np.arange(a, b)),
                                         None if tint is None else tint[a:b])

        self._map(work, self._chunks(n, r))
        return out

    def close(self) -> None:
        """Release the worker threads."""
        if self._caster is not None:
            self._caster.close()
        if self._pool is not None:
            self._pool.shutdown(wait=False)
            self._pool = None
