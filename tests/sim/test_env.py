import dataclasses
import math

import numpy as np
import pytest

from navol.errors import InputError
from navol.sim.agent import ExpertAgent, StraightLineAgent, straight_line
from navol.sim.camera import CameraConfig
from navol.sim.env import FixedEpisode, NavEnv, NavEnvConfig
from navol.sim.randomization import RandomizationConfig
from navol.sim.termination import TerminationConfig, spl
from navol.nav.sampler import EpisodeSamplerConfig

from tests.sim.conftest import small_room_scene

SMALL = NavEnvConfig(num_envs=3, camera=CameraConfig(width=16, height=16),
                     sampler=EpisodeSamplerConfig(min_geodesic=2.0, max_geodesic=6.0, min_keypoints=2))


@pytest.fixture(scope="module")
def scene():
    return small_room_scene(0, "env-room")


@pytest.fixture(scope="module")
def env(scene):
    return NavEnv(scene, SMALL)


def test_step_before_reset_and_bad_actions_raise(scene):
    e = NavEnv(scene, SMALL)
    with pytest.raises(InputError, match="before reset"):
        e.step(np.zeros((3, 2)))
    e.reset(0)
    with pytest.raises(InputError, match="actions must be"):
        e.step(np.zeros((2, 24, 3)))


def test_reset_observation_and_info(env):
    obs = env.reset(seed=1)
    assert obs["rgb"].shape == (3, 16, 16, 3) and obs["rgb"].dtype == np.uint8
    assert obs["depth"].shape == (3, 16, 16) and obs["depth"].dtype == np.float32
    assert obs["goal"].shape == (3, 2) and obs["goal"].dtype == np.float32
    info = env.last_info
    assert info["expert"]["waypoints"].shape == (3, 24, 3) and info["expert"]["valid"].all()
    # point goal in the base frame: rotate back to the world
    p = info["pose"]
    g = obs["goal"].astype(float)
    world = p[:, :2] + np.stack([np.cos(p[:, 2]) * g[:, 0] - np.sin(p[:, 2]) * g[:, 1],
                                 np.sin(p[:, 2]) * g[:, 0] + np.cos(p[:, 2]) * g[:, 1]], 1)
    np.testing.assert_allclose(world, info["goal_world"], atol=1e-4)
    assert np.all(info["geodesic_distance"] >= np.hypot(*(p[:, :2] - info["goal_world"]).T) - 0.05)
    # start yaw within the yaw-offset range of the expert path's heading (waypoint 0.5 m ahead)
    wp = info["expert"]["waypoints"]
    assert np.all(np.abs(np.arctan2(wp[:, 1, 1], wp[:, 1, 0])) <= math.radians(45.0) + 1e-3)


def test_determinism_for_a_seed(scene):
    runs = []
    for seed in (7, 7, 8):
        e = NavEnv(scene, SMALL)
        e.reset(seed)
        agent = ExpertAgent(e)
        for _ in range(6):
            obs, *_ = e.step(agent.act(e.last_obs))
        runs.append((e.robot.poses.copy(), obs["rgb"].copy(), obs["depth"].copy()))
    for a, b in zip(runs[0], runs[1]):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(runs[0][0], runs[2][0])


def test_randomisation_ranges_respected_and_switchable(scene):
    e = NavEnv(scene, dataclasses.replace(SMALL, num_envs=12, expert_labels=False))
    e.reset(3)
    i = e.last_info
    assert np.all((i["camera_height"] >= 0.25) & (i["camera_height"] <= 1.25)) and i["camera_height"].std() > 0
    assert np.all((i["camera_pitch"] >= math.radians(-30)) & (i["camera_pitch"] <= 0))
    assert np.all((i["agent_radius"] >= 0.15) & (i["agent_radius"] <= 0.3))
    assert np.all(i["agent_height"] >= i["camera_height"] + 0.05 - 1e-9)
    assert all(abs(e.wmaps[k].agent_radius - i["agent_radius"][k]) < 1e-9 for k in range(12))
    assert e.light.intensity.std() > 0 and e.tint.std() > 0
    off = RandomizationConfig(camera_height=False, camera_pitch=False, agent_size=False, lighting=False,
                              palette=False, yaw_offset=False)
    e2 = NavEnv(scene, dataclasses.replace(SMALL, num_envs=4, randomize=off, expert_labels=False,
                                           camera=CameraConfig(16, 16, mount_height=0.4, pitch_deg=-10)))
    e2.reset(3)
    i2 = e2.last_info
    np.testing.assert_allclose(i2["camera_height"], 0.4)
    np.testing.assert_allclose(i2["camera_pitch"], math.radians(-10))
    np.testing.assert_allclose(i2["agent_radius"], off.agent_radius)
    assert np.all(e2.tint == 1) and np.all(e2.light.intensity == e2.light.intensity[0])


def _fixed_env(scene, episodes, **kw):
    cfg = dataclasses.replace(SMALL, num_envs=len(episodes), randomize=RandomizationConfig(start_goal=False), **kw)
    return NavEnv(scene, cfg, episodes=episodes)


def test_terminations_arrive_stuck_timeout_are_separate(scene):
    eps = [FixedEpisode(0, (1.0, 1.0, 0.0), (1.5, 1.0)),      # within 1 m at rest: arrive
           FixedEpisode(0, (1.0, 1.0, 0.0), (1.0, 3.5))]      # standing still: stuck after 30 steps
    e = _fixed_env(scene, eps)
    e.reset(0)
    obs, rew, term, trunc, info = e.step(np.zeros((2, 2)))
    assert term[0] and not trunc[0] and info["reason"][0] == "arrive" and info["episode"]["success"][0]
    assert info["episode"]["spl"][0] == pytest.approx(1.0)
    assert info["steps"][0] == 0                               # auto-reset happened
    for t in range(28):                                        # steps 2..29
        obs, rew, term, trunc, info = e.step(np.zeros((2, 2)))
        assert not term[1]
    obs, rew, term, trunc, info = e.step(np.zeros((2, 2)))
    assert term[1] and not trunc[1] and info["reason"][1] == "stuck" and not info["episode"]["success"][1]
    # timeout truncates (spinning in place so nothing else ends the episode first)
    e3 = _fixed_env(scene, eps[1:], termination=TerminationConfig(max_time=1.5))
    e3.reset(0)
    for t in range(10):
        obs, rew, term, trunc, info = e3.step(np.array([[0.0, 0.5]]))
    assert trunc[0] and not term[0] and info["reason"][0] == "timeout"


def test_expert_drives_to_the_goal_and_reward_tracks_progress(scene):
    e = _fixed_env(scene, [FixedEpisode(0, (1.0, 1.0, 0.0), (1.2, 4.8)), FixedEpisode(0, (1.0, 4.8, 0.0), (1.2, 1.0))])
    e.reset(0)
    agent = ExpertAgent(e)
    total = np.zeros(2)
    ended = np.zeros(2, bool)
    for _ in range(120):
        obs, rew, term, trunc, info = e.step(agent.act(e.last_obs))
        total += np.where(ended, 0, rew)
        for k in np.flatnonzero((term | trunc) & ~ended):
            assert info["episode"]["reason"][k] == "arrive", info["episode"]["reason"][k]
            ended[k] = True
        if ended.all():
            break
    assert ended.all()
    assert np.all(total > 10.0 + 2.0)          # success bonus + > 2 m of geodesic progress


def test_pixel_and_image_goals(scene):
    eps = [FixedEpisode(0, (1.0, 1.5, 0.0), (4.0, 1.5))]
    e = _fixed_env(scene, eps, pixel_goal=True, image_goal=True,
                   camera=CameraConfig(32, 32, pitch_deg=-20.0))
    obs = e.reset(0)
    assert obs["image_goal"].shape == (1, 32, 32, 3) and obs["image_goal"].any()
    u, v = obs["pixel_goal"][0]
    assert u == pytest.approx(16.0, abs=0.5)          # straight ahead: the image centre column
    assert e.last_info["pixel_goal_visible"][0]


def test_agents_and_spl():
    wp = straight_line(np.array([[3.0, 4.0], [0.1, 0.0]]))
    assert wp.shape == (2, 24, 3)
    np.testing.assert_allclose(np.hypot(*wp[0, 0, :2]), 0.25, atol=1e-6)
    np.testing.assert_allclose(wp[0, -1, :2], [3.0, 4.0], atol=1e-6)   # stops at the goal (5 m)
    np.testing.assert_allclose(wp[1, -1, :2], [0.1, 0.0], atol=1e-6)
    assert StraightLineAgent().act({"goal": np.zeros((1, 2))}).shape == (1, 24, 3)
    with pytest.raises(InputError):
        ExpertAgent().act({"goal": np.zeros((1, 2))})
    np.testing.assert_allclose(spl([True, True, False], [4.0, 4.0, 4.0], [5.0, 3.0, 4.0]), [0.8, 1.0, 0.0])


def test_render_only_some_envs_gives_their_full_render_and_blanks_the_others(scene):
    cfg = dataclasses.replace(SMALL, randomize=RandomizationConfig(lighting=True, palette=True))
    e = NavEnv(scene, cfg)
    e.reset(3)
    acts = np.zeros((3, 24, 3), np.float32)
    full, *_ = e.step(acts)
    e.reset(3)
    e.render_only(np.array([2, 0]))
    part, *_ = e.step(acts)
    for k in (0, 2):  # lights and palettes differ per env: each rendered env keeps its own
        assert np.array_equal(part["rgb"][k], full["rgb"][k]) and np.array_equal(part["depth"][k], full["depth"][k])
    assert not part["rgb"][1].any() and not part["depth"][1].any() and full["depth"][1].any()
    e.render_only(np.array([], np.int64))
    none, *_ = e.step(acts)
    assert not none["rgb"].any() and not none["depth"].any()
    e.render_only(None)
    again, *_ = e.step(acts)
    assert again["depth"].any(axis=(1, 2)).all()
