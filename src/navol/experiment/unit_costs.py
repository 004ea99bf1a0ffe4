"""Unit costs of the experiment's commands, and S's work budget from them (pure functions).

`navol reproduce` budgets arms in updates, so that every seed repeats the same work on any machine.
S, online imitation from scratch, has the compute of O and the main N together: its iterations must
cost, on one machine, what O's collection and pretraining steps and N's iterations cost there.
``benchmarks/experiment_unit_costs.py`` runs the commands (two lengths each) and these functions turn
their CPU times into unit costs and S's iterations.
"""

from __future__ import annotations

from navol.errors import InputError

__all__ = ["unit_costs", "s_iterations"]


def unit_costs(runs: list[dict]) -> dict[str, dict[str, float]]:
    """``{kind: {unit_s, startup_s}}`` [CPU-s] from ``runs``, dicts with ``kind`` (offline, N, S,
    collect), ``n`` (its updates) and ``cpu_s``: two runs of each kind of different lengths
    (``cpu = startup + n x unit``); a kind run once (the collection) is its whole cost: ``unit_s``
    = its CPU time, no startup."""
    out = {}
    for kind in sorted({r["kind"] for r in runs}):
        if sum(r["kind"] == kind for r in runs) == 1:
            out[kind] = {"unit_s": next(r["cpu_s"] for r in runs if r["kind"] == kind), "startup_s": 0.0}
            continue
        (a, b) = sorted((r for r in runs if r["kind"] == kind), key=lambda r: r["n"])
        if b["n"] == a["n"]:
            raise InputError(f"unit costs: the two {kind} runs have the same length ({a['n']})")
        unit = (b["cpu_s"] - a["cpu_s"]) / (b["n"] - a["n"])
        if unit <= 0:
            raise InputError(f"unit costs: the longer {kind} run cost no more CPU than the shorter one "
                             f"({b['cpu_s']} <= {a['cpu_s']} s); measure on a quieter machine or with longer runs")
        out[kind] = {"unit_s": unit, "startup_s": a["cpu_s"] - a["n"] * unit}
    return out


def s_iterations(costs: dict, prior_steps: int, n_iterations: int) -> int:
    """S's iterations costing O (its collection and ``prior_steps``) plus the main N (``n_iterations``)."""
    def cpu(kind, n):
        return costs[kind]["startup_s"] + n * costs[kind]["unit_s"]
    return round((cpu("collect", 1) + cpu("offline", prior_steps) + cpu("N", n_iterations) - costs["S"]["startup_s"])
                 / costs["S"]["unit_s"])
