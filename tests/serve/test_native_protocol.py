"""Native endpoint semantics: units, frames, sampler/steps, sessions, info, timings."""

from __future__ import annotations

import numpy as np

from navol.geometry import base_to_world
from navol.serve.client import NativeClient

from .conftest import INTR, frames


def _plan(client, rgb, depth, **kw):
    kw.setdefault("goal_type", "point")
    return client.plan(rgb, depth, INTR, kw.pop("goal_type"), kw.pop("goal", [[2.0, 0.5]]), num_samples=3,
                       steps=3, sampler="ddim", seed=5, reset=[True], **kw)


def test_units_and_frames_are_converted(server):
    c = NativeClient(server.url, session="units")
    rgb, depth = frames(1, seed=6)
    ref = _plan(c, rgb, depth)
    mm = _plan(c, rgb, depth * 1000.0, depth_unit="mm")
    np.testing.assert_allclose(mm.all_trajectory, ref.all_trajectory, atol=1e-5, rtol=1e-5)  # yaw sums grow
    pose = np.array([[3.0, -1.0, 2.0]])
    world_goal = base_to_world(np.array([[[2.0, 0.5]]]), pose)[:, 0]
    world = _plan(c, rgb, depth, goal=world_goal.tolist(), frame="world", base_pose=pose.tolist())
    np.testing.assert_allclose(world.all_trajectory, ref.all_trajectory, atol=1e-4)
    listed = _plan(c, rgb, depth, encoding="list")
    np.testing.assert_allclose(listed.all_trajectory, ref.all_trajectory, atol=1e-5, rtol=1e-5)
    c.close()


def test_settings_timings_and_sessions(server):
    c = NativeClient(server.url, session="settings")
    rgb, depth = frames(2, seed=7)
    r = c.plan(rgb, depth, INTR, "none", sampler="ddim", steps=2, num_samples=4, return_candidates=False)
    assert r.trajectory.shape == (2, 24, 3) and r.all_trajectory is None
    assert r.extra["sampler"] == "ddim" and r.extra["steps"] == 2 and r.extra["num_samples"] == 4
    assert r.extra["frame"] == "base" and len(r.extra["best"]) == 2 and len(r.extra["stopped"]) == 2
    t = r.extra["timings_ms"]
    assert {"decode", "queue", "encode", "sample", "rank", "total"} <= set(t) and t["total"] >= t["sample"] > 0
    r = c.plan(rgb, depth, INTR, "pixel", [[5, 5], [20, 10]], num_samples=2, steps=2)
    assert r.all_values.shape == (2, 2)
    img = c.plan(rgb, depth, INTR, "image", rgb[::-1], num_samples=2, steps=2)
    assert img.trajectory.shape == (2, 24, 3)
    c.reset(env_ids=[1])
    c.reset(batch_size=1)  # recreate the session with one env
    assert c.plan(rgb[:1], depth[:1], INTR, "none", num_samples=2, steps=2).trajectory.shape == (1, 24, 3)
    info = c.info()
    assert info["depth"]["unit"] == "m" and "settings" in info["sessions"] and info["num_samples"] == 16
    assert set(info["goal_types"]) == {"point", "image", "pixel", "none"}
    c.close()
