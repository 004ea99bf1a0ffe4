"""``WalkableMap``: the 2D walkable grid of one scene level, ray cast from its mesh.

The map is built in two stages so that agent size can be randomised per episode:

1. **Surface layers** (expensive, once per scene level): downward rays from just
   above the level's ``z_max`` collect every surface of the column (multi-hit,
   within ``[z_min, z_max]``); the floor of a cell is the highest horizontal,
   upward-facing surface near the level's floor height; the **overhead
   clearance** is the free height from that floor to the next surface above it.
   Surfaces above the floor band do not use up the ``max_layers`` hits (only the
   lowest is kept), so ceilings, roofs and fixtures never hide the floor. A floor
   under an upward-facing surface (or under a down-facing one at least
   ``solid_check_height`` above it, which may coincide with a wall's top) is
   inside a solid, with no overhead, unless four horizontal rays from it meet no
   back face: so open-bottom walls block and a one-sided ceiling does not.
   Thin walls (open steep surfaces, which the rays pass beside) lower the
   overhead of the cells they cross (``thin_walls``, :mod:`navol.nav.thin_walls`).
   Cells with a step to a neighbour larger than ``max_step_height`` are ledges.
   Only faces of this level are ray cast, and rays never leave the level's z
   range, so other levels of a compound scene are never hit. Open and
   non-watertight meshes work (a missing ceiling means infinite overhead).
2. **Agent view** (cheap, per (radius, height)): walkable = floor & overhead ≥
   height; clearance = Euclidean distance transform to the nearest non-walkable
   cell (metres); free = clearance > radius; islands = 8-connected components of
   free. The walkable mask and clearance are cached per height bin.

Grid convention: arrays are indexed ``[row i (y), col j (x)]``; cell ``(i, j)``
has its centre at world ``(origin[0] + j * res, origin[1] + i * res)``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from navol.config import check_range
from navol.errors import PlanningError, SceneError
from navol.nav.grid_lookup import bilinear, nearest_cell

__all__ = ["WalkableMapConfig", "WalkableMap", "SurfaceLayers", "EIGHT_CONNECTED", "scene_label"]

logger = logging.getLogger(__name__)

#: Structuring element of 8-connectivity (islands, descent moves).
EIGHT_CONNECTED = np.ones((3, 3), dtype=bool)


@dataclass(frozen=True)
class WalkableMapConfig:
    """How the walkable grid is ray cast from a level's mesh."""

    resolution: float = 0.05  # grid cell size [m]
    max_step_height: float = 0.1  # largest floor height change between neighbour cells [m]
    max_slope_deg: float = 30.0  # steepest walkable floor (surface normal vs +z) [deg]
    max_floor_rise: float = 0.3  # surfaces higher than the level floor + this are obstacles, not floor [m]
    max_floor_drop: float = 0.3  # surfaces lower than the level floor - this are holes [m]
    margin: float = 0.1  # grid border added around the level bounds [m]
    max_layers: int = 8  # surfaces collected per column by the multi-hit downward cast
    skip_eps: float = 1e-3  # restart distance below a hit for the next layer [m]
    two_sided: bool = False  # ignore face winding (for meshes with unreliable normals)
    height_bin: float = 0.05  # agent heights are rounded up to this bin for caching [m]
    num_threads: int = 0  # ray-cast threads (0 = all cores)
    solid_check_height: float = 2.2  # a column under a down-facing surface at least this high above its floor
                                     # is tested for lying inside a solid (a ceiling coinciding with a wall top;
                                     # door lintels, at 2.0-2.1 m, are lower)
    thin_walls: bool = True  # open steep surfaces (scanned or one-sided walls, panels) block the cells they
                             # cross below their lowest point (navol.nav.thin_walls)
    max_cells: int = 4_000_000  # largest grid (cells) a level may need; a bigger level is refused with its size named

    def __post_init__(self) -> None:
        check_range(self, "resolution", 0.005, 1.0)
        check_range(self, "max_step_height", 0.0)
        check_range(self, "max_slope_deg", 0.0, 89.0)
        check_range(self, "max_floor_rise", 0.0)
        check_range(self, "max_floor_drop", 0.0)
        check_range(self, "margin", 0.0)
        check_range(self, "max_layers", 1, 64)
        check_range(self, "skip_eps", 1e-6, 0.1)
        check_range(self, "height_bin", 1e-3, 1.0)
        check_range(self, "num_threads", 0)
        check_range(self, "max_cells", 1)
        check_range(self, "solid_check_height", 0.0)


@dataclass
class SurfaceLayers:
    """Agent-independent result of the ray cast of one level (shared by all agent views).

    floor_ok: (H, W) bool, a walkable floor surface exists (slope ok, no ledge);
    floor_height: (H, W) float32 [m] world z of the floor (NaN where none);
    overhead: (H, W) float32 [m] free height above the floor (inf = open sky, 0 = inside a solid).
    """

    floor_ok: np.ndarray
    floor_height: np.ndarray
    overhead: np.ndarray
    cache: dict = dataclasses.field(default_factory=dict)


class WalkableMap:
    """Walkable grid of one level for one agent size. Build with :meth:`build`.

    Attributes: ``resolution`` [m/cell]; ``origin`` (2,) float64 world xy of the centre of
    cell [0, 0]; ``floor_z`` level floor height [m]; ``floor_height`` (H, W) float32 [m];
    ``overhead`` (H, W) float32 [m]; ``walkable`` (H, W) bool; ``clearance`` (H, W) float32
    [m] distance from the cell centre to the nearest non-walkable cell boundary;
    ``free`` (H, W) bool = walkable & clearance > agent_radius; ``islands`` (H, W) int32
    8-connected components of ``free`` (-1 elsewhere); ``agent_radius``, ``agent_height``
    [m]; ``name`` (scene/level label used in error messages); ``cfg``.
    """

    def __init__(self, layers: SurfaceLayers, origin: np.ndarray, floor_z: float,
                 agent_radius: float, agent_height: float, cfg: WalkableMapConfig, name: str):
        if not agent_radius >= 0 or not agent_height > 0:
            raise PlanningError(f"{name}: agent radius must be >= 0 and height > 0, "
                                f"got {agent_radius}, {agent_height}")
        self._layers = layers
        self.cfg = cfg
        self.resolution = float(cfg.resolution)
        self.origin = np.asarray(origin, dtype=np.float64).reshape(2)
        self.floor_z = float(floor_z)
        self.name = name
        self.agent_radius = float(agent_radius)
        self.agent_height = float(agent_height)
        self.walkable, self.clearance = self._walkable_and_clearance(agent_height)
        self.free = self.walkable & (self.clearance > self.agent_radius)
        from scipy import ndimage

        labels, n = ndimage.label(self.free, structure=EIGHT_CONNECTED)
        self.islands = (labels - 1).astype(np.int32)
        self.num_islands = int(n)
        self._island_sizes = np.bincount(labels.ravel(), minlength=n + 1)[1:]

    # ------------------------------------------------------------------ build
    @classmethod
    def build(cls, scene, level: int | str = 0, agent_radius: float = 0.2, agent_height: float = 1.0,
              cfg: WalkableMapConfig = WalkableMapConfig()) -> "WalkableMap":
        """Ray cast ``scene``'s ``level`` and return the map for one agent size.

        scene: :class:`navol.scenes.Scene`; level: index or name; agent_radius, agent_height [m].
        Raises :class:`SceneError` if the level has no geometry or no floor at all.
        """
        from navol.scenes.raycaster import RayCaster

        li = scene.level_index(level)
        lv = scene.levels[li]
        name = f"{scene_label(scene)}[level {lv.name}]"
        faces = scene.faces if len(scene.levels) == 1 else scene.faces[scene.face_level == li]
        if faces.shape[0] == 0:
            raise SceneError(name, "level has no triangles")
        res, m = cfg.resolution, cfg.margin
        xmin, ymin, xmax, ymax = lv.bounds
        w = int(math.ceil((xmax - xmin + 2 * m) / res))
        h = int(math.ceil((ymax - ymin + 2 * m) / res))
        if w * h > cfg.max_cells:
            raise SceneError(name, f"level bounds {xmax - xmin:.1f} x {ymax - ymin:.1f} m need a {w} x {h} grid "
                             f"({w * h:,} cells at {res} m) > max_cells {cfg.max_cells:,}; coarsen the grid "
                             "(--map.resolution), raise --map.max-cells, or check the scene's units (a mesh "
                             "in millimetres imports 1000x too large)")
        origin = np.array([xmin - m + res / 2, ymin - m + res / 2])
        caster = RayCaster(scene.vertices, faces, num_threads=cfg.num_threads or None)
        try:
            layers = _cast_layers(caster, origin, h, w, lv, cfg)
        finally:
            caster.close()
        if cfg.thin_walls:
            layers = _with_thin_walls(layers, scene.vertices, faces, origin, lv.floor_z, cfg)
        if not layers.floor_ok.any():
            raise SceneError(name, f"no walkable floor found near z = {lv.floor_z} m")
        return cls(layers, origin, lv.floor_z, agent_radius, agent_height, cfg, name)

    def with_agent(self, agent_radius: float, agent_height: float) -> "WalkableMap":
        """The map of the same level for another agent size (threshold + EDT, cached per height bin)."""
        return WalkableMap(self._layers, self.origin, self.floor_z, agent_radius, agent_height,
                           self.cfg, self.name)

    def _walkable_and_clearance(self, height: float) -> tuple[np.ndarray, np.ndarray]:
        hb = round(math.ceil(height / self.cfg.height_bin - 1e-9) * self.cfg.height_bin, 6)
        cache = self._layers.cache
        if hb not in cache:
            from scipy import ndimage

            walk = self._layers.floor_ok & (self._layers.overhead >= hb)
            walk[0, :] = walk[-1, :] = walk[:, 0] = walk[:, -1] = False
            edt = ndimage.distance_transform_edt(walk)
            clear = (np.maximum(edt - 0.5, 0.0) * self.resolution).astype(np.float32)
            walk.setflags(write=False)
            clear.setflags(write=False)
            cache[hb] = (walk, clear)
        return cache[hb]

    # ------------------------------------------------------------- properties
    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) grid shape."""
        return self.free.shape

    @property
    def floor_ok(self) -> np.ndarray:
        """(H, W) bool: a floor surface exists (slope ok, no ledge), before headroom and agent radius."""
        return self._layers.floor_ok

    @property
    def floor_height(self) -> np.ndarray:
        """(H, W) float32 world z of the floor [m], NaN where none."""
        return self._layers.floor_height

    @property
    def overhead(self) -> np.ndarray:
        """(H, W) float32 free height above the floor [m] (inf = open)."""
        return self._layers.overhead

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) [m] of the grid's outer cell edges (for imshow)."""
        h, w = self.shape
        r = self.resolution
        return (self.origin[0] - r / 2, self.origin[0] + (w - 0.5) * r,
                self.origin[1] - r / 2, self.origin[1] + (h - 0.5) * r)

    def free_area(self) -> float:
        """Free area [m^2]."""
        return float(self.free.sum()) * self.resolution ** 2

    def island_areas(self) -> np.ndarray:
        """(num_islands,) float64 area of each island [m^2], indexed by island id."""
        return self._island_sizes.astype(np.float64) * self.resolution ** 2

    # ------------------------------------------------------------- transforms
    def world_to_grid(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) world xy [m] -> (..., 2) float64 continuous grid coords (col, row)."""
        xy = np.asarray(xy, dtype=np.float64)
        return (xy - self.origin) / self.resolution

    def grid_to_world(self, cr: np.ndarray) -> np.ndarray:
        """(..., 2) grid coords (col, row) -> (..., 2) float64 world xy [m]."""
        return np.asarray(cr, dtype=np.float64) * self.resolution + self.origin

    def cell_of(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nearest cell of world points (..., 2): (row i, col j) int64 (clipped) and in-map mask."""
        h, w = self.shape
        return nearest_cell(self.world_to_grid(xy), h, w)

    def clearance_at(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) world xy [m] -> (N,) float32 bilinear clearance [m] (0 off the map)."""
        return bilinear(self.clearance, self.world_to_grid(xy), outside=0.0).astype(np.float32)

    def obstacle_direction(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) world xy [m] -> (N,) float64 world yaw [rad] toward the nearest obstacle: the
        direction of steepest clearance descent (central differences half a cell apart)."""
        xy = np.asarray(xy, np.float64)
        h = 0.5 * self.resolution
        gx = self.clearance_at(xy + [h, 0.0]) - self.clearance_at(xy - [h, 0.0])
        gy = self.clearance_at(xy + [0.0, h]) - self.clearance_at(xy - [0.0, h])
        return np.arctan2(-gy, -gx).astype(np.float64)

    def is_free(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) world xy [m] -> (N,) bool: the nearest cell is free (False off the map)."""
        i, j, inside = self.cell_of(xy)
        return self.free[i, j] & inside

    def island_at(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) world xy [m] -> (N,) int32 island id of the nearest cell (-1 if not free)."""
        i, j, inside = self.cell_of(xy)
        return np.where(inside, self.islands[i, j], -1).astype(np.int32)

    def summary(self) -> dict[str, Any]:
        """JSON-able summary: shape, areas, islands."""
        areas = self.island_areas()
        return {"name": self.name, "shape": list(self.shape), "resolution": self.resolution,
                "agent_radius": self.agent_radius, "agent_height": self.agent_height,
                "walkable_area_m2": round(float(self.walkable.sum()) * self.resolution ** 2, 3),
                "free_area_m2": round(self.free_area(), 3), "islands": self.num_islands,
                "largest_island_m2": round(float(areas.max()) if len(areas) else 0.0, 3)}


def scene_label(scene) -> str:
    """A short human label of a scene for messages: its name, generator spec, source file or hash."""
    md = scene.metadata or {}
    if md.get("name"):
        return str(md["name"])
    spec = md.get("spec")
    if isinstance(spec, dict) and "style" in spec and "seed" in spec:
        return f"procedural:{spec['style']}:{spec['seed']}"
    if md.get("source"):
        return str(md["source"])
    return scene.content_hash()[:12]


def _with_thin_walls(layers: SurfaceLayers, vertices: np.ndarray, faces: np.ndarray, origin: np.ndarray,
                     floor_z: float, cfg: WalkableMapConfig) -> SurfaceLayers:
    """The layers with the overhead cut down under thin walls (:mod:`navol.nav.thin_walls`)."""
    from navol.nav.thin_walls import thin_wall_overhead

    thin = thin_wall_overhead(vertices, faces, origin, layers.floor_height, cfg.resolution, floor_z,
                              cfg.max_slope_deg, cfg.max_step_height)
    cut = thin < layers.overhead
    if not cut.any():
        return layers
    overhead = np.where(cut, thin, layers.overhead).astype(np.float32)
    overhead.setflags(write=False)
    logger.debug("thin walls lower the overhead of %d cells", int(cut.sum()))
    return SurfaceLayers(floor_ok=layers.floor_ok, floor_height=layers.floor_height, overhead=overhead)


def _cast_layers(caster, origin: np.ndarray, h: int, w: int, lv, cfg: WalkableMapConfig) -> SurfaceLayers:
    """Multi-hit downward cast over the grid; returns the floor/overhead layers.

    Hits higher than the floor band (``floor_z + max_floor_rise``) cannot be floor: only the
    lowest of them is kept (the overhead of a column without a nearer surface), and they do not
    use up the ``max_layers`` layers, so a ceiling, a roof and the fixtures between them never
    hide the floor.
    """
    res = cfg.resolution
    jj, ii = np.meshgrid(np.arange(w), np.arange(h))
    xs = (origin[0] + jj * res).ravel().astype(np.float32)
    ys = (origin[1] + ii * res).ravel().astype(np.float32)
    n = xs.shape[0]
    z_top = np.float32(lv.z_max + 0.01)
    z_bottom = lv.z_min - 0.01
    band_top = np.float32(lv.floor_z + cfg.max_floor_rise + 1e-4)
    hz = np.full((cfg.max_layers, n), np.nan, np.float32)  # hit heights in or below the band, descending
    hn = np.zeros((cfg.max_layers, n), np.float32)  # hit normal z (unit)
    far = np.full((2, n), np.nan, np.float32)  # lowest hit above the band: height, normal z
    stored = np.zeros(n, np.int64)
    alive = np.arange(n)
    zcur = np.full(n, z_top, np.float32)
    down = np.tile(np.array([[0, 0, -1]], np.float32), (n, 1))
    for _ in range(4 * cfg.max_layers):
        if alive.size == 0:
            break
        o = np.stack([xs[alive], ys[alive], zcur[alive]], axis=1)
        hits = caster.cast(o, down[: alive.size], tfar=np.maximum(zcur[alive] - z_bottom, 0.0), normals=True)
        ok = hits.hit
        idx = alive[ok]
        zh = zcur[idx] - hits.t[ok]
        nrm = hits.normal[ok].astype(np.float64)
        nz = nrm[:, 2] / np.maximum(np.linalg.norm(nrm, axis=1), 1e-12)
        high = zh > band_top
        far[0, idx[high]], far[1, idx[high]] = zh[high], nz[high]
        near = idx[~high]
        hz[stored[near], near] = zh[~high]
        hn[stored[near], near] = nz[~high]
        stored[near] += 1
        zcur[idx] = zh - cfg.skip_eps
        alive = idx[stored[idx] < cfg.max_layers]

    def solid(cols: np.ndarray, fz: np.ndarray, overhead: np.ndarray) -> np.ndarray:
        return caster.inside_solid(np.stack([xs[cols], ys[cols], fz + 0.5 * np.minimum(overhead, 1.0)], 1))

    return _select_floor(hz, hn, far, h, w, lv.floor_z, cfg, solid)


def _select_floor(hz: np.ndarray, hn: np.ndarray, far: np.ndarray, h: int, w: int, floor_z: float,
                  cfg: WalkableMapConfig, solid=None) -> SurfaceLayers:
    """Pick each column's floor among its hits and measure the overhead above it.

    hz, hn: (L, N) hit heights [m] and normal z, descending; far: (2, N) the lowest hit above
    the floor band (height, normal z; NaN: none). ``solid(cols, fz, overhead) -> (M,) bool``
    confirms that columns whose surface above faces up are inside a closed solid (None: all are).
    """
    cos_slope = math.cos(math.radians(cfg.max_slope_deg))
    facing = np.abs(hn) if cfg.two_sided else hn
    with np.errstate(invalid="ignore"):
        cand = (facing >= cos_slope - 1e-6) & (hz >= floor_z - cfg.max_floor_drop) \
            & (hz <= floor_z + cfg.max_floor_rise)
    has = cand.any(axis=0)
    k = np.argmax(cand, axis=0)  # first (highest) candidate layer of each column
    cols = np.arange(hz.shape[1])
    fz = np.where(has, hz[k, cols], np.nan)
    above = np.maximum(k - 1, 0)
    z_above = np.where(k > 0, hz[above, cols], np.where(np.isnan(far[0]), np.inf, far[0]))
    n_above = np.where(k > 0, hn[above, cols], np.where(np.isnan(far[0]), 0.0, far[1]))
    overhead = np.where(has, z_above - fz, 0.0)
    if not cfg.two_sided:
        # the surface right above faces up: the "floor" is the inside of a closed solid; a high
        # down-facing one may be a ceiling that coincides with (and hides) the top of a wall
        suspect = np.flatnonzero(has & ((n_above > 0) | ((n_above < 0) & (overhead >= cfg.solid_check_height))))
        if solid is not None and suspect.size:
            suspect = suspect[solid(suspect, fz[suspect], overhead[suspect])]
        overhead[suspect] = 0.0
    fz = fz.reshape(h, w).astype(np.float32)
    overhead = overhead.reshape(h, w).astype(np.float32)
    ok = has.reshape(h, w)
    ledge = np.zeros_like(ok)
    for axis in (0, 1):
        d = np.abs(np.diff(fz, axis=axis))
        with np.errstate(invalid="ignore"):
            big = d > cfg.max_step_height + 1e-6
        if axis == 0:
            ledge[1:, :] |= big
            ledge[:-1, :] |= big
        else:
            ledge[:, 1:] |= big
            ledge[:, :-1] |= big
    ok = ok & ~ledge
    for a in (fz, overhead, ok):
        a.setflags(write=False)
    return SurfaceLayers(floor_ok=ok, floor_height=fz, overhead=overhead)
