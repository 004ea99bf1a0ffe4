"""PolicyService's staged planning equals NavPolicy.plan; sessions keep separate memories."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from navol.errors import InputError
from navol.serve.service import PlanInput, PolicyService, ServiceConfig, SessionError

from .conftest import frames


@pytest.mark.parametrize("stop_threshold", [-3.0, 1e6])
def test_staged_plan_matches_policy_plan(service, stop_threshold):
    pol = service.policy
    svc = PolicyService(pol, ServiceConfig(num_samples=5, sampler="ddim", steps=4, torch_threads=0, stop_rule="turn"))
    rgb, depth = frames(2, seed=3)
    goal = np.array([[1.5, 0.2], [0.3, -2.0]], np.float32)
    svc.reset_session("s", 2)
    for k in range(2):  # the second call sees one frame of memory
        out = svc.plan("s", PlanInput(rgb, depth, "point", goal, seed=7 + k, stop_threshold=stop_threshold))
    pol.reset()
    obs = {"rgb": rgb, "depth": depth, "goal": goal}
    pol.plan(obs, num_samples=5, generator=torch.Generator().manual_seed(7), sampler="ddim", steps=4,
             stop_threshold=stop_threshold, stop_rule="turn")
    ref = pol.plan(obs, num_samples=5, generator=torch.Generator().manual_seed(8), sampler="ddim", steps=4,
                   stop_threshold=stop_threshold, stop_rule="turn")
    pol.reset()
    np.testing.assert_allclose(out.candidates, ref.candidates.numpy(), atol=1e-5)
    np.testing.assert_allclose(out.values, ref.values.numpy(), atol=1e-4)
    np.testing.assert_allclose(out.trajectory, ref.trajectory.numpy(), atol=1e-5)
    assert np.array_equal(out.best, ref.best.numpy()) and np.array_equal(out.stopped, ref.stopped.numpy())
    assert out.stopped.all() == (stop_threshold > 1e5)
    assert set(out.timings_ms) == {"encode", "sample", "rank", "queue"}


def test_sessions_and_errors(service):
    svc = PolicyService(service.policy, ServiceConfig(num_samples=2, steps=2, max_sessions=2, torch_threads=0))
    rgb, depth = frames(2)
    inp = PlanInput(rgb, depth, "none")
    with pytest.raises(SessionError, match="not initialised"):
        svc.plan("x", inp)
    svc.plan("a", inp, create=True)
    mem_a = svc.session("a").memory.clone()
    svc.plan("b", PlanInput(rgb[::-1].copy(), depth, "none"), create=True)
    assert torch.equal(svc.session("a").memory, mem_a)
    with pytest.raises(SessionError, match="batch_size 2"):
        svc.plan("a", PlanInput(rgb[:1], depth[:1], "none"), create=True)
    svc.plan("a", PlanInput(rgb[:1], depth[:1], "none", reset=np.array([True])), create=True)  # full reset: new B
    assert svc.session("a").batch_size == 1
    svc.plan("c", inp, create=True)  # beyond max_sessions: the least recently used ("b") goes
    assert svc.session("b") is None and svc.session("a") is not None
    with pytest.raises(InputError, match="steps"):
        svc.plan("c", PlanInput(rgb, depth, "none", steps=99))
    with pytest.raises(InputError, match="sampler"):
        svc.plan("c", PlanInput(rgb, depth, "none", sampler="euler"))


def test_default_stop_rule_is_the_checkpoints(service):
    """cpu-small checkpoints carry stop_rule 'none' (their critic is not on NavDP's -3 scale): by default the
    native endpoint does not turn in place below the threshold; 'turn' does."""
    pol = service.policy
    assert pol.cfg.inference.stop_rule == "none"
    rgb, depth = frames(1, seed=5)
    goal = np.array([[2.0, 0.0]], np.float32)
    outs = {}
    for rule in ("checkpoint", "turn"):
        svc = PolicyService(pol, ServiceConfig(num_samples=3, steps=2, torch_threads=0, stop_rule=rule))
        svc.reset_session("s", 1)
        outs[rule] = svc.plan("s", PlanInput(rgb, depth, "point", goal, seed=1, stop_threshold=1e6))
    assert not outs["checkpoint"].stopped.any() and outs["turn"].stopped.all()


def test_batched_plans_equal_single_request_plans(service):
    """Sessions planned together in one batched call get the plans they get alone (same noise per session)."""
    import threading

    pol = service.policy
    cfg = dict(num_samples=4, sampler="ddpm", steps=3, torch_threads=0, max_sessions=8)
    together = PolicyService(pol, ServiceConfig(batch_window_ms=300.0, **cfg))
    alone = PolicyService(pol, ServiceConfig(batch_window_ms=0.0, **cfg))
    names = ["r0", "r1", "r2"]
    inputs = {n: [PlanInput(*frames(1 + k % 2, seed=10 * k + t), "point",
                            np.full((1 + k % 2, 2), 1.0 + k, np.float32)) for t in range(2)]
              for k, n in enumerate(names)}
    for svc in (together, alone):
        for n in names:
            svc.reset_session(n, 1 + names.index(n) % 2)
    got: dict[str, list] = {n: [] for n in names}
    for t in range(2):  # two rounds: the second plans with each session's own memory and advanced noise
        barrier = threading.Barrier(len(names))

        def client(n):
            barrier.wait()
            got[n].append(together.plan(n, inputs[n][t]))
        threads = [threading.Thread(target=client, args=(n,)) for n in names]
        [th.start() for th in threads]
        [th.join() for th in threads]
    assert max(o.batch_envs for outs in got.values() for o in outs) == 4  # all three (1 + 2 + 1 envs) in one call
    for n in names:
        for t in range(2):
            ref = alone.plan(n, inputs[n][t])
            out = got[n][t]
            assert ref.batch_envs == len(inputs[n][t].rgb)
            np.testing.assert_allclose(out.candidates, ref.candidates, atol=1e-5)
            np.testing.assert_allclose(out.values, ref.values, atol=1e-4)
            np.testing.assert_allclose(out.trajectory, ref.trajectory, atol=1e-5)


def test_a_bad_request_in_a_batch_fails_alone(service):
    import threading

    svc = PolicyService(service.policy, ServiceConfig(num_samples=2, steps=2, torch_threads=0, batch_window_ms=300.0))
    svc.reset_session("ok", 1)
    rgb, depth = frames(1)
    errors, outs = [], []
    barrier = threading.Barrier(2)

    def good():
        barrier.wait()
        outs.append(svc.plan("ok", PlanInput(rgb, depth, "none")))

    def bad():
        barrier.wait()
        try:
            svc.plan("never-reset", PlanInput(rgb, depth, "none"))
        except SessionError as e:
            errors.append(e)
    threads = [threading.Thread(target=f) for f in (good, bad)]
    [th.start() for th in threads]
    [th.join() for th in threads]
    assert len(outs) == 1 and outs[0].trajectory.shape == (1, 24, 3) and len(errors) == 1
