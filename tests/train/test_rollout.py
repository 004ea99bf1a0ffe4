"""The rollout worker on its own: a scripted policy on the kinematic env double (no network)."""

import numpy as np
import pytest
import torch

from navol.train.mixer import ExecutionMixer
from navol.train.rollout import RolloutStats, RolloutWorker, labels_from_info
from navol.train.storage import RolloutStorage, StorageSpec
from tests.train.fake_env import K, PointEnv, straight_label

T, N = 5, 3


class ScriptedPolicy:
    """Tokens = the point goal; sample s is the straight line to the goal scaled by SCALES[s];
    the critic prefers the scale closest to 0.5. Records every memory reset."""

    SCALES = (1.0, 0.5, 0.2)

    def __init__(self):
        self.resets: list = []
        self.training = True

    def eval(self):
        self.training = False

    def reset(self, env_ids):
        self.resets.append(None if env_ids is None else sorted(np.asarray(env_ids).tolist()))

    def encode(self, obs):
        return torch.as_tensor(np.asarray(obs["goal"]), dtype=torch.float32)

    def goal_features(self, obs):
        return torch.as_tensor(np.asarray(obs["goal"]), dtype=torch.float32)

    def sample(self, tokens, goal, num_samples, generator=None, **kw):
        line = torch.as_tensor(straight_label(np.zeros((len(goal), 3)), goal.numpy()))
        return torch.stack([line * torch.tensor([s, s, 1.0]) for s in self.SCALES[:num_samples]], 1)

    def critic(self, tokens, trajs):
        reach = trajs[:, :, -1, :2].norm(dim=-1) / trajs[:, :1, -1, :2].norm(dim=-1).clamp(min=1e-9)
        return -(reach - 0.5).abs()


def _worker(rho: float, samples: int = 1, invalid_every: int = 0, max_steps: int = 12, **kw):
    env = PointEnv(N, size=8, max_steps=max_steps, invalid_every=invalid_every)
    storage = RolloutStorage(StorageSpec(num_steps=T, num_envs=N, token_shape=(2,), goal_dim=2, horizon=K))
    mixer = ExecutionMixer(rho, "episode", N, np.random.default_rng(0))
    policy = ScriptedPolicy()
    worker = RolloutWorker(env, policy, storage, mixer, samples=samples, **kw)
    worker.reset(seed=3)
    return worker, env, storage, policy


def test_each_entry_stores_the_label_of_the_state_it_was_observed_in():
    worker, env, st, _ = _worker(rho=1.0)
    stats = worker.collect(T)
    assert st.full and len(st) == T * N and stats.env_steps == T * N
    for t in range(T):
        np.testing.assert_allclose(st.expert[0, t].numpy(), straight_label(env.pose_log[t], env.goal_log[t]),
                                   atol=1e-6)


def test_rho_one_executes_the_policy_and_rho_zero_the_expert():
    worker, env, st, _ = _worker(rho=1.0)
    worker.collect(T)
    assert not st.by_expert.any()
    for t in range(T):  # the policy's single sample: the full straight line
        np.testing.assert_allclose(env.executed[t], straight_label(env.pose_log[t], env.goal_log[t]), atol=1e-5)
    worker, env, st, _ = _worker(rho=0.0, invalid_every=2)
    stats = worker.collect(T)
    valid = st.valid[0].numpy()
    np.testing.assert_array_equal(st.by_expert[0].numpy(), valid)  # invalid labels: the policy drives
    assert stats.expert_steps == int(valid.sum()) and stats.valid_labels == int(valid.sum())
    assert (st.safety[0].numpy()[~valid] == 0).all()  # the env's NaN safety of invalid labels is masked


def test_several_samples_execute_the_one_the_critic_ranks_best():
    worker, env, st, _ = _worker(rho=1.0, samples=3)
    worker.collect(2)
    for t in range(2):
        line = straight_label(env.pose_log[t], env.goal_log[t])
        np.testing.assert_allclose(env.executed[t][..., :2], 0.5 * line[..., :2], atol=1e-5)


def test_finished_episodes_reset_the_policy_memory_and_are_counted():
    worker, env, _, policy = _worker(rho=1.0, max_steps=2)
    assert policy.resets == [None]  # reset(seed) clears every env's memory
    stats = worker.collect(T)
    assert stats.episodes >= N and sum(len(r) for r in policy.resets[1:]) == stats.episodes
    assert set(stats.sums()) >= {"env_steps", "episodes", "successes", "spl", "phase_act", "phase_env"}
    assert not policy.training  # rollouts run the policy in eval mode


def test_critic_on_policy_trains_the_critic_on_the_policy_trajectory_with_its_map_safety():
    def safety(env, trajs):  # (N, S, K, 3) -> (N, S)
        return -np.abs(trajs[..., 0]).max(axis=-1)
    worker, env, st, _ = _worker(rho=1.0, critic_on_policy=1.0, safety_fn=safety,
                                 critic_rng=np.random.default_rng(1))
    worker.collect(T)
    np.testing.assert_allclose(st.critic_trajs[0].numpy(), np.stack(env.executed), atol=1e-6)
    np.testing.assert_allclose(st.safety[0].numpy(), safety(None, np.stack(env.executed)), atol=1e-6)


def test_misuse_raises():
    env = PointEnv(N, size=8)
    st = RolloutStorage(StorageSpec(num_steps=T, num_envs=N, token_shape=(2,), goal_dim=2, horizon=K))
    mixer = ExecutionMixer(1.0, "episode", N, np.random.default_rng(0))
    with pytest.raises(ValueError, match="critic_on_policy"):
        RolloutWorker(env, ScriptedPolicy(), st, mixer, critic_on_policy=0.5)
    with pytest.raises(RuntimeError, match="reset"):
        RolloutWorker(env, ScriptedPolicy(), st, mixer).collect(T)
    assert isinstance(RolloutStats().sums(), dict)


def test_labels_from_info_masks_the_safety_of_invalid_labels():
    info = {"expert": {"waypoints": np.ones((2, K, 3)), "valid": np.array([True, False]),
                       "safety": np.array([-0.5, np.nan])}}
    lab = labels_from_info(info)
    assert lab.waypoints.dtype == torch.float32 and lab.waypoints.shape == (2, K, 3)
    assert lab.safety.tolist() == [-0.5, 0.0] and lab.valid.tolist() == [True, False]


def test_stored_frame_history_is_every_stride_th_frame_as_the_policy_memory_reads_it():
    from types import SimpleNamespace
    w = SimpleNamespace(policy=SimpleNamespace(cfg=SimpleNamespace(memory_stride=2)), _frames=None,
                        storage=SimpleNamespace(spec=SimpleNamespace(obs_shape=(3, 1, 1, 3))))
    for t in range(1, 6):
        frames, _ = RolloutWorker._frame_history(w, {"rgb": np.full((2, 1, 1, 3), t, np.uint8),
                                                     "depth": np.zeros((2, 1, 1), np.float32)})
    assert w._frames.shape == (2, 5, 1, 1, 3)  # the span: (3 - 1) * 2 + 1 steps
    assert frames.shape == (2, 3, 1, 1, 3) and frames[0, :, 0, 0, 0].tolist() == [1, 3, 5]
