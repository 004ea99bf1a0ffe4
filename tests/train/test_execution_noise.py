"""DART-style execution noise: executed trajectories are perturbed, labels stay the expert's."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from navol.errors import ConfigError
from navol.train.collect import collect_dataset
from navol.train.config import CollectConfig, SceneSetConfig
from navol.train.dataset import ExpertDataset
from navol.train.execution_noise import ExecutionNoise, ExecutionNoiseConfig, rotate_trajectories
from tests.train.fake_env import PointEnv, straight_label


def test_rotation_is_rigid_and_turns_heading():
    traj = np.zeros((2, 24, 3), np.float32)
    traj[:, :, 0] = np.arange(1, 25) * 0.25
    out = rotate_trajectories(traj, np.array([math.pi / 2, 0.0]))
    assert np.allclose(out[0, :, 0], 0, atol=1e-6) and np.allclose(out[0, :, 1], traj[0, :, 0], atol=1e-6)
    assert np.allclose(out[0, :, 2], math.pi / 2) and np.allclose(out[1], traj[1])
    assert np.allclose(np.linalg.norm(out[..., :2], axis=-1), np.linalg.norm(traj[..., :2], axis=-1), atol=1e-6)


def test_offsets_are_held_bounded_and_sometimes_clean():
    cfg = ExecutionNoiseConfig(max_deg=30.0, clean_prob=0.3, hold_min=3, hold_max=5)
    noise = ExecutionNoise(cfg, 200, np.random.default_rng(0))
    noise.reset(np.ones(200, bool))
    traj = np.zeros((200, 24, 3), np.float32)
    thetas = []
    for _ in range(12):
        noise.apply(traj)
        thetas.append(noise.theta.copy())
    th = np.array(thetas)
    assert np.abs(th).max() <= math.radians(30) + 1e-9
    assert 0.15 < (th == 0).mean() < 0.45
    assert (np.diff(th, axis=0) == 0).mean() > 0.6  # held over several steps
    off = ExecutionNoise(ExecutionNoiseConfig(), 3, np.random.default_rng(0))
    assert np.array_equal(off.apply(traj[:3]), traj[:3])


def test_bad_noise_config_names_the_field():
    with pytest.raises(ConfigError, match="max_deg"):
        ExecutionNoiseConfig(max_deg=-1)
    with pytest.raises(ConfigError, match="hold_max"):
        ExecutionNoiseConfig(hold_min=5, hold_max=2)


class _PoseEnv(PointEnv):
    """PointEnv with the NavEnv bits the collector reads (robot poses)."""

    @property
    def robot(self):
        return SimpleNamespace(poses=self.poses)


def test_noisy_collection_keeps_the_expert_label_of_the_visited_state(tmp_path):
    env = _PoseEnv(4, size=16, max_steps=50)
    cfg = CollectConfig(num_envs=4, num_steps=30, num_negatives=0, segment_steps=100,
                        noise=ExecutionNoiseConfig(max_deg=60.0, clean_prob=0.0),
                        scenes=SceneSetConfig(num_scenes=1, scenes_per_build=1))
    collect_dataset(cfg, lambda scenes, n: env, tmp_path / "d", env_info=lambda e: {},
                    make_scenes=lambda specs: [SimpleNamespace(content_hash=lambda: "x")], progress=False)
    a = ExpertDataset.open(tmp_path / "d").arrays
    poses = np.concatenate(env.pose_log[:30])
    goals = np.concatenate(env.goal_log[:30])
    # each stored label is the clean expert plan from the stored (visited) pose
    assert np.allclose(a["pose"], poses.astype(np.float32), atol=1e-5)
    assert np.allclose(a["expert"], straight_label(poses, goals), atol=1e-5)
    # ... while what was executed is the label rotated by the recorded offset
    executed = np.concatenate(env.executed[:30])
    assert np.abs(a["exec_offset"]).max() > 0.1
    assert np.allclose(executed, rotate_trajectories(a["expert"], a["exec_offset"].astype(np.float64)), atol=1e-4)
