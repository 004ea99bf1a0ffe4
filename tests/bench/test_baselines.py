"""Baseline agents: straight-to-goal, random, the reactive depth planner."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navol.bench.baselines import RandomAgent, RandomAgentConfig, StraightToGoalAgent, arc_waypoints
from navol.bench.reactive import ReactiveDepthAgent, ReactiveDepthConfig, depth_to_base_points, local_clearance
from navol.sim.agent import Agent
from navol.errors import InputError
from navol.geometry import camera_pose
from navol.scenes.raycaster import RayCaster
from tests.conftest import make_room

HFOV = 67.78


def render_depth(scene, poses: np.ndarray, size: int = 48, height: float = 0.3, pitch: float = 0.0):
    """Test helper: z-depth images (N, size, size) by ray casting (z = 1 ray directions)."""
    f = (size / 2) / math.tan(math.radians(HFOV) / 2)
    c = (np.arange(size) + 0.5 - size / 2) / f
    d_opt = np.stack(np.broadcast_arrays(c[None, :], c[:, None], np.ones((1, 1))), -1).reshape(-1, 3)
    t = camera_pose(poses, 0.0, height, pitch)
    rc = RayCaster.from_scene(scene, num_threads=1)
    out = []
    for e in range(len(poses)):
        dirs = (d_opt @ t[e, :3, :3].T).astype(np.float32)
        o = np.broadcast_to(t[e, :3, 3], dirs.shape).astype(np.float32)
        hits = rc.cast(np.ascontiguousarray(o), np.ascontiguousarray(dirs), 20.0)
        out.append(np.where(hits.hit, hits.t, 0.0).reshape(size, size))
    return np.asarray(out, np.float32)


def test_agents_satisfy_protocol_and_shapes():
    obs = {"goal": np.array([[3.0, 0.0], [0.0, -0.1]], np.float32)}
    for agent in (StraightToGoalAgent(), RandomAgent()):
        assert isinstance(agent, Agent)
        out = agent.act(obs)
        assert out.shape == (2, 24, 3) and out.dtype == np.float32
    with pytest.raises(InputError, match="goal"):
        StraightToGoalAgent().act({"depth": np.zeros((1, 4, 4))})


def test_straight_to_goal_waypoints():
    out = StraightToGoalAgent().act({"goal": np.array([[0.0, 2.0]])})[0]
    np.testing.assert_allclose(out[:8, 1], 0.25 * np.arange(1, 9), atol=1e-6)
    np.testing.assert_allclose(out[8:, 1], 2.0, atol=1e-6)  # padded with the goal
    np.testing.assert_allclose(out[:, 0], 0.0, atol=1e-6)
    np.testing.assert_allclose(out[:, 2], math.pi / 2, atol=1e-6)


def test_arc_waypoints_geometry():
    w = arc_waypoints(np.array([1.0]), np.array([math.pi / 2]), 4)[0]
    np.testing.assert_allclose(w[-1], [1.0, 1.0, math.pi / 2], atol=1e-9)  # quarter circle of radius 1
    np.testing.assert_allclose(np.linalg.norm(w[:, :2] - [0, 1], axis=1), 1.0, atol=1e-9)
    s = arc_waypoints(np.array([0.0]), np.array([2.4]), 24)[0]
    np.testing.assert_allclose(s[:, 0], 0.1 * np.arange(1, 25), atol=1e-12)


def test_random_agent_is_seeded():
    obs = {"goal": np.zeros((3, 2))}
    a, b = RandomAgent(RandomAgentConfig(seed=4)), RandomAgent(RandomAgentConfig(seed=4))
    seq_a = [a.act(obs) for _ in range(10)]
    seq_b = [b.act(obs) for _ in range(10)]
    assert all(np.array_equal(x, y) for x, y in zip(seq_a, seq_b))
    assert not np.array_equal(seq_a[0], RandomAgent(RandomAgentConfig(seed=5)).act(obs))


def test_depth_back_projection_of_a_wall():
    # robot at (2, 3) facing +x toward the wall at x = 5.9 (inner face): 3.9 m ahead
    room = make_room()
    depth = render_depth(room, np.array([[2.0, 3.0, 0.0]]))
    pts, valid = depth_to_base_points(depth, HFOV, np.array([0.3]), np.array([0.0]))
    centre = np.abs(pts[0, :, 1]) < 0.2
    wall = valid[0] & centre & (pts[0, :, 2] > 0.1)
    np.testing.assert_allclose(pts[0, wall, 0], 3.9, atol=2e-3)
    floor = valid[0] & (pts[0, :, 2] < 0.05) & (pts[0, :, 0] < 3.8)
    np.testing.assert_allclose(pts[0, floor, 2], 0.0, atol=2e-3)  # floor lands at z = 0 in the base frame
    cfg = ReactiveDepthConfig()
    clear = local_clearance(pts, valid, cfg)
    a, b = int(2.0 / cfg.grid_resolution), int(cfg.grid_side / cfg.grid_resolution)  # cell at (2.0, 0.0) + res/2
    assert clear[0, a, b] == pytest.approx(3.9 - 2.0 - cfg.grid_resolution / 2, abs=0.06)


def test_reactive_agent_avoids_box_and_goes_straight_in_open_space():
    box = ((3.0, 2.4, 0.0), (3.6, 3.6, 0.8))
    room = make_room(8.0, boxes=[box])
    poses = np.array([[2.2, 3.0, 0.0], [1.0, 6.5, 0.0]])  # box face 0.8 m ahead of env 0
    obs = {"depth": render_depth(room, poses), "goal": np.array([[3.3, 0.0], [4.5, 0.0]])}
    agent = ReactiveDepthAgent()
    out = agent.act(obs)
    assert out.shape == (2, 24, 3)
    # env 0: box straight ahead -> the path bends around it and keeps clear of it
    xy = out[0, :, :2] + poses[0, :2]
    dx = np.maximum(np.maximum(box[0][0] - xy[:, 0], xy[:, 0] - box[1][0]), 0)
    dy = np.maximum(np.maximum(box[0][1] - xy[:, 1], xy[:, 1] - box[1][1]), 0)
    assert np.hypot(dx, dy).min() >= 0.25
    assert np.abs(out[0, :, 1]).max() > 0.15  # bends (a straight arc would hit the box)
    # env 1: nothing in the way -> (nearly) straight at the goal
    assert np.abs(out[1, :, 1]).max() < 0.15 and out[1, -1, 0] > 2.0


def test_reactive_agent_turns_when_blocked():
    room = make_room(6.0)
    pose = np.array([[5.45, 3.0, 0.0]])  # facing the wall 0.45 m away, goal behind-left
    obs = {"depth": render_depth(room, pose), "goal": np.array([[-2.0, 1.0]])}
    out = ReactiveDepthAgent().act(obs)[0]
    assert out[:, 1].max() > 0.05 and out[:, 0].max() < 0.45  # turns left, never reaches the wall


def test_policy_agent_inference_overrides_and_bad_options():
    from pathlib import Path

    import pytest

    from navol.bench.manifest import BenchmarkManifest
    from navol.bench.registry import make_agent
    from navol.errors import InputError

    root = Path(__file__).resolve().parents[2]
    manifest = BenchmarkManifest.load(root / "benchmarks" / "navol-procedural-v1")
    ck = root / "tests" / "policy" / "fixtures" / "tiny_policy"
    agent = make_agent(f"policy:{ck}@num_samples=1,rank=false,sampler=ddim,steps=3", manifest)
    inf = agent.policy.cfg.inference
    assert (inf.num_samples, inf.rank, inf.sampler, inf.steps) == (1, False, "ddim", 3)
    assert agent.name.endswith("@num_samples=1,rank=false,sampler=ddim,steps=3")
    limited = make_agent(f"policy:{ck}@num_samples=1,rank=false,max_bearing_deg=100", manifest)
    assert limited.policy.cfg.inference.max_bearing_deg == 100.0
    assert limited.settings["max_bearing_deg"] == 100.0 and "max_bearing_deg" not in agent.settings
    for bad, words in (("rank=maybe", "true/false"), ("colour=red", "KEY=VALUE"), ("steps=x", "bad value"),
                       ("num_samples=0", "num_samples"), ("steps", "KEY=VALUE"), ("max_bearing_deg=0", "max_bearing")):
        with pytest.raises(InputError, match=words):
            make_agent(f"policy:{ck}@{bad}", manifest)


def test_oracle_with_a_bearing_limit_executes_limited_labels():
    from pathlib import Path

    from navol.bench.manifest import BenchmarkManifest
    from navol.bench.registry import make_agent
    from navol.nav.bearing_limit import label_bearing

    manifest = BenchmarkManifest.load(Path(__file__).resolve().parents[2] / "benchmarks" / "navol-procedural-v1")
    s = 0.25 * np.arange(1, 25)
    behind = np.stack([-s, 0.1 * s, np.full(24, math.pi)], -1)[None].astype(np.float32)
    ahead = np.stack([s, 0 * s, 0 * s], -1)[None].astype(np.float32)
    obs = {"expert_waypoints": np.concatenate([behind, ahead]), "expert_valid": np.ones(2, bool)}
    plain, limited = make_agent("oracle", manifest), make_agent("oracle@max_bearing_deg=100", manifest)
    assert limited.name == "oracle@max_bearing_deg=100" and plain.name == "oracle"
    np.testing.assert_array_equal(plain.act(obs), obs["expert_waypoints"])
    out = limited.act(obs)
    assert abs(label_bearing(out[:1])[0]) == pytest.approx(math.radians(100), abs=1e-5)
    np.testing.assert_array_equal(out[1], ahead[0])
    for bad, words in (("max_bearing_deg=0", r"\(0, 180\]"), ("speed=2", "max_bearing_deg=DEG"),
                       ("max_bearing_deg=x", "bad value")):
        with pytest.raises(InputError, match=words):
            make_agent(f"oracle@{bad}", manifest)
