"""``GoalField``: the cost-to-go from one goal over a walkable map (scikit-fmm).

Two costs:

* ``"geodesic"``: the shortest-path distance [m] over the free grid (``skfmm.distance``).
* ``"clearance"``: travel time [s] with speed ``clip((d - r) / ramp, min_speed, 1)``
  where ``d`` is the clearance and ``r`` the agent radius (``skfmm.travel_time``), so
  paths keep away from obstacles (pure shortest paths hug the inflated boundary, and a
  tracker cuts corners into it). SPL's L always uses the geodesic
  (:func:`navol.nav.path.geodesic_distance`).

The fast-marching front is initialised on a disc of radius ``goal_radius`` cells
around the goal, and the field is computed only inside the bounding box of the
goal's island (other islands are unreachable: ``inf``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from navol.config import check_choice, check_range
from navol.errors import InputError, PlanningError
from navol.nav.grid_batch import NEIGHBOUR_LEN, NEIGHBOURS, STOP
from navol.nav.grid_lookup import bilinear_finite
from navol.nav.walkable import WalkableMap

__all__ = ["GoalFieldConfig", "GoalField", "descent_directions", "COSTS"]

logger = logging.getLogger(__name__)

COSTS = ("geodesic", "clearance")


@dataclass(frozen=True)
class GoalFieldConfig:
    """Fast-marching settings of a goal field."""

    goal_snap: float = 0.3  # a goal off free space is moved to the nearest free cell within this [m]
    ramp: float = 0.3  # clearance cost: speed reaches 1 at this distance beyond the radius [m]
    min_speed: float = 0.1  # clearance cost: speed floor next to obstacles (fraction of full speed)
    order: int = 2  # fast-marching order (1 or 2)

    def __post_init__(self) -> None:
        check_range(self, "goal_snap", 0.0)
        check_range(self, "ramp", 0.0, lo_open=True)
        check_range(self, "min_speed", 0.0, 1.0, lo_open=True)
        check_choice(self, "order", (1, 2))


class GoalField:
    """Cost-to-go from ``goal`` over ``wmap.free``. Build with :meth:`compute`.

    Attributes: ``goal`` (2,) float64 world xy [m] (after snapping); ``requested_goal``;
    ``cost`` (``"geodesic"`` [m] or ``"clearance"`` [s]); ``values`` (H, W) float32 cost
    per cell centre, ``inf`` where unreachable; ``reachable`` (goal on free space);
    ``island`` id of the goal's island (-1 if none); ``wmap``.
    """

    def __init__(self, wmap: WalkableMap, goal: np.ndarray, requested_goal: np.ndarray, cost: str,
                 values: np.ndarray, island: int, window: tuple[int, int, int, int] | None = None):
        self.wmap = wmap
        self.goal = np.asarray(goal, np.float64)
        self.requested_goal = np.asarray(requested_goal, np.float64)
        self.cost = cost
        self.values = values
        self.island = int(island)
        self.values.setflags(write=False)
        self._dirs: np.ndarray | None = None
        #: (i0, i1, j0, j1) grid window holding every finite value (the goal island's box)
        self.window = window if window is not None else (0, values.shape[0], 0, values.shape[1])

    @property
    def descent_dirs(self) -> np.ndarray:
        """(H, W) uint8 steepest-descent move of every cell: index into
        :data:`navol.nav.grid_batch.NEIGHBOURS` of the 8-neighbour with the most negative
        slope of ``values``, or :data:`STOP` (8) where no neighbour is lower (the goal cell,
        unreachable cells). Computed on first use and cached."""
        if self._dirs is None:
            i0, i1, j0, j1 = self.window
            dirs = np.full(self.values.shape, STOP, np.uint8)
            dirs[i0:i1, j0:j1] = descent_directions(self.values[i0:i1, j0:j1])
            dirs.setflags(write=False)
            self._dirs = dirs
        return self._dirs

    @property
    def reachable(self) -> bool:
        """True if the goal lies on free space (some cells have finite cost)."""
        return self.island >= 0

    @classmethod
    def compute(cls, wmap: WalkableMap, goal_xy: np.ndarray, cost: str = "geodesic",
                cfg: GoalFieldConfig = GoalFieldConfig()) -> "GoalField":
        """Fast-march from ``goal_xy`` (2,) world [m] over ``wmap``; ``cost`` in :data:`COSTS`.

        An unreachable goal (no free cell within ``cfg.goal_snap``) gives an all-``inf`` field;
        an island that lies wholly within the initial front (a few cells) gets the straight
        distance (or time) from the goal.
        """
        if cost not in COSTS:
            raise PlanningError(f"{wmap.name}: unknown goal-field cost {cost!r}; choose from {COSTS}")
        req = np.asarray(goal_xy, np.float64).reshape(2)
        if not np.isfinite(req).all():
            raise InputError(f"{wmap.name}: goal {req.tolist()} is not a finite world (x, y) [m]")
        goal, island = _snap_goal(wmap, req, cfg.goal_snap)
        values = np.full(wmap.shape, np.inf, np.float32)
        if island < 0:
            logger.debug("%s: goal %s is not on free space", wmap.name, req)
            return cls(wmap, req, req, cost, values, -1, (0, 0, 0, 0))
        rows, cols = np.nonzero(wmap.islands == island)
        i0, i1 = max(rows.min() - 2, 0), min(rows.max() + 3, wmap.shape[0])
        j0, j1 = max(cols.min() - 2, 0), min(cols.max() + 3, wmap.shape[1])
        res = wmap.resolution
        r0 = res  # radius of the initial front [m]
        ii, jj = np.mgrid[i0:i1, j0:j1]
        cx = wmap.origin[0] + jj * res
        cy = wmap.origin[1] + ii * res
        dist_goal = np.hypot(cx - goal[0], cy - goal[1])
        phi = dist_goal - r0
        mask = wmap.islands[i0:i1, j0:j1] != island
        if cost == "geodesic":
            speed = np.ones_like(phi)
        else:
            speed = np.clip((wmap.clearance[i0:i1, j0:j1] - wmap.agent_radius) / cfg.ramp, cfg.min_speed, 1.0)
        if not (phi[~mask] >= 0).any():
            # the whole island lies inside the initial front (a pocket of a few cells): no level set
            # for skfmm to march; every cell is a straight segment from the goal
            out = dist_goal / speed
        else:
            out = _march(wmap, phi, mask, speed, cost, res, cfg.order) + (r0 if cost == "geodesic" else r0 / speed)
            inner = phi < 0
            out[inner] = dist_goal[inner] / speed[inner]
        out[mask] = np.inf
        values[i0:i1, j0:j1] = out.astype(np.float32)
        return cls(wmap, goal, req, cost, values, island, (i0, i1, j0, j1))

    def distance_at(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) world xy [m] -> (N,) float64 cost-to-go [m or s], bilinear over finite cells.

        ``inf`` when off the map or when none of the 4 surrounding cells is reachable.
        """
        return bilinear_finite(self.values, self.wmap.world_to_grid(np.asarray(xy, np.float64).reshape(-1, 2)))


def _march(wmap: WalkableMap, phi: np.ndarray, mask: np.ndarray, speed: np.ndarray, cost: str, res: float,
           order: int) -> np.ndarray:
    """skfmm distance (geodesic) or travel time (clearance) from the zero level set of ``phi``
    over the unmasked cells; ``inf`` where masked. Errors of skfmm become a PlanningError."""
    import skfmm

    phi_m = np.ma.MaskedArray(phi, mask)
    try:
        if cost == "geodesic":
            return np.ma.filled(skfmm.distance(phi_m, dx=res, order=order), np.inf)
        return np.abs(np.ma.filled(skfmm.travel_time(phi_m, speed, dx=res, order=order), np.inf))
    except ValueError as e:
        raise PlanningError(f"{wmap.name}: fast marching failed on an island of {int((~mask).sum())} cells "
                            f"({e})") from None


def descent_directions(values: np.ndarray) -> np.ndarray:
    """(H, W) uint8 steepest-descent neighbour code of every cell of a cost grid (see
    :attr:`GoalField.descent_dirs`). Border cells never move off the grid."""
    h, w = values.shape
    pad = np.full((h + 2, w + 2), np.inf, np.float32)
    pad[1:-1, 1:-1] = values
    best = np.zeros((h, w), np.float32)  # most negative slope so far (0 = none lower)
    code = np.full((h, w), STOP, np.uint8)
    with np.errstate(invalid="ignore"):
        for k, ((di, dj), ln) in enumerate(zip(NEIGHBOURS, NEIGHBOUR_LEN)):
            nb = pad[1 + di:1 + di + h, 1 + dj:1 + dj + w]
            slope = (nb - values) * np.float32(1.0 / ln)
            better = slope < best  # NaN (inf - inf) and inf compare False
            best = np.where(better, slope, best)
            code[better] = k
    code[~np.isfinite(values)] = STOP  # unreachable cells never move
    code.setflags(write=False)
    return code


def _snap_goal(wmap: WalkableMap, goal: np.ndarray, snap: float) -> tuple[np.ndarray, int]:
    """Goal on free space (itself, or the nearest free cell centre within ``snap``) and its island."""
    isl = int(wmap.island_at(goal[None])[0])
    if isl >= 0:
        return goal, isl
    res = wmap.resolution
    rad = int(np.ceil(snap / res))
    if rad == 0:
        return goal, -1
    i, j, _ = wmap.cell_of(goal)
    h, w = wmap.shape
    i0, i1, j0, j1 = max(i - rad, 0), min(i + rad + 1, h), max(j - rad, 0), min(j + rad + 1, w)
    sub = wmap.free[i0:i1, j0:j1]
    if not sub.any():
        return goal, -1
    ii, jj = np.nonzero(sub)
    pts = wmap.grid_to_world(np.stack([jj + j0, ii + i0], 1))
    d = np.hypot(pts[:, 0] - goal[0], pts[:, 1] - goal[1])
    k = int(np.argmin(d))
    if d[k] > snap:
        return goal, -1
    return pts[k], int(wmap.islands[ii[k] + i0, jj[k] + j0])
