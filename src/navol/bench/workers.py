"""Evaluation spread over worker processes, each running a shard of the episodes.

One evaluation process leaves cores idle: a policy's small matrix products scale poorly
over torch threads, and the env step and the policy wait for each other. With ``W``
workers, :func:`evaluate_in_workers` starts W processes (spawned, so no OpenMP or
renderer thread state is forked), each with ``cores // W`` torch and renderer threads and
``num_envs / W`` envs, gives worker k every W-th episode of the evaluation order from the
k-th (scenes interleaved, so the shards cost about the same) and merges the shards'
records into one :class:`~navol.bench.records.ResultSet` per agent.

Agents are given as specs (as for ``navol bench eval --agent``) and built in every worker.
An agent whose action for one env does not depend on the other envs of its batch (oracle,
straight, reactive) gets the records of a one-process evaluation. A policy draws its
sampling noise for the whole batch, so its records depend on which episodes share a batch:
the same distribution as with one process, not the same bits.

The merged ``meta`` adds ``workers``, ``worker_wall_seconds`` and ``num_envs_per_worker``;
its ``wall_seconds`` is the slowest worker's (workers run each agent at the same time), and
its agent/env seconds are summed over workers (process-seconds).
"""

from __future__ import annotations

import dataclasses
import logging
import os
import queue as queue_mod
import time
import traceback
from typing import Any, Sequence

from navol.bench.evaluator import EvalConfig, Evaluator
from navol.bench.records import ResultSet
from navol.config import to_dict
from navol.errors import ConfigError, InputError

__all__ = ["evaluate_in_workers", "merge_shards", "worker_threads"]

logger = logging.getLogger(__name__)

_ERRORS = {"InputError": InputError, "ConfigError": ConfigError}


def worker_threads(workers: int, cores: int | None = None) -> int:
    """Torch and renderer threads of each of ``workers`` processes on ``cores`` (default: all)."""
    return max(1, (cores or os.cpu_count() or 1) // max(1, workers))


def _envs_per_worker(num_envs: int, workers: int) -> list[int]:
    return [num_envs // workers + (1 if k < num_envs % workers else 0) for k in range(workers)]


def _work(k: int, w: int, root: str, scene_source: str, specs: list[str], names: list[str], cfg: EvalConfig,
          threads: int, out) -> None:
    """Worker k of w: evaluate every agent on shard k; posts episode ticks, then its results."""
    os.environ["OMP_NUM_THREADS"] = str(threads)
    try:
        import torch

        torch.set_num_threads(threads)
        from navol.bench.benchmark import Benchmark
        from navol.bench.registry import make_agent

        bench = Benchmark(root, scene_source=scene_source)
        agents = [make_agent(s, bench.manifest, cfg.seed) for s in specs]
        with Evaluator(bench, cfg, shard=(k, w)) as ev:
            res = ev.run_many(agents, names, progress=False, on_episode=lambda i: out.put(("episode", k, i)))
        out.put(("result", k, res))
    except BaseException as e:  # noqa: BLE001 - every failure must reach the parent
        out.put(("error", k, (type(e).__name__, str(e), traceback.format_exc())))


def merge_shards(parts: Sequence[ResultSet], cfg: EvalConfig, scene_order: Sequence[str]) -> ResultSet:
    """One agent's shard results -> its ResultSet over all episodes (records in evaluation
    order: ``scene_order``, then episode id; throughput as described in the module doc)."""
    if not parts:
        raise InputError("merge_shards: no shard results")
    labels = {p.agent for p in parts}
    if len(labels) != 1:
        raise InputError(f"merge_shards: shards of different agents {sorted(labels)}")
    order = {s: i for i, s in enumerate(scene_order)}
    records = sorted((r for p in parts for r in p.records), key=lambda r: (order[r.scene], r.episode_id))
    metas = [p.meta for p in parts]
    steps = sum(int(m["env_steps"]) for m in metas)
    wall = max(float(m["wall_seconds"]) for m in metas)
    slots = sum(int(m["batches"]) * int(m["num_envs"]) for m in metas)
    meta = dict(metas[0])
    meta.update({"eval": to_dict(cfg), "workers": len(parts), "num_envs": sum(int(m["num_envs"]) for m in metas),
                 "num_envs_per_worker": [int(m["num_envs"]) for m in metas], "episodes": len(records),
                 "env_steps": steps, "wall_seconds": wall, "worker_wall_seconds": [float(m["wall_seconds"]) for m in metas],
                 "episodes_per_minute": 60.0 * len(records) / wall, "env_steps_per_second": steps / wall,
                 "setup_seconds": max(float(m["setup_seconds"]) for m in metas),
                 "agent_seconds": sum(float(m["agent_seconds"]) for m in metas),
                 "env_seconds": sum(float(m["env_seconds"]) for m in metas),
                 "batches": sum(int(m["batches"]) for m in metas), "idle_env_fraction": 1.0 - steps / max(1, slots)})
    return ResultSet(parts[0].agent, parts[0].benchmark, records, meta)


def _raise_worker_error(k: int, err: tuple[str, str, str]) -> None:
    name, message, tb = err
    if name in _ERRORS:
        raise _ERRORS[name](f"eval worker {k}: {message}")
    raise RuntimeError(f"eval worker {k} failed with {name}: {message}\n--- worker traceback ---\n{tb}")


def _collect(procs: list, out, w: int, bars: list) -> dict[int, list[ResultSet]]:
    results: dict[int, list[ResultSet]] = {}
    while len(results) < w:
        try:
            kind, k, payload = out.get(timeout=1.0)
        except queue_mod.Empty:
            for k, p in enumerate(procs):
                if k not in results and not p.is_alive() and out.empty():
                    raise RuntimeError(f"eval worker {k} exited (code {p.exitcode}) without results")
            continue
        if kind == "episode":
            bars[payload].update(1)
        elif kind == "result":
            results[k] = payload
        else:
            _raise_worker_error(k, payload)
    return results


def evaluate_in_workers(root: str | os.PathLike, specs: Sequence[str], names: Sequence[str | None] | None,
                        cfg: EvalConfig, workers: int, scene_source: str = "spec",
                        progress: bool = True) -> list[ResultSet]:
    """Evaluate the agents ``specs`` on the benchmark at ``root`` in ``workers`` processes;
    ``cfg.num_envs`` envs in all. Returns one merged ResultSet per spec, in order."""
    import multiprocessing as mp

    from tqdm import tqdm

    from navol.bench.benchmark import Benchmark
    from navol.bench.registry import make_agent

    specs = list(specs)
    names = list(names) if names is not None else [None] * len(specs)
    if len(names) != len(specs):
        raise InputError(f"eval: {len(names)} names for {len(specs)} agents")
    bench = Benchmark(root, scene_source=scene_source)
    agents = [make_agent(s, bench.manifest, cfg.seed) for s in specs]  # bad specs fail here, before any spawn
    labels = [nm or getattr(a, "name", type(a).__name__) for a, nm in zip(agents, names)]
    del agents
    full = Evaluator(bench, cfg)
    total = len(full.queue)
    if total == 0:
        raise InputError("eval: no episodes selected")
    w = max(1, min(int(workers), total, cfg.num_envs))
    if w < workers:
        logger.warning("eval: %d workers for %d episodes and %d envs; using %d", workers, total, cfg.num_envs, w)
    threads = worker_threads(w)
    ctx = mp.get_context("spawn")
    out = ctx.Queue()
    procs = []
    for k, n in enumerate(_envs_per_worker(cfg.num_envs, w)):
        wcfg = dataclasses.replace(cfg, num_envs=n, render_threads=cfg.render_threads or threads)
        procs.append(ctx.Process(target=_work, args=(k, w, str(bench.root), scene_source, specs, labels, wcfg,
                                                     threads, out), daemon=True, name=f"navol-eval-{k}"))
    bars = [tqdm(total=total, disable=not progress, desc=f"eval {lb} ({w} workers)", position=i)
            for i, lb in enumerate(labels)]
    t0 = time.perf_counter()
    try:
        for p in procs:
            p.start()
        results = _collect(procs, out, w, bars)
    finally:
        for b in bars:
            b.close()
        for p in procs:
            if p.is_alive():
                p.terminate()
            p.join(timeout=10)
        out.close()
        out.join_thread()
    logger.info("eval: %d agents x %d episodes in %d workers (%d threads each) in %.1f s", len(specs), total, w,
                threads, time.perf_counter() - t0)
    return [merge_shards([results[k][i] for k in range(w)], cfg, full.scene_names) for i in range(len(specs))]
