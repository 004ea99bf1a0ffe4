"""The online loop's data flow on a kinematic env double (real cpu-small NavPolicy)."""

import dataclasses

import numpy as np
import pytest
import torch

from navol.sim.camera import CameraConfig
from navol.sim.env import NavEnvConfig
from navol.train.config import OnlineConfig, SceneSetConfig
from navol.train.policy_init import build_policy
from navol.train.online import OnlineTrainer
from tests.train.fake_env import PointEnv, straight_label

T, N = 4, 3


def _trainer(tmp_path=None, envs=None, **kw):
    env = dataclasses.replace(NavEnvConfig(), camera=CameraConfig(width=32, height=32))
    cfg = dataclasses.replace(OnlineConfig(), num_envs=N, num_steps=T, epochs=1, batch_size=6, iterations=2,
                              scenes=SceneSetConfig(num_scenes=1), checkpoint_every=1, env=env, **kw)
    torch.manual_seed(0)
    policy = build_policy("cpu-small", finetune_encoder=cfg.finetune_encoder, image_size=32)
    envs = envs if envs is not None else []

    def make_env(scenes, n):
        envs.append(PointEnv(n, size=32, **({"invalid_every": 2} if kw.get("rho") == 0.0 else {})))
        return envs[-1]
    return OnlineTrainer(cfg, policy, make_env, run_dir=tmp_path, make_scenes=lambda specs: specs,
                         progress=False, safety_fn=_safety), envs


def _safety(env, trajs):
    """A stand-in map score: minus the lateral extent of each trajectory (N, S)."""
    return -np.abs(trajs[..., 1]).max(axis=-1)


def _rollout(tr):
    tr._build_env()
    return tr.worker.collect(T)


def test_labels_belong_to_the_observed_state_and_rho0_executes_the_expert():
    tr, envs = _trainer(rho=0.0, critic_on_policy=0.0)
    _rollout(tr)
    env, st = envs[0], tr.storage
    assert len(st) == T * N and st.full
    # recompute every stored label from the pose the observation was taken at (pose_log[t])
    goals = env.goal_log
    for t in range(T):
        lab = straight_label(env.pose_log[t], goals[t])
        valid = st.valid[0, t].numpy()
        np.testing.assert_allclose(st.expert[0, t].numpy()[valid], lab[valid], atol=1e-5)
        assert not np.allclose(lab[valid], straight_label(env.pose_log[t + 1], goals[t + 1])[valid], atol=1e-3)
        assert (~valid).sum() == 2 and (st.safety[0, t].numpy()[~valid] == 0).all()  # NaN safety masked
        # rho = 0: every env with a valid label executed exactly its expert label
        np.testing.assert_array_equal(st.by_expert[0, t].numpy(), valid)
        np.testing.assert_allclose(env.executed[t][valid], st.expert[0, t].numpy()[valid], atol=1e-6)


def test_rho1_executes_only_policy_steps_and_critic_learns_them():
    tr, envs = _trainer(rho=1.0, critic_on_policy=1.0)
    stats = _rollout(tr)
    st, env = tr.storage, envs[0]
    assert not st.by_expert[0].any() and stats.expert_steps == 0
    for t in range(T):
        assert not np.allclose(env.executed[t], st.expert[0, t].numpy(), atol=1e-3)
        # the critic target is the executed (policy) trajectory, scored on the state's map
        np.testing.assert_allclose(st.critic_trajs[0, t].numpy(), env.executed[t], atol=1e-6)
        np.testing.assert_allclose(st.safety[0, t].numpy(), _safety(env, env.executed[t][:, None])[:, 0], atol=1e-6)


def test_iteration_clears_buffer_checkpoints_and_resumes(tmp_path):
    tr, _ = _trainer(tmp_path, rho=0.5)
    scalars = tr.run_iteration()
    assert len(tr.storage) == 0 and tr.iteration == 1
    for k in ("train/loss", "train/actor", "train/critic", "rollout/expert_frac", "rollout/sps",
              "train/samples_per_s", "time/rollout", "time/update"):
        assert k in scalars, k
    assert scalars["train/samples"] == T * N
    ck = tr.ckpt.latest()
    assert ck.name == "iter-000001" and (ck / "model.safetensors").is_file()
    tr.run_iteration()
    tr2, _ = _trainer(tmp_path, rho=0.5)
    tr2.resume(ck)
    assert tr2.iteration == 1
    assert torch.equal(tr2.rngs.order.get_state(), _state_after_iter1(tmp_path, ck))
    for a, b in zip(tr2.learner.optimizer.state_dict()["state"].values(),
                    dict(_opt_after(ck))["state"].values()):
        assert torch.equal(a["exp_avg"], b["exp_avg"])
    tr2.run()
    assert tr2.iteration == 2 and tr2.ckpt.latest().name == "iter-000002"


def _state_after_iter1(tmp_path, ck):
    from navol.policy import load_checkpoint
    from navol.train.run_checkpoints import restore_generators
    _, ts = load_checkpoint(ck)
    g = torch.Generator()
    restore_generators({"order": g}, ts.extra["ranks"]["0"]["torch"])
    return g.get_state()


def _opt_after(ck):
    from navol.policy import load_checkpoint
    return load_checkpoint(ck)[1].optimizer


def test_finetune_encoder_stores_frames_and_trains_the_encoder():
    tr, envs = _trainer(rho=0.5, finetune_encoder=True)
    assert tr.storage.spec.obs_shape == (tr.policy.cfg.memory_size, 32, 32)
    enc0 = {k: v.clone() for k, v in tr.policy.rgbd_encoder.state_dict().items()}
    _rollout(tr)
    st = tr.storage
    # the newest memory slot of each entry is the frame that entry's observation carried
    env = envs[0]
    assert int(st.rgb_frames[0, 2, 1, -1, 0, 0, 0]) == int((env.pose_log[2][1, 0] * 40) % 255)
    tr._update()
    assert len(tr.storage) == 0
    assert any(not torch.equal(enc0[k], v) for k, v in tr.policy.rgbd_encoder.state_dict().items())


def test_finetune_flag_must_match_the_policy():
    from navol.errors import ConfigError
    cfg = dataclasses.replace(OnlineConfig(), finetune_encoder=True, scenes=SceneSetConfig(num_scenes=1))
    with pytest.raises(ConfigError, match="finetune_encoder"):
        OnlineTrainer(cfg, build_policy("cpu-small"), lambda s, n: None, progress=False)


def test_time_limit_stops_after_the_iteration_with_a_checkpoint(tmp_path):
    tr, _ = _trainer(tmp_path, rho=0.5, time_limit_min=1e-6)
    tr.cfg = dataclasses.replace(tr.cfg, iterations=5, checkpoint_every=10)
    tr.run()
    assert tr.iteration == 1 and tr.ckpt.latest().name == "iter-000001"


def test_rollout_sampler_and_steps_are_passed_to_the_policy(monkeypatch):
    tr, _ = _trainer(rho=1.0, rollout_sampler="ddim", rollout_steps=2)
    seen = {}
    orig = tr.policy.sample

    def spy(*a, **kw):
        seen.update(kw)
        return orig(*a, **kw)
    monkeypatch.setattr(tr.policy, "sample", spy)
    _rollout(tr)
    assert seen["sampler"] == "ddim" and seen["steps"] == 2
