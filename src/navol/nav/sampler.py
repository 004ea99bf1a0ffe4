"""``EpisodeSampler``: seeded start-goal pairs on one island of a walkable map.

A goal is drawn uniformly over free cells (so islands are weighted by area), its
geodesic field is computed once, and a batch of candidate starts on the goal's
island is tested together: geodesic length within ``[min_geodesic, max_geodesic]``
and a raw keypoint path with at least ``min_keypoints`` points (the paper's filter
F = 5; the count includes start and goal, as Habitat's path points do, and
counts a cluster of vertices wrapping one rounded corner as one). The initial yaw
points along the first path segment plus a uniform random offset. When the try
budget runs out, a :class:`~navol.errors.PlanningError` names the scene.

*Contact starts* (``contact_start_prob`` > 0, off by default): that share of episodes starts
in a contact state, the kind of state most of a learned policy's failures end in: a free
cell whose clearance is within ``contact_margin`` of the agent radius, heading at the nearest
obstacle (± ``contact_yaw_jitter``). Imitation data from such starts shows the expert's way
out of a wall, which expert-driven (DART) episodes almost never visit. The same pair
constraints hold; the episode's ``contact`` flag tells the env to keep the facing-the-wall yaw.
"""

from __future__ import annotations

import logging
import math
import weakref
from dataclasses import dataclass

import numpy as np

from navol.config import check_range
from navol.errors import PlanningError
from navol.geometry import wrap_angle
from navol.nav.goal_field import GoalField, GoalFieldConfig
from navol.nav.path import polyline_lengths, raw_paths
from navol.nav.walkable import WalkableMap

__all__ = ["EpisodeSamplerConfig", "EpisodeSampler", "Episode", "island_span"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class EpisodeSamplerConfig:
    """Constraints and budgets of start-goal sampling."""

    min_geodesic: float = 2.0  # shortest accepted geodesic start-goal distance [m]
    max_geodesic: float = 30.0  # longest accepted geodesic distance [m]
    min_keypoints: int = 5  # F: raw path points incl. start and goal (paper: resample until >= 5)
    corner_merge: float = 0.3  # path vertices closer than this count as one corner [m]
    yaw_offset: float = math.pi / 4  # initial yaw = first segment heading + U(-this, this) [rad]
    max_goal_tries: int = 200  # goals tried before giving up
    starts_per_goal: int = 64  # candidate starts tested per goal
    episodes_per_goal: int = 1  # accepted pairs per goal (more = less diverse, faster)
    contact_start_prob: float = 0.0  # share of episodes that start in a contact state (against an obstacle,
                                     # facing it); 0 = none, the draws of the sampler unchanged
    contact_margin: float = 0.05  # contact state: clearance at most agent radius + this [m]
    contact_yaw_jitter: float = math.pi / 6  # contact start yaw = toward the obstacle + U(-this, this) [rad]

    def __post_init__(self) -> None:
        check_range(self, "min_geodesic", 0.0)
        check_range(self, "max_geodesic", self.min_geodesic, lo_open=True)
        check_range(self, "min_keypoints", 2)
        check_range(self, "corner_merge", 0.0)
        check_range(self, "yaw_offset", 0.0, math.pi)
        check_range(self, "max_goal_tries", 1)
        check_range(self, "starts_per_goal", 1)
        check_range(self, "episodes_per_goal", 1)
        check_range(self, "contact_start_prob", 0.0, 1.0)
        check_range(self, "contact_margin", 0.0, lo_open=True)
        check_range(self, "contact_yaw_jitter", 0.0, math.pi)


@dataclass
class Episode:
    """One start-goal pair.

    start: (3,) float64 world (x [m], y [m], yaw [rad]); goal: (2,) float64 world xy [m];
    geodesic_length: shortest-path length [m] (the exact-pull keypoint path, see
    :func:`navol.nav.path.geodesic_distance`); num_keypoints: raw path points incl. both
    ends (corners + 2); island: island id of both points; contact: the start is a contact
    state (against an obstacle, heading at it; see :class:`EpisodeSamplerConfig`).
    """

    start: np.ndarray
    goal: np.ndarray
    geodesic_length: float
    num_keypoints: int
    island: int
    contact: bool = False


class EpisodeSampler:
    """Draws :class:`Episode` s under ``cfg``; all randomness from the generator passed in."""

    def __init__(self, cfg: EpisodeSamplerConfig = EpisodeSamplerConfig(),
                 field_cfg: GoalFieldConfig = GoalFieldConfig()):
        self.cfg = cfg
        self.field_cfg = field_cfg
        self._spans: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    def sample(self, wmap: WalkableMap, rng: np.random.Generator, n: int) -> list[Episode]:
        """``n`` episodes on ``wmap``; raises :class:`PlanningError` naming the scene if the try
        budget runs out first."""
        cfg = self.cfg
        free_i, free_j = np.nonzero(wmap.free)
        if free_i.size == 0:
            raise PlanningError(f"{wmap.name}: no free space for agent radius {wmap.agent_radius} m, "
                                f"height {wmap.agent_height} m")
        out: list[Episode] = []
        tries = 0
        contact = self._draw_contact(rng)
        while len(out) < n and tries < cfg.max_goal_tries:
            tries += 1
            # one contact draw per episode slot, kept until the slot is filled
            found = self._try_goal(wmap, rng, free_i, free_j, 1 if contact else n - len(out), contact)
            out.extend(found)
            if found:
                contact = self._draw_contact(rng)
        if len(out) < n:
            span = self._span(wmap) if not out else math.inf
            cause = (f"; too small for the pair constraints: the longest geodesic on any island is {span:.2f} m "
                     f"< min_geodesic {cfg.min_geodesic} m" if span < cfg.min_geodesic else "")
            raise PlanningError(
                f"{wmap.name}: found only {len(out)} of {n} start-goal pairs after {tries} goals "
                f"(geodesic in [{cfg.min_geodesic}, {cfg.max_geodesic}] m, >= {cfg.min_keypoints} keypoints, "
                f"agent radius {wmap.agent_radius} m, free area {wmap.free_area():.1f} m^2, "
                f"{wmap.num_islands} islands){cause}")
        return out

    def _draw_contact(self, rng: np.random.Generator) -> bool:
        """Whether the next episode starts in a contact state (no draw at all when the share is 0)."""
        p = self.cfg.contact_start_prob
        return p > 0 and bool(rng.random() < p)

    def _candidates(self, wmap: WalkableMap, free_i: np.ndarray, free_j: np.ndarray, island: int,
                    contact: bool) -> np.ndarray:
        """Indices into (free_i, free_j) of the start cells allowed on ``island``."""
        ok = wmap.islands[free_i, free_j] == island
        if contact:
            ok &= wmap.clearance[free_i, free_j] <= wmap.agent_radius + self.cfg.contact_margin
        return np.nonzero(ok)[0]

    def _span(self, wmap: WalkableMap) -> float:
        """:func:`island_span` of ``wmap``, computed once per map (for failure messages)."""
        if wmap not in self._spans:
            self._spans[wmap] = island_span(wmap, self.field_cfg)
        return self._spans[wmap]

    def _jitter(self, wmap: WalkableMap, rng: np.random.Generator, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """World points uniformly inside cells (i, j) (the nearest cell stays the same)."""
        cr = np.stack([j, i], -1) + rng.uniform(-0.499, 0.499, (len(i), 2))
        return wmap.grid_to_world(cr)

    def _try_goal(self, wmap: WalkableMap, rng: np.random.Generator, free_i: np.ndarray, free_j: np.ndarray,
                  want: int, contact: bool = False) -> list[Episode]:
        cfg = self.cfg
        k = int(rng.integers(free_i.size))
        goal = self._jitter(wmap, rng, free_i[k:k + 1], free_j[k:k + 1])[0]
        field = GoalField.compute(wmap, goal, "geodesic", self.field_cfg)
        island = field.island
        on_island = self._candidates(wmap, free_i, free_j, island, contact)
        if on_island.size == 0:
            return []
        cand = on_island[rng.integers(on_island.size, size=cfg.starts_per_goal)]
        starts = self._jitter(wmap, rng, free_i[cand], free_j[cand])
        fmm = field.distance_at(starts)  # ~1 % long: a loose pre-filter, the pulled path decides
        keep = np.isfinite(fmm) & (fmm >= cfg.min_geodesic) & (fmm <= 1.05 * cfg.max_geodesic + 0.1)
        if not keep.any():
            return []
        starts = starts[keep]
        max_len = 1.1 * cfg.max_geodesic + 1.0
        # fast pull for all candidates, the exact (sub-cell, tightened) pull only for promising ones
        fast, reached = raw_paths(wmap, field, starts, max_len, exact=False)
        promising = np.nonzero(reached & (fast.corners(cfg.corner_merge) + 2 >= cfg.min_keypoints))[0]
        promising = promising[: 2 * min(want, cfg.episodes_per_goal) + 2]
        if promising.size == 0:
            return []
        starts = starts[promising]
        lines, reached = raw_paths(wmap, field, starts, max_len)
        geo = polyline_lengths(lines)
        kps = lines.corners(cfg.corner_merge) + 2
        good = np.nonzero(reached & (kps >= cfg.min_keypoints) & (geo >= cfg.min_geodesic)
                          & (geo <= cfg.max_geodesic))[0]
        episodes = []
        for g in good[: min(want, cfg.episodes_per_goal)]:
            if contact:
                yaw = float(wmap.obstacle_direction(starts[g:g + 1])[0]) + rng.uniform(
                    -cfg.contact_yaw_jitter, cfg.contact_yaw_jitter)
            else:
                first = lines.points[g, 1] - lines.points[g, 0]
                yaw = math.atan2(first[1], first[0]) + rng.uniform(-cfg.yaw_offset, cfg.yaw_offset)
            episodes.append(Episode(np.array([starts[g, 0], starts[g, 1], wrap_angle(yaw)]), field.goal.copy(),
                                    float(geo[g]), int(kps[g]), island, contact))
        return episodes


def island_span(wmap: WalkableMap, field_cfg: GoalFieldConfig = GoalFieldConfig(), max_islands: int = 8,
                min_area: float = 0.25) -> float:
    """Longest geodesic distance [m] between two free points of one island, estimated.

    Per island (the ``max_islands`` largest of at least ``min_area`` m^2): a double
    sweep (the farthest cell from one cell, then the farthest from that one), exact
    on corridors and trees and close on rooms. The maximum over those islands; 0.0
    when the map has no free space. No randomness.
    """
    areas = wmap.island_areas()
    best = 0.0
    for isl in np.argsort(-areas, kind="stable")[:max_islands]:
        if areas[isl] < min_area and best > 0:
            break
        ii, jj = np.nonzero(wmap.islands == isl)
        p = wmap.grid_to_world(np.array([jj[0], ii[0]], np.float64))
        for _ in range(2):
            vals = GoalField.compute(wmap, p, "geodesic", field_cfg).values
            v = np.where(np.isfinite(vals), vals, -1.0)
            k = int(np.argmax(v))
            i, j = divmod(k, v.shape[1])
            p = wmap.grid_to_world(np.array([j, i], np.float64))
        best = max(best, float(v.max()))
    return best
