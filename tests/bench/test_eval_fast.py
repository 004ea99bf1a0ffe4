"""The fast evaluation paths give the records of the reference paths.

* non-privileged agents run without expert labels, goal fields or per-step geodesic
  distances: same terminations, path lengths and steps as with them;
* several agents on one Evaluator (one env, reset per agent) equal separate evaluations;
* a policy agent's sampler settings are applied and recorded in the result files.
"""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from navol.bench.baselines import OracleAgent, RandomAgent, RandomAgentConfig, StraightToGoalAgent
from navol.bench.benchmark import Benchmark
from navol.bench.build import SceneSource, build_benchmark
from navol.bench.evaluator import EvalConfig, Evaluator, evaluate
from navol.bench.registry import PolicyAgent
from navol.errors import ConfigError, InputError
from navol.policy.policy import InferenceConfig
from tests.bench.test_build_eval import TINY, _two_rooms

CFG = EvalConfig(num_envs=3, keep_trajectories=False, max_seconds=12.0)


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    root = tmp_path_factory.mktemp("fast")
    scene_file = root / "two-rooms.npz"
    _two_rooms().save(scene_file)
    build_benchmark([SceneSource("two-rooms", path=str(scene_file))], root / "b", TINY)
    return Benchmark(root / "b")


def _counting_fields(monkeypatch) -> list:
    from navol.nav.goal_field import GoalField

    calls: list = []
    orig = GoalField.compute.__func__

    def compute(cls, *a, **kw):
        calls.append(a[2] if len(a) > 2 else kw.get("cost", "geodesic"))
        return orig(cls, *a, **kw)

    monkeypatch.setattr(GoalField, "compute", classmethod(compute))
    return calls


@pytest.mark.parametrize("make", [StraightToGoalAgent, lambda: RandomAgent(RandomAgentConfig(seed=4))])
def test_skipping_labels_and_fields_keeps_the_records(bench, make, monkeypatch):
    ref = evaluate(make(), bench, EvalConfig(num_envs=3, keep_trajectories=False, max_seconds=12.0, always_label=True))
    calls = _counting_fields(monkeypatch)
    fast = evaluate(make(), bench, CFG)
    assert calls == []  # no goal field built at all: L comes from the manifest
    assert not fast.meta["expert_labels"] and ref.meta["expert_labels"]
    assert [r.termination for r in fast.records] == [r.termination for r in ref.records]
    np.testing.assert_allclose([r.path_length for r in fast.records], [r.path_length for r in ref.records],
                               atol=1e-9)
    assert fast.records == ref.records  # every compared field (wall time aside)


def test_oracle_fast_path_keeps_the_records(bench):
    ref = evaluate(OracleAgent(), bench, EvalConfig(num_envs=3, keep_trajectories=False, max_seconds=12.0, always_label=True))
    fast = evaluate(OracleAgent(), bench, CFG)
    assert fast.meta["expert_labels"] and fast.records == ref.records


def test_several_agents_on_one_evaluator_equal_separate_evaluations(bench):
    makers = {"straight-to-goal": StraightToGoalAgent, "oracle": OracleAgent}
    separate = {k: evaluate(m(), bench, CFG) for k, m in makers.items()}
    with Evaluator(bench, CFG) as ev:
        together = ev.run_many([m() for m in makers.values()])
        env = ev._env
        again = ev.run(StraightToGoalAgent())
        assert ev._env is env  # the env (scene stack, BVH, maps) is kept between runs
    assert [r.agent for r in together] == list(makers)
    for res in together:
        assert res.records == separate[res.agent].records
        assert res.meta["episodes_per_minute"] > 0 and res.meta["env_steps_per_second"] > 0
        assert res.meta["agent_seconds"] >= 0 and res.meta["env_seconds"] > 0
        assert 0.0 <= res.meta["idle_env_fraction"] < 1.0
    assert again.records == separate["straight-to-goal"].records


def test_run_many_rejects_duplicate_labels_and_name_counts(bench):
    with Evaluator(bench, CFG) as ev:
        with pytest.raises(InputError, match="unique"):
            ev.run_many([StraightToGoalAgent(), StraightToGoalAgent()])
        with pytest.raises(InputError, match="names"):
            ev.run_many([StraightToGoalAgent()], ["a", "b"])


class _FakePolicy:
    """plan() drives straight at the goal and records the sampler arguments it got."""

    def __init__(self):
        self.cfg = SimpleNamespace(inference=InferenceConfig())
        self.calls: list = []
        self.rows: list = []  # env_ids of each call (None: all envs)

    def plan(self, obs, num_samples=None, generator=None, env_ids=None, **overrides):
        from navol.sim.agent import straight_line

        self.calls.append({"num_samples": num_samples, **overrides})
        self.rows.append(None if env_ids is None else np.asarray(env_ids).tolist())
        g = np.asarray(obs["goal"], np.float64)
        return SimpleNamespace(trajectory=torch.from_numpy(straight_line(g)))


def test_policy_agent_applies_and_records_sampler_settings(bench, tmp_path):
    from navol.bench.records import read_records, write_records

    pol = _FakePolicy()
    agent = PolicyAgent(pol, seed=3, name="fake", num_samples=1, sampler="ddim", steps=4, rank=False)
    assert agent.settings == {"samples": 1, "sampler": "ddim", "steps": 4, "rank": False, "stop_rule": "none",
                              "seed": 3}
    res = evaluate(agent, bench, CFG)
    assert pol.calls and all(c == {"num_samples": 1, "sampler": "ddim", "steps": 4, "rank": False}
                             for c in pol.calls)
    assert res.meta["agent_settings"] == agent.settings
    back = read_records(write_records(tmp_path / "fake.json", res))
    assert back.meta["agent_settings"]["sampler"] == "ddim"
    inf = InferenceConfig()
    assert PolicyAgent(_FakePolicy()).settings == {"samples": inf.num_samples, "sampler": inf.sampler,
                                                   "steps": inf.steps, "rank": inf.rank, "stop_rule": inf.stop_rule,
                                                   "seed": 0}
    with pytest.raises(InputError, match="unknown sampler settings"):
        PolicyAgent(_FakePolicy(), temperature=2.0)
    with pytest.raises(ConfigError, match="sampler"):
        PolicyAgent(_FakePolicy(), sampler="euler")


def test_planning_only_the_active_envs_in_the_tail_keeps_the_records(bench):
    """Once envs have no episode left, a policy plans for the active ones only (idle envs
    stand still): a batch-independent policy gets the records of a full-batch agent."""
    pol = _FakePolicy()
    res = evaluate(PolicyAgent(pol, rank=False), bench, CFG)
    ref = evaluate(StraightToGoalAgent(), bench, CFG)
    assert res.records == ref.records
    subsets = [r for r in pol.rows if r is not None]
    assert subsets and all(0 < len(r) < CFG.num_envs for r in subsets)  # the tail ran on subsets
    assert pol.rows[0] is None  # every env is active at the start


def test_skipping_the_render_of_idle_envs_keeps_the_records(bench, monkeypatch):
    """The evaluator renders only envs that still run an episode; an agent that reads the
    depth images (reactive) gets the records of a full render."""
    from navol.bench.registry import make_agent
    from navol.sim.env import NavEnv

    calls: list = []
    real = NavEnv.render_only

    def spy(self, env_ids):
        calls.append(None if env_ids is None else len(env_ids))
        real(self, env_ids)

    monkeypatch.setattr(NavEnv, "render_only", spy)
    fast = evaluate(make_agent("reactive", bench.manifest), bench, CFG)
    assert any(c is not None and c < CFG.num_envs for c in calls)  # the tail rendered subsets
    monkeypatch.setattr(NavEnv, "render_only", lambda self, env_ids: real(self, None))
    full = evaluate(make_agent("reactive", bench.manifest), bench, CFG)
    assert fast.records == full.records


@pytest.mark.parametrize("make", [OracleAgent, StraightToGoalAgent])
def test_blind_agents_render_nothing_and_keep_the_records(bench, make, monkeypatch):
    """Agents that never look at images (oracle, straight) get none rendered after the first
    observation, and the records of an evaluation that renders every step."""
    from navol.sim.env import NavEnv

    real_render, real_only = NavEnv._render, NavEnv.render_only
    rendered: list[int] = []

    def count(self, cam):
        rgb, depth = real_render(self, cam)
        rendered.append(int((depth > 0).any(axis=(1, 2)).sum()))
        return rgb, depth

    monkeypatch.setattr(NavEnv, "_render", count)
    fast = evaluate(make(), bench, CFG)
    assert rendered[0] > 0 and sum(rendered[1:]) == 0  # the reset's images only
    monkeypatch.setattr(NavEnv, "render_only", lambda self, env_ids: real_only(self, None))
    full = evaluate(make(), bench, CFG)
    assert fast.records == full.records


def test_cli_eval_several_agents(bench, tmp_path, capsys):
    from navol.cli import main

    out = tmp_path / "res"
    assert main(["-q", "bench", "eval", "--agent", "straight", "--agent", "random", "--benchmark",
                 str(bench.root), "--out", str(out), "--num-envs", "2", "--max-seconds", "8"]) == 0
    text = capsys.readouterr().out
    assert "straight-to-goal on" in text and "random on" in text and text.count("episodes/min") == 2
    meta = json.loads((out / "random.json").read_text())["meta"]
    assert meta["num_envs"] == 2 and "env_steps_per_second" in meta
    assert main(["-q", "bench", "eval", "--agent", "straight", "--agent", "random", "--name", "a",
                 "--benchmark", str(bench.root), "--out", str(out)]) == 1
    assert "--name" in capsys.readouterr().err
