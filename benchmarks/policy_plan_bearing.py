"""Why does a policy stand still in free space? The bearing of its own plans in its last seconds.

    python benchmarks/policy_plan_bearing.py --checkpoint checkpoints/cpu-small-v1 \
        --records results/cpu-small-v1/eval/cpu-small-v1.csv --out results/diagnostics/v1_plan_bearing.json

cpu-small-v1 ends 47 of its 800 benchmark episodes ``stuck`` with no collision at all: standing in
free space, a median 6.3 m from the goal. The benchmark's MPC tracker does not turn a standing robot
toward a plan that starts more than about 105° off its heading (``benchmarks/contact_recovery.py``,
``tracker_turn``), so a policy that plans *behind* itself stands still exactly like that.

This script runs the policy again on those episodes (and, as the reference, on ``--successes`` of the
episodes it solved per scene), with the benchmark's evaluator and inference settings, every episode in
its own env (new diffusion draws: an episode may end differently this time), and logs the bearing of
every plan it makes (``navol.nav.bearing_limit.label_bearing``: the direction of the point 0.5 m along
the plan) and the plan's length. Per failure label of the new run (``navol.bench.failures``) and for
the successes: the share of plans in the last 30 steps (the stuck window) that start more than
``--behind-deg`` off the heading, their median |bearing| and the median plan length.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import numpy as np


class PlanLog:
    """Wraps a benchmark agent, recording each env's plan bearings and lengths until its first episode ends."""

    def __init__(self, agent, num_envs: int):
        self.agent, self.name = agent, getattr(agent, "name", "policy")
        self.settings = getattr(agent, "settings", None)
        self.bearing = [[] for _ in range(num_envs)]
        self.length = [[] for _ in range(num_envs)]
        self.live = np.ones(num_envs, bool)
        self._started = False

    def reset(self, env_ids) -> None:
        if self._started:  # envs whose (only) episode ended: stop logging them
            self.live[np.asarray(env_ids, np.int64)] = False
        self._started = True
        self.agent.reset(env_ids)

    def act(self, obs):
        out = self.agent.act(obs)
        self._log(np.arange(len(out)), out)
        return out

    def act_envs(self, rows, env_ids):
        out = self.agent.act_envs(rows, env_ids)
        self._log(np.asarray(env_ids, np.int64), out)
        return out

    def _log(self, ids, plans) -> None:
        from navol.nav.bearing_limit import label_bearing
        plans = np.asarray(plans, np.float64)
        b = np.degrees(np.abs(label_bearing(plans)))
        ln = np.linalg.norm(plans[:, -1, :2], axis=1)
        for k, e in enumerate(ids):
            if self.live[e]:
                self.bearing[e].append(float(b[k]))
                self.length[e].append(float(ln[k]))


def _pick(records: Path, successes: int, seed: int) -> tuple[set, set]:
    rows = list(csv.DictReader(open(records)))
    free = {(r["scene"], int(r["episode_id"])) for r in rows
            if r["success"] == "False" and r["termination"] == "stuck" and int(r["collisions"]) == 0}
    rng = np.random.default_rng(seed)
    ok = {}
    for r in rows:
        if r["success"] == "True":
            ok.setdefault(r["scene"], []).append((r["scene"], int(r["episode_id"])))
    ref = set()
    for v in ok.values():
        ref |= {v[i] for i in rng.permutation(len(v))[:successes]}
    return free, ref


def _summary(rows: list[dict], window: int, behind: float) -> dict:
    if not rows:
        return {"episodes": 0}
    last_b = np.concatenate([r["bearing"][-window:] for r in rows])
    last_l = np.concatenate([r["length"][-window:] for r in rows])
    per_ep = [float(np.mean(np.asarray(r["bearing"][-window:]) > behind)) for r in rows]
    return {"episodes": len(rows), "plans": int(last_b.size),
            "share_plans_behind": float(np.mean(last_b > behind)),
            "episodes_mostly_behind": float(np.mean(np.asarray(per_ep) > 0.5)),
            "median_abs_bearing_deg": float(np.median(last_b)), "median_plan_length_m": float(np.median(last_l))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", default="checkpoints/cpu-small-v1")
    ap.add_argument("--records", default="results/cpu-small-v1/eval/cpu-small-v1.csv",
                    help="benchmark records of that checkpoint (which episodes failed how)")
    ap.add_argument("--benchmark", default="benchmarks/navol-procedural-v1")
    ap.add_argument("--successes", type=int, default=3, help="solved episodes per scene run as the reference")
    ap.add_argument("--behind-deg", type=float, default=105.0, help="a plan 'behind': |bearing| above this [deg]")
    ap.add_argument("--inference", default="num_samples=1,rank=false,sampler=ddpm,steps=10")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/diagnostics/v1_plan_bearing.json")
    args = ap.parse_args(argv)
    import torch
    torch.set_num_threads(1)
    from navol.bench.benchmark import Benchmark
    from navol.bench.evaluator import EvalConfig, Evaluator
    from navol.bench.registry import make_agent

    free, ref = _pick(Path(args.records), args.successes, args.seed)
    bench = Benchmark(args.benchmark)
    t0 = time.perf_counter()
    with Evaluator(bench, EvalConfig(num_envs=1, render_threads=1, keep_trajectories=False)) as ev:
        ev.queue = [q for q in ev.queue if (q["scene"], q["info"].episode_id) in free | ref]
        n = len(ev.queue)
        ev.cfg = EvalConfig(num_envs=n, render_threads=1, keep_trajectories=False)  # one episode per env
        log = PlanLog(make_agent(f"policy:{args.checkpoint}@{args.inference}", bench.manifest, args.seed), n)
        result = ev.run(log, name="replay", progress=False)
        by_key = {r.key: r for r in result.records}
        rows = []
        for e, q in enumerate(ev.queue):
            key = (q["scene"], q["info"].episode_id)
            rec = by_key[key]
            rows.append({"key": list(key), "group": "free-space stop in the records" if key in free else "solved",
                         "success": rec.success, "failure": rec.failure, "collisions": rec.collisions,
                         "bearing": log.bearing[e], "length": log.length[e]})
    groups: dict[str, dict] = {}
    for name, sel in (("solved in the records, solved again", lambda r: r["group"] == "solved" and r["success"]),
                      *((f"free-space stop in the records, now {m}",
                         (lambda m: lambda r: r["group"] != "solved" and not r["success"] and r["failure"] == m)(m))
                        for m in ("stopped", "pressed", "turning", "oscillating", "timeout")),
                      ("free-space stop in the records, solved now",
                       lambda r: r["group"] != "solved" and r["success"])):
        groups[name] = _summary([r for r in rows if sel(r)], 30, args.behind_deg)
        print(name, json.dumps(groups[name]))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"args": vars(args), "groups": groups, "seconds": time.perf_counter() - t0,
                               "episodes": [{k: v for k, v in r.items() if k not in ("bearing", "length")}
                                            for r in rows]}, indent=1) + "\n")
    print(f"wrote {out} ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
