import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from navol.errors import ConfigError, InputError
from navol.policy.policy import NavPolicy

from .conftest import make_obs, tiny_config


@pytest.mark.parametrize("goal_type", ["point", "image", "pixel", "none"])
def test_shapes_and_dtypes_per_goal_type(tiny_policy, goal_type):
    obs = make_obs(3)
    tok = tiny_policy.encode(obs)
    assert tok.shape == (3, 4, 32) and tok.dtype == torch.float32
    goal = tiny_policy.goal_features(obs, goal_type)
    out = tiny_policy.sample(tok, goal, 5, goal_type=goal_type)
    assert out.shape == (3, 5, 24, 3) and out.dtype == torch.float32
    assert tiny_policy.critic(tok, out).shape == (3, 5)
    res = tiny_policy.plan(obs, goal_type=goal_type, num_samples=4)
    assert res.trajectory.shape == (3, 24, 3) and res.candidates.shape == (3, 4, 24, 3)
    act = tiny_policy.act(obs)
    assert act.shape == (3, 24, 3) and act.dtype == np.float32


def test_sampling_deterministic_with_generator(tiny_policy):
    tok = tiny_policy.encode(make_obs(2))
    goal = torch.tensor([[2.0, 1.0], [-1.0, 3.0]])
    a = tiny_policy.sample(tok, goal, 3, generator=torch.Generator().manual_seed(7))
    b = tiny_policy.sample(tok, goal, 3, generator=torch.Generator().manual_seed(7))
    c = tiny_policy.sample(tok, goal, 3, generator=torch.Generator().manual_seed(8))
    assert torch.equal(a, b) and not torch.equal(a, c)


def test_steps_respect_clip(tiny_policy):
    tok = tiny_policy.encode(make_obs(2))
    out = tiny_policy.sample(tok, torch.zeros(2, 2), 4, generator=torch.Generator().manual_seed(0))
    steps = torch.diff(torch.cat([torch.zeros(2, 4, 1, 3), out], 2), dim=2)
    assert torch.all(steps[..., :2].abs() <= 0.25 + 1e-6)  # NavOL target: xy steps <= 0.25 m
    assert torch.all(steps[..., 2].abs() <= math.pi + 1e-5)  # yaw steps <= pi (never clipped)


def test_critic_ignores_goal_but_not_trajectory(tiny_policy):
    obs = make_obs(2)
    tok = tiny_policy.encode(obs)
    trajs = tiny_policy.sample(tok, torch.zeros(2, 2), 3, generator=torch.Generator().manual_seed(0))
    v1 = tiny_policy.critic(tok, trajs)
    # values inside plan use the goal-conditioned cache; they must equal critic() for any goal
    for goal in ([[5.0, 0.0], [0.0, -5.0]], [[-3.0, 2.0], [1.0, 1.0]]):
        cache = tiny_policy.denoiser.condition(tok, tiny_policy.goal_token(torch.tensor(goal), 2))
        from navol.policy.trajectory import trajectory_to_target
        v2 = tiny_policy.denoiser.predict_value(trajectory_to_target(trajs.reshape(6, 24, 3),
                                                                     tiny_policy.cfg.target), cache)
        assert torch.allclose(v1.reshape(-1), v2, atol=1e-6)
    assert not torch.allclose(v1, tiny_policy.critic(tok, trajs.flip(1) * 0.5))


def test_ddim_fewer_steps_and_step_limit(tiny_policy):
    tok = tiny_policy.encode(make_obs(2))
    out = tiny_policy.sample(tok, torch.zeros(2, 2), 2, sampler="ddim", steps=3,
                             generator=torch.Generator().manual_seed(0))
    assert out.shape == (2, 2, 24, 3) and torch.isfinite(out).all()
    ddpm5 = tiny_policy.sample(tok, torch.zeros(2, 2), 2, sampler="ddpm", steps=5)
    assert ddpm5.shape == (2, 2, 24, 3)
    with pytest.raises(ConfigError, match="steps"):
        tiny_policy.sample(tok, torch.zeros(2, 2), 2, steps=11)
    with pytest.raises(ConfigError, match="sampler"):
        tiny_policy.sample(tok, torch.zeros(2, 2), 2, sampler="euler")


def test_loss_falls_on_tiny_overfit_batch():
    torch.manual_seed(0)
    pol = NavPolicy(tiny_config()).train()
    obs = make_obs(4, seed=1)
    tok = pol.encode(obs)
    goal = pol.goal_features(obs)
    expert = torch.zeros(4, 24, 3)
    expert[:, :, 0] = torch.arange(1, 25) * 0.2
    expert[:, :, 1] = torch.linspace(0, 1, 24)[None] * torch.tensor([1.0, -1.0, 0.5, 0.0])[:, None]
    safety = torch.tensor([-1.0, 0.0, -0.5, 0.2])
    valid = torch.tensor([True, True, True, False])
    opt = torch.optim.Adam(pol.trainable_parameters(), lr=3e-3)
    gen = torch.Generator().manual_seed(0)

    def ddim_error():  # DDIM with fewer steps than the DDPM training schedule
        out = pol.sample(tok, goal, 4, sampler="ddim", steps=4, generator=torch.Generator().manual_seed(1))
        return float((out - expert[:, None])[..., :2].norm(dim=-1)[:3].mean())  # xy: what the robot executes
    before = ddim_error()
    losses = []
    for _ in range(150):
        out = pol.loss(tok, goal, expert, safety, valid, generator=gen)
        opt.zero_grad()
        out["loss"].backward()
        opt.step()
        losses.append(float(out["loss"].detach()))
    assert set(out) >= {"loss", "actor", "critic"}
    assert np.mean(losses[-20:]) < 0.5 * np.mean(losses[:20])
    assert ddim_error() < 0.6 * before
    # frozen encoder: no gradients reached it
    assert all(p.grad is None for p in pol.rgbd_encoder.parameters())


def test_memory_reset_and_batch_change(tiny_policy):
    obs = make_obs(3)
    t1 = tiny_policy.encode(obs)
    t2 = tiny_policy.encode(obs)  # memory now holds the frame twice
    assert not torch.allclose(t1, t2)
    tiny_policy.reset([1])
    t3 = tiny_policy.encode(obs)
    assert torch.allclose(t3[1], t1[1], atol=1e-5) and torch.allclose(t3[0], t2[0], atol=1e-5)
    with pytest.raises(InputError, match="reset"):
        tiny_policy.encode(make_obs(2))
    tiny_policy.reset()
    assert tiny_policy.encode(make_obs(2)).shape[0] == 2


def test_encode_sequence_matches_stateful_memory(tiny_policy):
    a, b = make_obs(2, seed=1), make_obs(2, seed=2)
    tiny_policy.encode(a)
    t_state = tiny_policy.encode(b)
    frames = np.stack([a["rgb"], b["rgb"]], axis=1)
    t_seq = tiny_policy.encode_sequence(frames, b["depth"])
    assert torch.allclose(t_state, t_seq, atol=1e-5)


def test_a_strided_memory_encodes_as_the_sequence_of_every_kth_frame():
    torch.manual_seed(0)
    pol = NavPolicy(tiny_config(memory_stride=3)).eval()
    obs = [make_obs(2, seed=k) for k in range(5)]
    for o in obs:
        t_state = pol.encode(o)
    frames = np.stack([obs[1]["rgb"], obs[4]["rgb"]], axis=1)  # memory 2 at stride 3: t - 3 and t
    assert torch.allclose(t_state, pol.encode_sequence(frames, obs[4]["depth"]), atol=1e-5)


@pytest.mark.parametrize("field,value,match", [
    ("rgb", np.zeros((3, 24, 32, 3), np.float32), "rgb: expected dtype uint8"),
    ("rgb", np.zeros((3, 24, 32), np.uint8), "rgb: expected shape"),
    ("depth", np.zeros((3, 24, 32), np.float64), "depth: expected dtype float32"),
    ("depth", np.full((3, 24, 32), 2500.0, np.float32), "depth: .*millimetres"),
    ("depth", np.full((3, 24, 32), -1.0, np.float32), "depth: negative"),
    ("depth", np.zeros((2, 24, 32), np.float32), "depth: batch size"),
    ("goal", np.zeros((3, 3), np.float32), "goal: expected shape"),
    ("goal", np.full((3, 2), np.nan, np.float32), "goal: contains NaN"),
])
def test_bad_inputs_name_the_field(tiny_policy, field, value, match):
    obs = make_obs(3)
    obs[field] = value
    with pytest.raises(InputError, match=match):
        tiny_policy.act(obs)


def test_stay_and_stop_rules(tiny_policy):
    obs = make_obs(2)
    res = tiny_policy.plan(obs, num_samples=3, stop_threshold=1e9, stop_rule="turn")
    assert res.stopped.all()
    assert torch.all(res.trajectory[..., :2] == 0) and torch.all(res.trajectory[:, 1:, 2].abs() > 0)
    res = tiny_policy.plan(obs, num_samples=3, stop_threshold=-1e9, stay_radius=1e6)
    assert not res.stopped.any() and torch.all(res.candidates[..., :2] == 0)
    res = tiny_policy.plan(obs, rank=False)
    assert res.candidates.shape[1] == 1 and torch.isnan(res.values).all()


def test_config_validation():
    with pytest.raises(ConfigError, match="goal_types"):
        tiny_config(goal_types=("lidar",))
    with pytest.raises(ConfigError, match="inference"):
        tiny_config(inference=replace(tiny_config().inference, steps=20))


def test_cpu_small_preset_shapes():
    from navol.policy.presets import policy_config

    torch.manual_seed(0)
    pol = NavPolicy(policy_config("cpu-small")).eval()
    assert 0.5e6 < pol.parameter_counts()["total"] < 3e6
    obs = make_obs(2, h=90, w=160)
    res = pol.plan(obs, generator=torch.Generator().manual_seed(0))
    assert res.candidates.shape == (2, 8, 24, 3) and res.values.dtype == torch.float32
    assert pol.encode(obs).shape == (2, 32, 128)  # grid: (1 RGB frame + depth) x 4 x 4 patch tokens
    assert pol.plan(obs, rank=False).candidates.shape == (2, 1, 24, 3)


def test_grid_tokens_carry_the_image():
    """The cpu-small grid compressor hands on patch tokens: different images give different tokens
    (the learned-query compressor trained from scratch averaged images away)."""
    from navol.policy.presets import policy_config

    torch.manual_seed(0)
    pol = NavPolicy(policy_config("cpu-small")).eval()
    a, b = make_obs(2, h=64, w=64, seed=1), make_obs(2, h=64, w=64, seed=2)
    ta, tb = pol.encode_sequence(a["rgb"][:, None], a["depth"]), pol.encode_sequence(b["rgb"][:, None], b["depth"])
    assert ta.shape == (2, 32, 128)
    # a depth change in the left half of the image moves only left-side tokens
    d = a["depth"].copy()
    d[:, :, :32] = 0.5
    tl = pol.encode_sequence(a["rgb"][:, None], d)
    delta = (tl - ta).abs().mean(-1)[0, 16:].reshape(4, 4)  # depth tokens as the 4 x 4 grid
    assert delta[:, :2].mean() > 1e-3 and delta[:, 3].max() < 1e-6
    assert not torch.allclose(ta, tb)


def test_plans_behind_the_robot_are_limited_to_the_bearing_the_tracker_executes(tiny_policy):
    from navol.nav.bearing_limit import label_bearing
    obs = make_obs(16)
    tiny_policy.reset()
    free = tiny_policy.plan(obs, rank=False, generator=torch.Generator().manual_seed(3)).trajectory.numpy()
    tiny_policy.reset()  # the same memory, the same draws
    lim = tiny_policy.plan(obs, rank=False, max_bearing_deg=60.0,
                           generator=torch.Generator().manual_seed(3)).trajectory.numpy()
    b_free, b_lim = np.degrees(np.abs(label_bearing(free))), np.degrees(np.abs(label_bearing(lim)))
    assert (b_free > 60.0).any() and (b_free <= 60.0).any()  # an untrained policy plans every way
    np.testing.assert_array_equal(lim[b_free <= 60.0], free[b_free <= 60.0])  # the others as sampled
    np.testing.assert_allclose(b_lim[b_free > 60.0], 60.0, atol=1e-3)
    # a rotation about the base: every waypoint keeps its distance from the robot
    np.testing.assert_allclose(np.linalg.norm(lim[..., :2], axis=-1), np.linalg.norm(free[..., :2], axis=-1),
                               atol=1e-5)
    with pytest.raises(ConfigError, match="max_bearing_deg"):
        tiny_policy.plan(obs, max_bearing_deg=0.0)


def test_episode_noise_keeps_each_envs_draw_until_its_reset(tiny_policy):
    obs = make_obs(3)
    gen = torch.Generator().manual_seed(5)
    tiny_policy.reset()

    def plan(**kw):
        return tiny_policy.plan(obs, rank=False, noise="episode", generator=gen, **kw).trajectory

    first = plan()
    tiny_policy.reset()  # the same memory again: the same observation gives the same plan only with the same noise
    tiny_policy.episode.reset()
    a = plan()
    seeds = tiny_policy.episode.seeds.clone()
    tiny_policy.memory.reset(None, None)  # the frame memory afresh, the episode state kept
    b = plan()  # same memory (fresh), same seeds -> the same plans
    assert torch.equal(a, b) and torch.equal(tiny_policy.episode.seeds, seeds)
    assert not torch.equal(first, a)  # new seeds after a full reset
    tiny_policy.reset(np.array([1]))  # env 1 draws a new seed; envs 0 and 2 keep theirs
    after = tiny_policy.episode.seeds.clone()
    assert after[1] == -1 and torch.equal(after[[0, 2]], seeds[[0, 2]])
    plan()
    assert tiny_policy.episode.seeds[1] >= 0 and tiny_policy.episode.seeds[1] != seeds[1]
    # fresh noise: two plans of the same observation differ
    tiny_policy.reset()
    c = tiny_policy.plan(obs, rank=False, generator=gen).trajectory
    tiny_policy.reset()
    d = tiny_policy.plan(obs, rank=False, generator=gen).trajectory
    assert not torch.equal(c, d)
    with pytest.raises(ConfigError, match="noise"):
        tiny_policy.plan(obs, noise="sticky")
