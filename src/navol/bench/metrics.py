"""Benchmark metrics: success, SPL (geodesic and the anchors' Euclidean variant),
path length, per-scene aggregates and paired comparisons with bootstrap CIs.

Every function here is pure (no state, no I/O); randomness only from the
``seed`` passed in. Each metric cites the definition it implements:

* **Success** (NavOL paper, Sec. "Benchmark"; termination rule of the NavDP and
  NavOL code): the robot has *stopped* — planar speed ``< max_speed``
  (0.5 m/s) — *within* ``radius`` of the goal (planar distance ``<= radius``,
  1.0 m as in the NavOL paper; NavDP's code uses 1.5 m, pass ``radius=1.5`` to
  reproduce it). A collision that leaves the robot stuck is a failure.
* **SPL** (Anderson et al. 2018, "On Evaluation of Embodied Navigation
  Agents", arXiv:1807.06757, Eq. 1): ``S * L / max(L, P)`` with ``L`` the
  *geodesic* shortest-path length from start to goal and ``P`` the length of
  the path the agent travelled.
* **Euclidean SPL** (what the NavDP/NavOL evaluation code computes, labelled as
  such everywhere it is reported): the same formula with ``L`` replaced by the
  straight-line start-goal distance. It is not the standard SPL.
* **Aggregates**: per-scene means, and the paper's overall "mSR"/"mSPL" = the
  mean of the per-scene means. 95 % confidence intervals by the percentile
  bootstrap (Efron & Tibshirani 1993, ch. 13), resampling episodes *within*
  each scene (stratified), so the interval matches the estimator.
* **Paired difference** of two agents on the same episodes: per-episode
  differences ``B - A`` matched by (scene, episode id), aggregated and
  bootstrapped the same way (a paired bootstrap).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Hashable, Iterable, Mapping, Sequence

import numpy as np

from navol.errors import InputError

__all__ = [
    "DEFAULT_SUCCESS_RADIUS",
    "NAVDP_SUCCESS_RADIUS",
    "DEFAULT_STOP_SPEED",
    "OVERALL",
    "Estimate",
    "planar_distance",
    "path_length",
    "is_success",
    "spl",
    "euclidean_spl",
    "bootstrap_mean",
    "aggregate",
    "paired_difference",
]

#: Success radius of the NavOL paper [m].
DEFAULT_SUCCESS_RADIUS = 1.0
#: Success radius used by NavDP's evaluation code [m] (its paper says 1.0 m).
NAVDP_SUCCESS_RADIUS = 1.5
#: The robot counts as stopped below this planar speed [m/s] (anchors' arrive rule).
DEFAULT_STOP_SPEED = 0.5
#: Key of the overall (mean over scenes) entry in :func:`aggregate` results.
OVERALL = "__overall__"


@dataclass(frozen=True)
class Estimate:
    """A point estimate with a bootstrap confidence interval.

    mean: the estimate; lo, hi: interval bounds (same unit as ``mean``);
    n: number of episodes it rests on; confidence: interval level (e.g. 0.95).
    """

    mean: float
    lo: float
    hi: float
    n: int
    confidence: float = 0.95

    def to_dict(self) -> dict[str, float]:
        """JSON-able dict ``{mean, lo, hi, n, confidence}``."""
        return {"mean": self.mean, "lo": self.lo, "hi": self.hi, "n": self.n, "confidence": self.confidence}


def planar_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Planar (xy) Euclidean distance [m] between points.

    a, b: (..., D) with D >= 2, world frame [m] (only x, y are used; z is
    ignored so a 3-D start and a 2-D goal compare). Returns (...) float64.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape[-1] < 2 or b.shape[-1] < 2:
        raise InputError(f"planar_distance: points need >= 2 coordinates, got {a.shape} and {b.shape}")
    return np.hypot(a[..., 0] - b[..., 0], a[..., 1] - b[..., 1])


def path_length(xy: np.ndarray) -> float:
    """Length [m] of a travelled path: the sum of its planar segment lengths.

    xy: (T, D) positions in order, D >= 2, world frame [m] (z ignored); T = 0
    or 1 gives 0. This is ``P`` of SPL (Anderson et al. 2018).
    """
    xy = np.asarray(xy, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[1] < 2:
        raise InputError(f"path_length: expected (T, >=2) positions, got shape {xy.shape}")
    if xy.shape[0] < 2:
        return 0.0
    if not np.isfinite(xy[:, :2]).all():
        raise InputError("path_length: path contains NaN or infinite positions")
    return float(np.hypot(*np.diff(xy[:, :2], axis=0).T).sum())


def is_success(final_xy: np.ndarray, goal_xy: np.ndarray, final_speed: np.ndarray | float,
               stuck: np.ndarray | bool = False, radius: float = DEFAULT_SUCCESS_RADIUS,
               stop_speed: float = DEFAULT_STOP_SPEED) -> np.ndarray:
    """Success of episodes (NavOL paper; arrive rule of the NavDP/NavOL code).

    An episode succeeds when the robot has stopped (planar speed
    ``final_speed < stop_speed``) within ``radius`` of the goal (planar
    distance ``<= radius``, boundary included) and did not end stuck after a
    collision (``stuck`` True is always a failure, as the paper states).

    final_xy: (N, D>=2) final positions [m], world frame; goal_xy: (N, D>=2)
    goals [m], world frame; final_speed: (N,) or scalar planar speed [m/s];
    stuck: (N,) or scalar bool; radius: success radius [m] (1.0 paper, 1.5
    NavDP code); stop_speed: [m/s]. Returns (N,) bool.
    """
    if not radius > 0:
        raise InputError(f"is_success: radius must be > 0 m, got {radius}")
    d = planar_distance(final_xy, goal_xy)
    speed = np.broadcast_to(np.asarray(final_speed, dtype=np.float64), d.shape)
    stuck = np.broadcast_to(np.asarray(stuck, dtype=bool), d.shape)
    return (d <= radius) & (np.abs(speed) < stop_speed) & ~stuck


def _check_lengths(name: str, success: np.ndarray, shortest: np.ndarray, travelled: np.ndarray) -> None:
    if not (success.shape == shortest.shape == travelled.shape):
        raise InputError(f"{name}: shapes differ: success {success.shape}, L {shortest.shape}, "
                         f"P {travelled.shape}")
    if (shortest < 0).any() or (travelled < 0).any() or not np.isfinite(travelled).all():
        raise InputError(f"{name}: path lengths must be finite and >= 0")
    if not np.isfinite(shortest).all():
        raise InputError(f"{name}: shortest-path length L is infinite/NaN (unreachable goal): "
                         "such an episode does not belong in a benchmark")


def spl(success: np.ndarray, geodesic_length: np.ndarray, travelled_length: np.ndarray) -> np.ndarray:
    """Success weighted by Path Length, per episode (Anderson et al. 2018, Eq. 1).

    ``S * L / max(L, P)`` with ``L`` the geodesic shortest-path length start ->
    goal and ``P`` the travelled length. success: (N,) bool; geodesic_length:
    (N,) [m]; travelled_length: (N,) [m]. Returns (N,) float64 in [0, 1].
    When ``L = P = 0`` the ratio is taken as 1.
    """
    s = np.asarray(success, dtype=bool)
    L = np.asarray(geodesic_length, dtype=np.float64)
    P = np.asarray(travelled_length, dtype=np.float64)
    _check_lengths("spl", s, L, P)
    denom = np.maximum(L, P)
    ratio = np.divide(L, denom, out=np.ones_like(L), where=denom > 0)
    return np.where(s, ratio, 0.0)


def euclidean_spl(success: np.ndarray, start_xy: np.ndarray, goal_xy: np.ndarray,
                  travelled_length: np.ndarray) -> np.ndarray:
    """The anchors' *Euclidean* SPL (NavDP/NavOL evaluation code), labelled as such.

    Same formula as :func:`spl` with ``L`` = straight-line planar distance
    start -> goal instead of the geodesic one. Since that L is never longer
    than the geodesic one, it *understates* SPL on episodes that need detours
    (a perfect agent scores below 1). start_xy, goal_xy: (N, D>=2) [m] world frame;
    success: (N,) bool; travelled_length: (N,) [m]. Returns (N,) float64.
    """
    return spl(success, planar_distance(start_xy, goal_xy), travelled_length)


# ----------------------------------------------------------------- bootstrap
def _groups(groups: Sequence[Hashable]) -> tuple[list[Hashable], list[np.ndarray]]:
    """Sorted unique group labels and the index array of each (deterministic order)."""
    labels = np.asarray([str(g) for g in groups])
    names = sorted(set(labels.tolist()))
    return names, [np.flatnonzero(labels == g) for g in names]


def _stratified_boot(values: np.ndarray, index_sets: list[np.ndarray], num_resamples: int,
                     rng: np.random.Generator) -> np.ndarray:
    """(R,) bootstrap replicates of the mean over groups of per-group means."""
    reps = np.zeros(num_resamples)
    for idx in index_sets:
        v = values[idx]
        draws = rng.integers(0, v.size, size=(num_resamples, v.size))
        reps += v[draws].mean(axis=1)
    return reps / len(index_sets)


def bootstrap_mean(values: np.ndarray, groups: Sequence[Hashable] | None = None, num_resamples: int = 2000,
                   confidence: float = 0.95, seed: int = 0, label: str = "values") -> Estimate:
    """Mean of ``values`` with a percentile-bootstrap CI (Efron & Tibshirani 1993).

    values: (N,) float (e.g. success as 0/1, SPL). groups: optional (N,)
    labels (scene names); then the estimate is the mean of per-group means
    (the paper's mSR/mSPL) and resampling is stratified by group. The same
    ``seed`` gives the same interval. label: what the values are (a metric
    and its source), named in errors. Returns an :class:`Estimate`.
    """
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if v.size == 0:
        raise InputError(f"bootstrap_mean: no {label}")
    if not np.isfinite(v).all():
        bad = np.flatnonzero(~np.isfinite(v))
        raise InputError(f"bootstrap_mean: {label} contain NaN or infinity ({bad.size} of {v.size}, "
                         f"first at rows {bad[:5].tolist()})")
    if not 0 < confidence < 1:
        raise InputError(f"bootstrap_mean: confidence must be in (0, 1), got {confidence}")
    if num_resamples < 1:
        raise InputError(f"bootstrap_mean: num_resamples must be >= 1, got {num_resamples}")
    if groups is None:
        index_sets = [np.arange(v.size)]
    else:
        if len(groups) != v.size:
            raise InputError(f"bootstrap_mean: {len(groups)} group labels for {v.size} values")
        index_sets = _groups(groups)[1]
    mean = float(np.mean([v[i].mean() for i in index_sets]))
    reps = _stratified_boot(v, index_sets, num_resamples, np.random.default_rng(seed))
    a = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(reps, [a, 1.0 - a])
    return Estimate(mean, float(lo), float(hi), int(v.size), confidence)


def aggregate(scenes: Sequence[str], metrics: Mapping[str, np.ndarray], num_resamples: int = 2000,
              confidence: float = 0.95, seed: int = 0, source: str = "") -> dict[str, dict[str, Estimate]]:
    """Per-scene and overall estimates with bootstrap CIs.

    scenes: (N,) scene name of each episode; metrics: name -> (N,) values
    (e.g. ``{"success": s, "spl": spl}``). Returns ``{scene: {metric:
    Estimate}}`` for every scene (sorted) plus :data:`OVERALL`, the mean of
    per-scene means (paper's mSR/mSPL) with a scene-stratified bootstrap.
    Each (scene, metric) uses its own seed derived from ``seed`` so results do
    not depend on which other metrics are asked for. source: where the values
    come from (e.g. a results file), named in errors with the metric.
    """
    names, index_sets = _groups(scenes)
    src = f" of {source}" if source else ""
    out: dict[str, dict[str, Estimate]] = {}
    for k, (scene, idx) in enumerate(zip(names, index_sets)):
        out[scene] = {m: bootstrap_mean(np.asarray(v, np.float64)[idx], None, num_resamples, confidence,
                                        _sub_seed(seed, k, m), f"column {m!r}{src} (scene {scene})")
                      for m, v in metrics.items()}
    out[OVERALL] = {m: bootstrap_mean(v, scenes, num_resamples, confidence, _sub_seed(seed, -1, m),
                                      f"column {m!r}{src}")
                    for m, v in metrics.items()}
    return out


def _sub_seed(seed: int, k: int, name: str) -> np.random.SeedSequence:
    return np.random.SeedSequence([int(seed) & 0xFFFFFFFF, k + 1, *name.encode()])


def _key_index(keys: Iterable[tuple[str, str]], side: str) -> dict[tuple[str, str], int]:
    index: dict[tuple[str, str], int] = {}
    for i, k in enumerate(keys):
        k = (str(k[0]), str(k[1]))
        if k in index:
            raise InputError(f"paired_difference: episode {k} appears twice in {side}")
        index[k] = i
    return index


def paired_difference(keys_a: Sequence[tuple[str, str]], values_a: np.ndarray,
                      keys_b: Sequence[tuple[str, str]], values_b: np.ndarray, num_resamples: int = 2000,
                      confidence: float = 0.95, seed: int = 0) -> Estimate:
    """Paired difference ``B - A`` of a metric on the same episodes, with a paired bootstrap CI.

    keys_a, keys_b: (N,) ``(scene, episode_id)`` of each value; values_a,
    values_b: (N,) per-episode metric (success 0/1, SPL). Episodes are matched
    by key; both sides must hold exactly the same episodes, else
    :class:`InputError` lists what is missing on which side. The estimate is
    the mean over scenes of per-scene mean differences; resampling draws the
    same episodes for both agents (paired) within each scene.
    """
    ia, ib = _key_index(keys_a, "A"), _key_index(keys_b, "B")
    only_a, only_b = sorted(set(ia) - set(ib)), sorted(set(ib) - set(ia))
    if only_a or only_b:
        raise InputError(f"paired_difference: the two result sets hold different episodes: "
                         f"{len(only_a)} only in A (e.g. {only_a[:3]}), {len(only_b)} only in B "
                         f"(e.g. {only_b[:3]}); compare agents on the same benchmark")
    va, vb = np.asarray(values_a, np.float64), np.asarray(values_b, np.float64)
    if va.size != len(ia) or vb.size != len(ib):
        raise InputError("paired_difference: number of keys and values differ")
    keys = sorted(ia)
    diff = np.array([vb[ib[k]] - va[ia[k]] for k in keys])
    return bootstrap_mean(diff, [k[0] for k in keys], num_resamples, confidence, seed)
