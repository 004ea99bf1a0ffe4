"""NavEnv without expert labels / geodesic tracking runs the same episodes as with them."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from navol.nav.sampler import EpisodeSamplerConfig
from navol.sim.agent import straight_line
from navol.sim.camera import CameraConfig
from navol.sim.env import FixedEpisode, NavEnv, NavEnvConfig
from navol.sim.randomization import RandomizationConfig
from tests.sim.conftest import small_room_scene

CFG = NavEnvConfig(num_envs=4, camera=CameraConfig(width=12, height=12),
                   sampler=EpisodeSamplerConfig(min_geodesic=2.0, max_geodesic=6.0, min_keypoints=2))


@pytest.fixture(scope="module")
def scene():
    return small_room_scene(1, "fast-room")


def _drive(env, steps: int, seed: int = 5):
    obs = env.reset(seed)
    out = []
    for t in range(steps):
        act = straight_line(obs["goal"]) if t % 3 else np.tile([[0.4, 0.3]], (env.num_envs, 1))
        obs, rew, term, trunc, info = env.step(act)
        out.append((env.robot.poses.copy(), term.copy(), trunc.copy(), info["path_length"].copy(),
                    info["episode"]["path_length"].copy(), info["collisions"].copy(), obs["depth"].copy(),
                    info["goal_world"].copy()))
    return out, info


def test_labels_and_geodesic_off_give_the_same_episodes(scene):
    ref_env = NavEnv(scene, CFG)
    ref, info_ref = _drive(ref_env, 45)
    fast_env = NavEnv(scene, dataclasses.replace(CFG, expert_labels=False, track_geodesic=False))
    fast, info = _drive(fast_env, 45)
    assert any(r[1].any() or r[2].any() for r in ref)  # some episodes ended and were re-sampled
    for a, b in zip(ref, fast):
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x, y)
    assert "expert" in info_ref and "expert" not in info
    assert np.isnan(info["geodesic_distance"]).all() and np.isfinite(info_ref["geodesic_distance"]).all()
    # fields are available on demand (e.g. for plots), equal to the labelled env's
    for f, g in zip(fast_env.fields, ref_env.fields):
        np.testing.assert_array_equal(f.values, g.values)


def test_vectorised_geodesic_lookup_matches_each_field(scene):
    env = NavEnv(scene, CFG)
    obs = env.reset(2)
    for _ in range(12):
        obs, _, _, _, info = env.step(straight_line(obs["goal"]))
        each = [float(f.distance_at(env.robot.poses[k:k + 1, :2])[0]) for k, f in enumerate(env.geo_fields)]
        np.testing.assert_array_equal(info["geodesic_distance"], each)


def test_fixed_episode_length_and_switching_labels(scene):
    eps = [FixedEpisode(0, (1.0, 1.0, 0.0), (1.0, 4.5), geodesic_length=3.75), FixedEpisode(0, (1.0, 1.0, 0.0),
                                                                                           (2.0, 1.0))]
    cfg = dataclasses.replace(CFG, num_envs=2, randomize=RandomizationConfig(start_goal=False), expert_labels=False,
                              track_geodesic=False)
    env = NavEnv(scene, cfg, episodes=eps)
    env.reset(0)
    assert env.shortest[0] == 3.75 and np.isfinite(env.shortest[1]) and env.shortest[1] > 0.9
    assert all(f is None for f in env._fields) and env._geo[0] is None  # nothing built for env 0
    env.set_expert_labels(True)
    obs, _, _, _, info = env.step(np.zeros((2, 2)))
    assert info["expert"]["waypoints"].shape == (2, 24, 3) and info["expert"]["valid"].all()
    env.set_expert_labels(False)
    obs, _, _, _, info = env.step(np.zeros((2, 2)))
    assert "expert" not in info


def test_contact_starts_keep_facing_the_obstacle(scene):
    sampler = dataclasses.replace(CFG.sampler, contact_start_prob=1.0, contact_yaw_jitter=0.0)
    env = NavEnv(scene, dataclasses.replace(CFG, sampler=sampler))
    env.reset(4)
    assert env.contact_start.all()
    poses = env.robot.poses
    for k, wmap in enumerate(env.wmaps):  # the env did not turn them along the path (_orient_starts)
        np.testing.assert_allclose(poses[k, 2], wmap.obstacle_direction(poses[k:k + 1, :2])[0], atol=1e-9)
        assert wmap.clearance_at(poses[k:k + 1, :2])[0] <= wmap.agent_radius + sampler.contact_margin + wmap.resolution
    mixed = NavEnv(scene, dataclasses.replace(CFG, num_envs=16, sampler=dataclasses.replace(
        CFG.sampler, contact_start_prob=0.5)))
    mixed.reset(1)
    assert 0 < mixed.contact_start.sum() < 16  # the others start as before, oriented along the path
