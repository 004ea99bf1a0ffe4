"""Statistics of a multi-seed experiment: intervals at the level of episodes and of training seeds.

An arm evaluated at several training seeds has one result set per seed, all on the same benchmark
episodes. Two kinds of uncertainty are reported (both 95 %):

- **episodes**: the benchmark's episodes are a sample; per seed, the scene-stratified bootstrap of
  :func:`navol.bench.metrics.bootstrap_mean`; across seeds, the same bootstrap over the per-episode
  mean of the seeds (the seeds held fixed);
- **seeds**: the training seeds are a sample; a Student-t interval over the per-seed means
  (undefined with one seed).

Paired differences ``B − A`` match seed k of B with seed k of A, episode by episode. Where a seed has
several result sets (the last checkpoints of one run, ``seeds`` naming each set's training seed), each set
counts once at the episode level and the seed-level interval is over the seeds' means.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from navol.bench import metrics
from navol.bench.records import ResultSet, check_same_benchmark
from navol.errors import InputError

__all__ = ["SeedEstimate", "t_interval", "arm_estimate", "paired_estimate", "words", "points"]

#: two-sided 97.5 % quantiles of Student's t for 1..30 degrees of freedom
_T975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
         2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048,
         2.045, 2.042)


@dataclass(frozen=True)
class SeedEstimate:
    """A metric of an arm over its seeds.

    mean: mean of the per-seed values; seeds: (lo, hi) Student-t 95 % interval over seeds (NaN with
    one seed); episodes: (lo, hi) bootstrap interval over episodes of the seed-averaged values;
    per_seed: each result set's :class:`~navol.bench.metrics.Estimate` (episode-level CI), in order
    (one per seed unless a seed has several sets); groups: the number of seeds when ``per_seed`` holds
    several sets of a seed (0: one set per seed).
    """

    mean: float
    seeds: tuple[float, float]
    episodes: tuple[float, float]
    per_seed: tuple[metrics.Estimate, ...]
    groups: int = 0

    @property
    def n_seeds(self) -> int:
        return self.groups or len(self.per_seed)


def t_interval(values: Sequence[float]) -> tuple[float, float]:
    """Student-t 95 % interval of the mean of ``values`` ((NaN, NaN) for fewer than 2 values)."""
    v = np.asarray(values, np.float64)
    if v.size < 2:
        return (math.nan, math.nan)
    half = _T975[min(v.size - 1, len(_T975)) - 1] * v.std(ddof=1) / math.sqrt(v.size)
    return (float(v.mean() - half), float(v.mean() + half))


def _aligned(sets: Sequence[ResultSet], column: str) -> tuple[list[tuple[str, int]], np.ndarray]:
    """Keys (sorted) and a (seeds, episodes) array of ``column``; every set must hold the same episodes."""
    check_same_benchmark(list(sets))
    keys = sorted(sets[0].keys)
    rows = []
    for s in sets:
        idx = {k: i for i, k in enumerate(s.keys)}
        if set(idx) != set(keys):
            raise InputError(f"agent {s.agent!r} ({s.source}) holds other episodes than {sets[0].agent!r}")
        col = np.asarray(s.column(column), np.float64)
        rows.append(col[[idx[k] for k in keys]])
    return keys, np.stack(rows)


def _by_seed(per: tuple[metrics.Estimate, ...], pooled: metrics.Estimate,
             seeds: Sequence[int] | None) -> SeedEstimate:
    """The estimate from per-set values: the seed-level interval over the means of each seed's sets."""
    if seeds is None:
        means = [e.mean for e in per]
        return SeedEstimate(float(np.mean(means)), t_interval(means), (pooled.lo, pooled.hi), per)
    if len(seeds) != len(per):
        raise InputError(f"{len(seeds)} training seeds named for {len(per)} result sets")
    order = list(dict.fromkeys(seeds))
    counts = {k: seeds.count(k) for k in order}
    if len(set(counts.values())) != 1:
        raise InputError(f"every training seed needs as many result sets as the others: {counts}")
    means = [float(np.mean([e.mean for e, s in zip(per, seeds) if s == k])) for k in order]
    return SeedEstimate(float(np.mean(means)), t_interval(means), (pooled.lo, pooled.hi), per, groups=len(order))


def arm_estimate(sets: Sequence[ResultSet], column: str = "success", seed: int = 0,
                 seeds: Sequence[int] | None = None) -> SeedEstimate:
    """An arm's ``column`` (mean over scenes of per-scene means) over its seeds' result sets; ``seeds``: each
    set's training seed where a seed has several (the same number each)."""
    if not sets:
        raise InputError("arm_estimate: no result sets")
    per = tuple(metrics.bootstrap_mean(s.column(column), s.scenes, seed=seed, label=f"{column} of {s.agent}")
                for s in sets)
    keys, arr = _aligned(sets, column)
    pooled = metrics.bootstrap_mean(arr.mean(axis=0), [k[0] for k in keys], seed=seed, label=column)
    return _by_seed(per, pooled, seeds)


def paired_estimate(a: Sequence[ResultSet], b: Sequence[ResultSet], column: str = "success",
                    seed: int = 0, seeds: Sequence[int] | None = None) -> SeedEstimate:
    """``B − A`` over seeds: seed k of ``b`` against seed k of ``a`` on the same episodes; ``seeds``: each
    pair's training seed where a seed has several pairs (the same number each)."""
    if len(a) != len(b) or not a:
        raise InputError(f"paired_estimate: {len(a)} seeds of A against {len(b)} of B; pair seed by seed")
    per = tuple(metrics.paired_difference(x.keys, x.column(column), y.keys, y.column(column), seed=seed)
                for x, y in zip(a, b))
    keys, xa = _aligned(a, column)
    keys_b, xb = _aligned(b, column)
    if keys_b != keys:
        raise InputError("paired_estimate: A and B hold different episodes")
    diff = (xb - xa).mean(axis=0)
    pooled = metrics.bootstrap_mean(diff, [k[0] for k in keys], seed=seed, label=f"paired {column}")
    return _by_seed(per, pooled, seeds)


def points(x: float) -> str:
    """A fraction in signed percentage points, one decimal (``+7.0``; never ``-0.0``)."""
    return "n/a" if math.isnan(x) else f"{round(100 * x, 1) + 0.0:+.1f}"  # + 0.0: no "-0.0"


def words(name_b: str, name_a: str, est: SeedEstimate | metrics.Estimate, unit: str = "SR points") -> str:
    """``"N − O = +7.0 [+3.0, +11.0] SR points: N higher (the CI excludes 0)"`` — the sign in words.

    For a :class:`SeedEstimate` the bracket is the episode-level interval and the seed-level one
    follows; values are fractions, written in points.
    """
    if isinstance(est, SeedEstimate):
        lo, hi = est.episodes
        extra = (f"; over {est.n_seeds} seeds [{points(est.seeds[0])}, {points(est.seeds[1])}]"
                 if est.n_seeds > 1 else "")
    else:
        lo, hi, extra = est.lo, est.hi, ""
    mean, shown = est.mean, round(100 * est.mean, 1)  # the sign of the value written, not of its last digits
    side = f"{name_b} higher" if shown > 0 else (f"{name_b} lower" if shown < 0 else "no difference")
    sure = "the CI excludes 0" if lo > 0 or hi < 0 else "the CI includes 0: not significant"
    return f"{name_b} − {name_a} = {points(mean)} [{points(lo)}, {points(hi)}] {unit}{extra}: {side} ({sure})"
