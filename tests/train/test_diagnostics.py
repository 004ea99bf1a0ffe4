"""Diagnostics maths on tiny synthetic cases, and the probe on a collector-format dataset."""

from __future__ import annotations

import math

import numpy as np
import torch

from navol.train.diagnostics import DiagnosticsConfig, OpenLoopProbe, first_metre_heading, mean_spearman, near_mask


def _line(heading: float, step: float = 0.25, k: int = 24) -> torch.Tensor:
    s = torch.arange(1, k + 1) * step
    return torch.stack([s * math.cos(heading), s * math.sin(heading), torch.full((k,), heading)], -1)


def test_near_mask_counts_arc_length_not_index():
    m = near_mask(torch.stack([_line(0.0), _line(0.0, step=0.5)]), 1.0)
    assert m[0].sum() == 4 and m[1].sum() == 2
    zero = near_mask(torch.zeros(1, 24, 3), 1.0)
    assert zero.all()  # a trajectory that stays: every waypoint is within 1 m


def test_first_metre_heading_of_bent_and_short_paths():
    bent = _line(0.0)
    bent[4:, :2] = bent[3, :2] + (_line(math.pi / 2)[: 20, :2])  # 1 m straight, then left
    h = first_metre_heading(torch.stack([_line(0.7), bent, _line(-2.0, step=0.01)]), 1.0)
    assert abs(float(h[0]) - 0.7) < 1e-5
    assert abs(float(h[1])) < 1e-5  # the waypoint at 1 m is still on the straight part
    assert abs(float(h[2]) + 2.0) < 1e-5  # shorter than 1 m: heading of the last waypoint


def test_mean_spearman_signs_and_skips_constant_rows():
    truth = np.array([[1, 2, 3, 4], [4, 3, 2, 1], [0, 0, 0, 0.0]])
    assert math.isclose(mean_spearman(truth * 2 + 1, truth), 1.0)
    assert math.isclose(mean_spearman(-truth, truth), -1.0)
    assert math.isnan(mean_spearman(np.zeros((1, 4)), truth[:1]))


class _OracleLike(torch.nn.Module):
    """Samples the expert path towards the goal direction; critic = trajectory length."""

    training = False

    def __init__(self, follow_goal: bool):
        super().__init__()
        self.follow_goal = follow_goal

    def encode_sequence(self, frames, depth):
        return torch.zeros(frames.shape[0], 1, 1)

    def sample(self, tok, goal, s, generator=None):
        h = torch.atan2(goal[:, 1], goal[:, 0]) if self.follow_goal else torch.zeros(len(goal))
        return torch.stack([_line(float(x)) for x in h])[:, None]

    def critic(self, tok, trajs):
        return trajs[..., -1, :2].norm(dim=-1)


def test_probe_reports_goal_sensitivity_and_open_loop_error(tmp_path):
    from navol.train.collect import collect_fields
    from navol.train.dataset import ExpertDataset, ShardWriter
    n = 8
    goal = np.c_[np.full(n, 3.0), np.linspace(-3, 3, n)].astype(np.float32)
    expert = torch.stack([_line(float(math.atan2(g[1], g[0]))) for g in goal]).numpy()
    neg = np.stack([expert[:, None, :, :] * s for s in (0.5, 0.25)], 1)[:, :, 0]
    arrays = {"rgb": np.zeros((n, 8, 8, 3), np.uint8), "depth": np.ones((n, 8, 8), np.float32), "goal": goal,
              "expert": expert, "valid": np.ones(n, bool), "safety": np.full(n, -1.0, np.float32),
              "neg_trajs": neg.astype(np.float32), "neg_safety": np.tile([-2.0, -3.0], (n, 1)).astype(np.float32),
              "env": np.arange(n), "episode": np.arange(n), "step": np.zeros(n, np.int32),
              "pose": np.zeros((n, 3), np.float32), "exec_offset": np.zeros(n, np.float32)}
    w = ShardWriter(tmp_path / "d", collect_fields(8, 8, 24, 2), shard_size=16)
    w.add(arrays)
    w.close({})
    data = ExpertDataset.open(tmp_path / "d")
    probe = OpenLoopProbe(data, DiagnosticsConfig(num_states=n), memory_size=2)
    good = probe.evaluate(_OracleLike(True))
    blind = probe.evaluate(_OracleLike(False))
    assert good["diag/ade_near"] < 1e-5 and good["diag/heading_err_near"] < 1e-5
    assert blind["diag/ade_near"] > 0.1 and blind["diag/goal_sensitivity"] == 0.0
    side = np.abs(np.arctan2(goal[:, 1], goal[:, 0])) > 0.3
    assert math.isclose(good["diag/goal_sensitivity"], float(np.mean(2 * np.abs(np.arctan2(goal[side, 1], 3.0)))),
                        rel_tol=1e-4)
    assert math.isclose(good["diag/critic_spearman"], 1.0)  # longer candidates were the safer ones here


def _episode_env(n):
    from tests.train.fake_env import PointEnv
    return PointEnv(n, size=32, max_steps=6)


def test_closed_loop_validation_is_repeatable_and_keeps_the_rollout_memory():
    from navol.train.diagnostics import closed_loop_validation
    from navol.train.policy_init import build_policy
    torch.manual_seed(0)
    policy = build_policy("cpu-small", image_size=32)
    obs, _ = _episode_env(3).reset(0)
    policy.encode(obs)  # a rollout in progress holds 3 envs of memory
    before = policy.memory.buffer.clone()
    cfg = DiagnosticsConfig(val_envs=5, val_samples=3, val_seed=4)
    safety = lambda env, trajs: -np.abs(trajs[..., 1]).max(axis=-1)  # noqa: E731
    a = closed_loop_validation(policy, _episode_env, cfg, safety)
    b = closed_loop_validation(policy, _episode_env, cfg, safety)
    assert a == b
    assert set(a) == {"val/success", "val/spl", "val/collisions", "val/stuck", "val/critic_spearman"}
    assert 0.0 <= a["val/success"] <= 1.0 and -1.0 <= a["val/critic_spearman"] <= 1.0
    assert torch.equal(policy.memory.buffer, before)


def test_online_run_logs_diag_and_val_metrics(tmp_path):
    import json
    from tests.train.test_online_loop import _trainer
    test_probe_reports_goal_sensitivity_and_open_loop_error(tmp_path)  # writes tmp_path / "d"
    diag = DiagnosticsConfig(data=str(tmp_path / "d"), every=1, val_every=2, val_envs=2, val_samples=2)
    tr, _ = _trainer(tmp_path / "run", diag=diag)
    tr.run()
    rows = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert all("diag/ade_near" in r for r in rows)
    assert rows[0]["step"] == 0 and "val/success" in rows[0]  # the starting point is measured too
    assert "val/success" in rows[-1] and "val/success" not in rows[1]
