"""2-process DDP on CPU (gloo): one update on fixed data gives identical parameters on both ranks,
equal within tolerance to a 1-process update on the same data."""

import os
import tempfile

import pytest
import torch
import torch.multiprocessing as mp

from navol.train.distributed import DistContext, all_reduce_mean, init_distributed, shard, shutdown
from navol.train.learner import Learner, LearnerConfig
from navol.train.storage import RolloutStorage, StorageSpec
from tests.train.helpers import LinearPolicy, fixed_data

T, N_TOTAL = 4, 8   # 32 samples; each of 2 ranks owns 4 envs


def _storage(env_ids):
    tokens, goal, expert, safety, valid = fixed_data(T * N_TOTAL)
    shape = lambda x: x.view(T, N_TOTAL, *x.shape[1:])[:, env_ids]
    st = RolloutStorage(StorageSpec(T, len(env_ids), (8,), horizon=4))
    for t in range(T):
        st.add(shape(tokens)[t], shape(goal)[t], shape(expert)[t], shape(safety)[t], shape(valid)[t],
               torch.zeros(len(env_ids), dtype=torch.bool))
    return st


def _update(ctx, env_ids, seed_model):
    torch.manual_seed(123 + ctx.rank)  # ranks start different: DDP must broadcast rank 0's weights
    policy = LinearPolicy(seed=seed_model + ctx.rank)
    learner = Learner(policy, LearnerConfig(lr=1e-2, max_grad_norm=0.5), ctx)
    # one epoch, one global minibatch of all data: the same math in 1 and 2 processes
    metrics = learner.update(_storage(env_ids), batch_size=T * N_TOTAL, epochs=1,
                             generator=torch.Generator().manual_seed(0))
    metrics2 = learner.update(_storage(env_ids), batch_size=T * N_TOTAL, epochs=1)
    return policy, metrics, metrics2


def _worker(rank, world, init_file, out_dir):
    env = {"RANK": str(rank), "WORLD_SIZE": str(world), "LOCAL_RANK": str(rank)}
    ctx = init_distributed("cpu", env=env, init_method=f"file://{init_file}")
    torch.set_num_threads(1)
    env_ids = shard(list(range(N_TOTAL)), ctx)
    policy, m1, _ = _update(ctx, env_ids, seed_model=0)
    red = all_reduce_mean({"rank": float(rank)}, ctx)
    # the real NavPolicy (diffusion noise, frozen encoder, unused goal encoders) with different data per rank
    from navol.train.policy_init import build_policy
    from tests.train.test_learner import _filled
    torch.manual_seed(rank)
    nav = build_policy("cpu-small")
    Learner(nav, LearnerConfig(lr=1e-3), ctx).update(_filled(nav, seed=rank), batch_size=8, epochs=1,
                                                     generator=torch.Generator().manual_seed(rank),
                                                     noise_generator=torch.Generator().manual_seed(rank))
    torch.save({"params": {k: v.detach().clone() for k, v in policy.state_dict().items()},
                "nav": {k: v.detach().clone() for k, v in nav.state_dict().items()},
                "metrics": m1, "red": red}, os.path.join(out_dir, f"rank{rank}.pt"))
    shutdown(ctx)


def test_two_process_ddp_matches_one_process():
    with tempfile.TemporaryDirectory() as d:
        init_file = os.path.join(d, "rdzv")
        mp.spawn(_worker, args=(2, init_file, d), nprocs=2, join=True)
        r0 = torch.load(os.path.join(d, "rank0.pt"))
        r1 = torch.load(os.path.join(d, "rank1.pt"))
    single, m_single, _ = _update(DistContext(), list(range(N_TOTAL)), seed_model=0)
    assert r0["red"]["rank"] == pytest.approx(0.5)
    for k, v in single.state_dict().items():
        assert torch.equal(r0["params"][k], r1["params"][k]), k
        torch.testing.assert_close(r0["params"][k], v, rtol=1e-5, atol=1e-6)
    for k, v in r0["nav"].items():
        assert torch.equal(v, r1["nav"][k]), k
    # parameters moved (the test would pass trivially otherwise)
    assert not torch.allclose(LinearPolicy(seed=0).actor.weight, single.actor.weight)
    assert r0["metrics"]["samples"] == m_single["samples"] == T * N_TOTAL
    assert r0["metrics"]["loss"] == pytest.approx(m_single["loss"], rel=1e-5)


def test_shard_is_disjoint_and_complete():
    items = list(range(10))
    shares = [shard(items, DistContext(rank=r, world_size=3)) for r in range(3)]
    assert sorted(sum(shares, [])) == items
    assert all(set(a).isdisjoint(b) for i, a in enumerate(shares) for b in shares[i + 1:])
    with pytest.raises(ValueError, match="num_scenes"):
        shard([1], DistContext(rank=0, world_size=2))


def test_render_threads_share_the_cores_between_local_ranks():
    from navol.train.env_setup import render_threads

    assert render_threads(3, {"LOCAL_WORLD_SIZE": "4"}, cores=16) == 3  # an explicit count is kept
    assert render_threads(0, {}, cores=16) == 0  # one process: all cores (the renderer's own default)
    assert render_threads(0, {"LOCAL_WORLD_SIZE": "1"}, cores=16) == 0
    assert render_threads(0, {"LOCAL_WORLD_SIZE": "2"}, cores=2) == 1
    assert render_threads(0, {"LOCAL_WORLD_SIZE": "4"}, cores=16) == 4
    assert render_threads(0, {"LOCAL_WORLD_SIZE": "8"}, cores=2) == 1
