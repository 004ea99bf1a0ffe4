"""Evaluation in worker processes: shards partition the episodes, merged records equal a
one-process evaluation for batch-independent agents, worker failures surface clearly."""

from __future__ import annotations

import pytest

from navol.bench.evaluator import EvalConfig, Evaluator, evaluate
from navol.bench.registry import make_agent
from navol.bench.workers import _envs_per_worker, evaluate_in_workers, merge_shards, worker_threads
from navol.errors import InputError
from tests.bench.test_eval_fast import bench  # noqa: F401 - the tiny two-room benchmark fixture

CFG = EvalConfig(num_envs=3, keep_trajectories=True, max_seconds=12.0)


def _key(r):
    return (r.scene, r.episode_id)


def test_shards_partition_the_evaluation_order(bench):
    full = [_key(q["info"]) for q in Evaluator(bench, CFG).queue]
    parts = [[_key(q["info"]) for q in Evaluator(bench, CFG, shard=(k, 3)).queue] for k in range(3)]
    assert sorted(sum(parts, [])) == sorted(full) and sum(len(p) for p in parts) == len(full)
    assert parts[0] == full[0::3] and parts[2] == full[2::3]  # interleaved, so scenes mix in every shard
    for bad in [(3, 3), (-1, 2), (0, 0)]:
        with pytest.raises(InputError, match="shard"):
            Evaluator(bench, CFG, shard=bad)


def test_split_of_envs_and_threads():
    assert _envs_per_worker(64, 2) == [32, 32] and _envs_per_worker(5, 3) == [2, 2, 1]
    assert worker_threads(2, cores=2) == 1 and worker_threads(3, cores=16) == 5 and worker_threads(4, cores=2) == 1


def test_merged_shards_equal_one_process(bench):
    specs = ["straight", "oracle"]
    one = [evaluate(make_agent(s, bench.manifest), bench, CFG) for s in specs]
    shards = []
    for k in range(2):
        with Evaluator(bench, CFG, shard=(k, 2)) as ev:
            shards.append(ev.run_many([make_agent(s, bench.manifest) for s in specs], progress=False))
    for i, ref in enumerate(one):
        merged = merge_shards([shards[0][i], shards[1][i]], CFG, Evaluator(bench, CFG).scene_names)
        assert merged.records == ref.records
        assert merged.meta["workers"] == 2 and merged.meta["episodes"] == len(ref.records)
        assert merged.meta["env_steps"] == shards[0][i].meta["env_steps"] + shards[1][i].meta["env_steps"]
        assert 0.0 <= merged.meta["idle_env_fraction"] < 1.0
    with pytest.raises(InputError, match="different agents"):
        merge_shards([shards[0][0], shards[1][1]], CFG, ["two-rooms"])


def test_worker_processes_give_the_one_process_records(bench):
    specs = ["straight", "reactive"]
    ref = [evaluate(make_agent(s, bench.manifest), bench, CFG) for s in specs]
    got = evaluate_in_workers(bench.root, specs, None, CFG, workers=2, scene_source="file", progress=False)
    assert [r.agent for r in got] == [r.agent for r in ref]
    for g, r in zip(got, ref):
        assert g.records == r.records
        assert g.meta["workers"] == 2 and g.meta["num_envs_per_worker"] == [2, 1]
        assert g.meta["eval"]["num_envs"] == 3  # the caller's config, not a worker's


def test_bad_agent_spec_fails_before_any_worker_starts(bench):
    with pytest.raises(InputError, match="agent"):
        evaluate_in_workers(bench.root, ["no-such-agent"], None, CFG, workers=2, progress=False)


def test_a_failing_worker_is_reported(bench, tmp_path, monkeypatch):
    """A checkpoint that loads in the parent but is gone when the workers build their agents."""
    import shutil

    import navol.bench.registry as registry
    from navol.policy.checkpoint import save_checkpoint
    from navol.policy.policy import NavPolicy

    ckpt = save_checkpoint(tmp_path / "p", NavPolicy())
    orig = registry.make_agent

    def make_then_remove(spec, manifest, seed=0):
        agent = orig(spec, manifest, seed)
        shutil.rmtree(ckpt)  # only the parent runs this patched builder; spawned workers use the real one
        return agent

    monkeypatch.setattr(registry, "make_agent", make_then_remove)
    with pytest.raises((InputError, RuntimeError), match="eval worker"):
        evaluate_in_workers(bench.root, [f"policy:{ckpt}"], None, CFG, workers=2, progress=False)
