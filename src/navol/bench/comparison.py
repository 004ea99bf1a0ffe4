"""Paired comparison of two agents on the same benchmark episodes.

Single unpaired success rates on a few hundred episodes swing by several
points between checkpoints; the difference of two agents evaluated on the
*same* episodes has a much tighter interval. :func:`compare_results` matches
records by (scene, episode id) and reports ``B - A`` for SR, SPL and the
Euclidean SPL with a paired, scene-stratified bootstrap 95 % CI
(:func:`navol.bench.metrics.paired_difference`).
"""

from __future__ import annotations

from dataclasses import dataclass

from navol.bench import metrics
from navol.bench.records import ResultSet, check_same_benchmark
from navol.errors import InputError

__all__ = ["Comparison", "compare_results", "COMPARED_METRICS"]

#: Metrics compared, with their labels.
COMPARED_METRICS = {"success": "SR", "spl": "SPL (geodesic)", "spl_euclidean": "SPL (Euclidean, anchors)"}


@dataclass(frozen=True)
class Comparison:
    """Result of comparing agent B against agent A.

    agent_a, agent_b: labels; n: paired episodes; a, b: metric name ->
    :class:`~navol.bench.metrics.Estimate` of each agent (fractions);
    diff: metric name -> Estimate of ``B - A`` (fractions).
    """

    agent_a: str
    agent_b: str
    n: int
    a: dict[str, metrics.Estimate]
    b: dict[str, metrics.Estimate]
    diff: dict[str, metrics.Estimate]

    def significant(self, metric: str) -> bool:
        """True when the CI of ``B - A`` for ``metric`` excludes 0."""
        d = self.diff[metric]
        return d.lo > 0 or d.hi < 0

    @property
    def sign(self) -> str:
        """The difference spelled with the agents' names: ``"<B> − <A>"`` (positive = B is higher)."""
        return f"{self.agent_b} − {self.agent_a}"

    def to_text(self) -> str:
        """A plain-text table in percentage points; the sign of the difference is spelled out in names."""
        head = (f"{'metric':<26}{self.agent_a[:18]:>20}{self.agent_b[:18]:>20}   "
                f"{self.agent_b[:18]} − {self.agent_a[:18]} [95% CI]")
        lines = [f"paired comparison on {self.n} episodes: difference = {self.sign} "
                 f"(B − A; positive = {self.agent_b} higher)", head]
        for m, label in COMPARED_METRICS.items():
            d = self.diff[m]
            flag = "  *" if self.significant(m) else ""
            lines.append(f"{label:<26}{100 * self.a[m].mean:>19.1f}%{100 * self.b[m].mean:>19.1f}%   "
                         f"{100 * d.mean:+.1f} [{100 * d.lo:+.1f}, {100 * d.hi:+.1f}] pts{flag}")
        lines.append("* = 95 % CI excludes 0 (paired, scene-stratified bootstrap)")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """JSON-able dict."""
        return {"agent_a": self.agent_a, "agent_b": self.agent_b, "n": self.n, "diff_sign": self.sign,
                "a": {k: v.to_dict() for k, v in self.a.items()},
                "b": {k: v.to_dict() for k, v in self.b.items()},
                "diff": {k: v.to_dict() for k, v in self.diff.items()}}


def compare_results(a: ResultSet, b: ResultSet, num_resamples: int = 2000, seed: int = 0) -> Comparison:
    """Paired ``B - A`` differences in SR / SPL / Euclidean SPL with bootstrap 95 % CIs.

    Both result sets must hold exactly the same episodes of the same
    benchmark (else :class:`InputError` saying what differs).
    """
    check_same_benchmark([a, b])
    if not a.records or not b.records:
        raise InputError("compare: both result sets need records")
    diff, ea, eb = {}, {}, {}
    for m in COMPARED_METRICS:
        diff[m] = metrics.paired_difference(a.keys, a.column(m), b.keys, b.column(m), num_resamples,
                                            seed=seed)
        ea[m] = metrics.bootstrap_mean(a.column(m), a.scenes, num_resamples, seed=seed,
                                       label=f"column {m!r} of agent {a.agent!r} {a.source}".rstrip())
        eb[m] = metrics.bootstrap_mean(b.column(m), b.scenes, num_resamples, seed=seed,
                                       label=f"column {m!r} of agent {b.agent!r} {b.source}".rstrip())
    return Comparison(a.agent, b.agent, len(a.records), ea, eb, diff)
