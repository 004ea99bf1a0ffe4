"""NavDP's selection rules (stay, no-goal penalty, batch-max stop test, x = 0 / y = ±1 stop plan)
and the NavDP endpoints that use them, including ``/navdp_step_ip_mixgoal``."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import requests
import torch

from navol.policy import NavPolicy, policy_config
from navol.serve.client import NavDPClient
from navol.serve.navdp_rules import navdp_select
from navol.serve.server import ServerConfig, ServerThread, create_app
from navol.serve.service import PolicyService, ServiceConfig

from .conftest import B, INTR, frames
from .test_navdp_protocol import check_reply, navdp_files, navdp_post, navdp_reset


def _candidates():
    """2 envs x 3 candidates: straight 3 m left-leaning, 0.3 m (stays), 0.8 m right-leaning."""
    k = torch.arange(1, 25, dtype=torch.float32)[:, None] / 24
    long = torch.cat([3 * k, 0.5 * k, 0.2 * k], 1)
    short = torch.cat([0.3 * k, 0.0 * k, 0.4 * k], 1)
    mid = torch.cat([0.8 * k, -0.3 * k, -0.1 * k], 1)
    cand = torch.stack([long, short, mid])[None].repeat(2, 1, 1, 1)
    return cand


def test_stay_rule_and_best():
    cand = _candidates()
    values = torch.tensor([[0.0, 5.0, 1.0], [2.0, -1.0, 1.0]])
    traj, out, vals, best, stopped = navdp_select(cand, values, "point", -3.0)
    assert best.tolist() == [1, 0] and not stopped.any()
    assert torch.equal(out[:, 1, :, :2], torch.zeros(2, 24, 2))  # ends within 0.5 m: stays, yaw kept
    assert torch.equal(out[:, 1, :, 2], cand[:, 1, :, 2]) and torch.equal(vals, values)
    assert torch.equal(traj[1], cand[1, 0])


def test_nogoal_penalises_short_candidates_instead_of_staying():
    cand = _candidates()
    values = torch.tensor([[0.0, 5.0, 1.0], [2.0, -1.0, 1.0]])
    traj, out, vals, best, _ = navdp_select(cand, values, "none", -30.0)
    assert torch.equal(out, cand)  # no stay rule for no-goal
    assert torch.allclose(vals, values - torch.tensor([0.0, 10.0, 10.0]))  # shorter than 1 m: -10
    assert best.tolist() == [0, 0]


def test_stop_is_tested_on_the_batch_maximum_and_moves_sideways():
    cand = _candidates()
    values = torch.tensor([[-5.0, -6.0, -4.0], [-1.0, -2.0, -2.5]])  # env 0 alone is below -3
    traj, _, _, best, stopped = navdp_select(cand, values, "point", -3.0)
    assert not stopped.any()  # NavDP: the batch's best value (-1) is above the threshold
    traj_env, _, _, _, stopped_env = navdp_select(cand, values, "point", -3.0, scope="env")
    assert stopped_env.tolist() == [True, False]
    assert torch.equal(traj_env[1], traj[1])
    # env 0's two best: mid (y < 0) and long (y > 0): mean y = (-0.3 + 0.5) / 2 * mean(k) > 0 -> y = +1
    assert torch.equal(traj_env[0, :, 0], torch.zeros(24)) and torch.equal(traj_env[0, :, 1], torch.ones(24))
    assert torch.equal(traj_env[0, :, 2], cand[0, 2, :, 2])  # the best candidate's yaw is kept
    all_stop, _, _, _, stopped_all = navdp_select(cand, values, "point", 0.0)
    assert stopped_all.all() and torch.equal(all_stop[..., 1], torch.ones(2, 24))
    right = cand.clone()
    right[..., 1] *= -1
    flipped, *_ = navdp_select(right, values, "point", 0.0)
    assert torch.equal(flipped[..., 1], -torch.ones(2, 24))


def test_navdp_endpoint_stops_as_navdp(server):
    navdp_reset(server.url, B, stop_threshold=1e6)  # every value is below: NavDP's stop plan for every env
    rgb, depth = frames(seed=2)
    r = navdp_post(server.url, "/pointgoal_step", navdp_files(rgb, depth), np.ones((B, 2)))
    check_reply(r, B)
    out = r.json()
    traj, allt, vals = (np.array(out[k]) for k in ("trajectory", "all_trajectory", "all_values"))
    assert np.all(traj[..., 0] == 0.0) and np.all(np.abs(traj[..., 1]) == 1.0)
    best = vals.argmax(axis=1)
    np.testing.assert_allclose(traj[..., 2], allt[np.arange(B), best, :, 2], atol=1e-6)


@pytest.fixture(scope="module")
def mix_server():
    """cpu-small with point + image encoders and NavDP's 3 goal slots (the mixed goal fills them)."""
    torch.manual_seed(3)
    base = policy_config("cpu-small")
    cfg = replace(base, goal_types=("point", "image", "none"), denoiser=replace(base.denoiser, goal_slots=3))
    svc = PolicyService(NavPolicy(cfg), ServiceConfig(num_samples=16, seed=0, torch_threads=0))
    with ServerThread(create_app(svc, ServerConfig())) as st:
        yield st


def test_mixgoal_endpoint_answers_like_navdp(mix_server, server):
    navdp_reset(mix_server.url, B)
    rgb, depth = frames(seed=4)
    files = navdp_files(rgb, depth)
    files["image_goal"] = navdp_files(rgb[::-1], depth)["image"]
    goals = np.array([[2.0, 0.5], [1.0, -1.0]])
    check_reply(navdp_post(mix_server.url, "/navdp_step_ip_mixgoal", files, goals), B)
    with NavDPClient(mix_server.url) as client:
        assert client.mixgoal_step(goals, rgb[::-1], rgb, depth).trajectory.shape == (B, 24, 3)
    missing = navdp_post(mix_server.url, "/navdp_step_ip_mixgoal", navdp_files(rgb, depth), goals)
    assert missing.status_code == 422 and missing.json()["field"] == "image_goal"
    navdp_reset(server.url, B)  # one goal slot: a mixed goal cannot be represented -> 4xx naming goal.type
    r = navdp_post(server.url, "/navdp_step_ip_mixgoal", files, goals)
    assert r.status_code == 422 and r.json()["field"] == "goal.type", r.text
    assert requests.post(f"{server.url}/navigator_reset", json={"intrinsic": INTR.matrix().tolist(),
                                                               "batch_size": B}).status_code == 200
