"""Evaluation throughput of ``navol.bench``: episodes/min and env-steps/s per agent at N parallel envs.

Runs the oracle (privileged expert labels every step), the classical
baselines and an (untrained) ``cpu-small`` NavPolicy (``policy``: its
defaults; ``policy1``: 1 sample, no ranking) on the first K episodes of every
scene of a benchmark (default: the shipped navol-procedural-v1), ``--repeats``
times each, all on one Evaluator (the scene builds are shared), and prints
medians with the split between agent and env seconds. Success rates of the
untrained policy mean nothing; only its speed is measured here.

The CPU of the machine these figures were taken on was shared with other
jobs: absolute numbers are noisy, compare agents measured in the same run.

    .venv/bin/python benchmarks/bench_eval.py --num-envs 32 --episodes-per-scene 4
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _policy_agent(seed: int, **overrides):
    import torch

    from navol.bench.registry import PolicyAgent
    from navol.policy.policy import NavPolicy
    from navol.policy.presets import policy_config

    torch.manual_seed(seed)
    policy = NavPolicy(policy_config("cpu-small"))
    policy.eval()
    tag = ", 1 sample" if overrides else ""
    return PolicyAgent(policy, seed, name=f"policy(cpu-small, untrained{tag})", **overrides)


def _agent(name: str, manifest):
    from navol.bench.registry import make_agent

    if name == "policy":
        return _policy_agent(0)
    if name == "policy1":
        return _policy_agent(0, num_samples=1, rank=False)
    return make_agent(name, manifest)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--benchmark", default=str(HERE / "navol-procedural-v1"))
    ap.add_argument("--num-envs", type=int, default=32)
    ap.add_argument("--episodes-per-scene", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--agents", default="oracle,straight,reactive,random,policy1,policy")
    ap.add_argument("--width", type=int, default=64, help="image size (cpu-small policy input: 64)")
    args = ap.parse_args()

    from navol.bench.benchmark import Benchmark
    from navol.bench.evaluator import EvalConfig, Evaluator
    from navol.bench.metrics import OVERALL
    bench = Benchmark(args.benchmark, scene_source="file")
    cfg = EvalConfig(num_envs=args.num_envs, episodes_per_scene=args.episodes_per_scene, width=args.width,
                     height=args.width, keep_trajectories=False)
    ev = Evaluator(bench, cfg)
    print(f"benchmark {bench.name}: {len(ev.queue)} episodes ({args.episodes_per_scene}/scene), N = "
          f"{min(args.num_envs, len(ev.queue))}, {args.width}x{args.width} px, {args.repeats} repeat(s)")
    print(f"{'agent':<42}{'episodes/min':>14}{'env-steps/s':>13}{'SR %':>7}{'SPL %':>7}{'wall s':>8}"
          f"{'agent s':>9}{'env s':>7}")
    for name in args.agents.split(","):
        epm, sps, walls = [], [], []
        res = None
        for _ in range(args.repeats):
            agent = _agent(name, bench.manifest)
            t = time.perf_counter()
            res = ev.run(agent, progress=False)
            walls.append(time.perf_counter() - t)
            epm.append(res.meta["episodes_per_minute"])
            sps.append(res.meta["env_steps_per_second"])
        o = res.summary()[OVERALL]
        print(f"{res.agent:<42}{statistics.median(epm):>14.1f}{statistics.median(sps):>13.0f}"
              f"{100 * o['success'].mean:>7.1f}{100 * o['spl'].mean:>7.1f}{statistics.median(walls):>8.1f}"
              f"{res.meta['agent_seconds']:>9.1f}{res.meta['env_seconds']:>7.1f}")
    ev.close()


if __name__ == "__main__":
    main()
