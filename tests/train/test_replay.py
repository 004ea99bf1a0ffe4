"""Replay of offline data in the online loop (OnlineConfig.replay_data): DAgger-style aggregation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from navol.errors import ConfigError
from navol.train.collect import collect_fields
from navol.train.config import OnlineConfig
from navol.train.dataset import ShardWriter
from navol.train.storage import Minibatch


def _dataset(path, n=40, size=32):
    rng = np.random.default_rng(0)
    w = ShardWriter(path, collect_fields(size, size, 24, 2), shard_size=64)
    expert = np.cumsum(np.full((n, 24, 3), 0.1), axis=1).astype(np.float32)
    w.add({"rgb": rng.integers(0, 255, (n, size, size, 3)).astype(np.uint8),
           "depth": rng.uniform(0.5, 4, (n, size, size)).astype(np.float32), "goal": rng.normal(size=(n, 2)),
           "expert": expert, "valid": np.ones(n, bool), "safety": np.full(n, -7.0), "neg_trajs": np.stack([expert] * 2, 1),
           "neg_safety": np.full((n, 2), -9.0), "pose": np.zeros((n, 3)), "env": np.arange(n), "episode": np.arange(n),
           "step": np.zeros(n), "exec_offset": np.zeros(n)})
    w.close({})


def test_minibatch_cat_fills_missing_critic_trajectories_with_the_expert():
    def mb(b, ct):
        return Minibatch(torch.zeros(b, 2, 4), torch.zeros(b, 2), torch.full((b, 24, 3), float(b)), torch.zeros(b),
                         torch.ones(b, dtype=torch.bool), torch.zeros(b, dtype=torch.bool),
                         critic_trajs=torch.full((b, 24, 3), -1.0) if ct else None)
    out = mb(2, False).cat(mb(3, True))
    assert out.tokens.shape[0] == 5 and out.rgb_frames is None
    assert torch.equal(out.critic_trajs[:2], out.expert[:2]) and (out.critic_trajs[2:] == -1).all()
    assert mb(2, False).cat(mb(1, False)).critic_trajs is None


def test_every_update_minibatch_carries_the_replayed_share(tmp_path):
    from tests.train.test_online_loop import _trainer
    _dataset(tmp_path / "d")
    tr, _ = _trainer(replay_data=str(tmp_path / "d"), replay_fraction=0.5)
    seen = []
    step = tr.learner.step
    tr.learner.step = lambda batch, generator=None: (seen.append(batch), step(batch, generator))[1]
    tr.run_iteration()
    assert seen and all(b.tokens.shape[0] == 12 for b in seen)  # 6 rollout entries + 6 replayed
    assert all((b.safety[6:] <= -7).all() for b in seen)  # the replayed half: dataset labels / negatives


def test_replay_needs_the_frozen_encoder():
    with pytest.raises(ConfigError, match="replay_data"):
        OnlineConfig(replay_data="x", finetune_encoder=True)
    with pytest.raises(ConfigError, match="replay_fraction"):
        OnlineConfig(replay_fraction=1.0)
