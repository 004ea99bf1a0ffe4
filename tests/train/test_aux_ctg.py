"""The cost-to-go auxiliary target: collected with the data, predicted from the visual and goal tokens, trained offline."""

import json

import numpy as np
import pytest
import torch

from navol.cli import main
from navol.errors import ConfigError, InputError
from navol.nav.cost_to_go import CostToGoConfig, cost_to_go_probes
from navol.policy.checkpoint import load_checkpoint
from navol.train.dataset import ExpertDataset
from navol.train.policy_init import build_policy
from navol.train.storage import Minibatch
from tests.train.test_cli_train import TINY_ENV
from tests.train.test_offline import acts_finitely

CTG = CostToGoConfig(num_bearings=8, fov_deg=360.0, radius=1.0)


def _args(policy, n=3):
    rgb = torch.randint(0, 255, (n, 1, 32, 32, 3), dtype=torch.uint8)
    tokens = policy.encode_sequence(rgb, torch.rand(n, 32, 32) * 3)
    expert = torch.cumsum(torch.full((n, 24, 3), 0.1), 1)
    return tokens, torch.tensor([[2.0, 0.0], [0.0, 2.0], [-1.0, 1.0]])[:n], expert, torch.zeros(n)


def test_the_head_reads_tokens_and_goal_and_its_loss_trains_both_encoders_on_valid_rows():
    policy = build_policy("cpu-small", finetune_encoder=True, image_size=32, seed=0, aux_ctg=CTG)
    tokens, goal, expert, safety = _args(policy)
    valid = torch.tensor([True, True, False])
    gt = policy.goal_token(goal, 3)
    pred = policy.predict_ctg(tokens, gt)
    assert pred.shape == (3, 8) and (pred.abs() <= 1).all()
    assert not torch.allclose(policy.predict_ctg(tokens, policy.goal_token(goal.flip(0), 3)), pred)  # goal matters
    assert "aux_ctg" not in policy.loss(tokens, goal, expert, safety, valid)  # no targets: no loss
    target = torch.zeros(3, 8)
    target[2] = 1.0  # the invalid row's target is ignored
    out = policy.loss(tokens, goal, expert, safety, valid, ctg=target)
    want = ((pred[:2] - target[:2]) ** 2).mean()
    torch.testing.assert_close(out["aux_ctg"], want)
    out["aux_ctg"].backward()
    assert policy.ctg_head.token_proj.weight.grad.abs().sum() > 0
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in policy.rgbd_encoder.parameters())
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in policy.goal_encoders["point"].parameters())
    with pytest.raises(InputError, match="ctg"):
        policy.loss(tokens, goal, expert, safety, valid, ctg=torch.zeros(3, 7))


def test_a_policy_without_the_head_is_unchanged_and_says_so():
    a = build_policy("cpu-small", image_size=32, seed=3)
    b = build_policy("cpu-small", image_size=32, seed=3, aux_ctg=CTG)
    sa, sb = a.state_dict(), b.state_dict()
    assert {k.split(".")[0] for k in set(sb) - set(sa)} == {"ctg_head"}
    for k in sa:  # the head is built last: the other weights are drawn as before
        assert torch.equal(sa[k], sb[k]), k
    with pytest.raises(ConfigError, match="aux_ctg"):
        a.predict_ctg(torch.zeros(1, a.cfg.num_tokens, a.cfg.d_model), torch.zeros(1, a.cfg.d_model))


def test_minibatches_keep_ctg_only_when_both_sides_have_it():
    def mb(ctg):
        n = 2
        return Minibatch(torch.zeros(n, 1), torch.zeros(n, 2), torch.zeros(n, 24, 3), torch.zeros(n),
                         torch.ones(n, dtype=torch.bool), torch.ones(n, dtype=torch.bool), ctg=ctg)
    assert mb(torch.ones(2, 8)).cat(mb(torch.zeros(2, 8))).ctg.shape == (4, 8)
    assert mb(torch.ones(2, 8)).cat(mb(None)).ctg is None


def test_collect_with_ctg_then_pretrain_with_the_head_from_the_cli(tmp_path, capsys):
    data, runs = tmp_path / "data", tmp_path / "runs"
    assert main(["data", "collect", "--out", str(data), "--num-envs", "2", "--num-steps", "4", "--num-negatives", "1",
                 "--ctg.num-bearings", "8", "--torch-threads", "1", "--no-progress", *TINY_ENV]) == 0
    ds = ExpertDataset.open(data)
    assert ds.ctg_config() == CTG and ds.rays_config() is None and ds.arrays["ctg"].shape == (8, 8)
    c = ds.arrays["ctg"]
    assert (np.abs(c) <= 1).all() and (c < 0).any()  # some direction gains on the goal
    assert main(["train", "offline", "--data", str(data), "--steps", "2", "--batch-size", "4", "--image-size", "32",
                 "--aux-ctg", "true", "--log-every", "1", "--run-root", str(runs), "--run-name", "off",
                 "--torch-threads", "1", "--no-progress"]) == 0
    rows = [json.loads(x) for x in (runs / "off" / "metrics.jsonl").read_text().splitlines()]
    assert all(np.isfinite(row["train/aux_ctg"]) for row in rows if "train/loss" in row)
    ck = runs / "off" / "checkpoints" / "iter-000002"
    policy, _ = load_checkpoint(ck)
    assert policy.cfg.aux_ctg == CTG and hasattr(policy, "ctg_head")  # strict load, head included
    assert acts_finitely(policy)  # the head plays no part in planning
    assert main(["train", "offline", "--data", str(data), "--steps", "1", "--init", str(ck), "--aux-ctg", "true",
                 "--run-root", str(runs), "--torch-threads", "1", "--no-progress"]) != 0
    assert "OfflineConfig.aux_ctg: only for a policy built from scratch" in capsys.readouterr().err


def test_data_without_ctg_is_refused_for_a_ctg_head(tmp_path, capsys):
    from navol.train.config import OfflineConfig
    from navol.train.offline import OfflineTrainer
    from tests.train.test_offline import _dataset
    data = _dataset(tmp_path / "d")
    policy = build_policy("cpu-small", finetune_encoder=True, image_size=32, seed=0, aux_ctg=CTG)
    with pytest.raises(InputError, match="cost-to-go probes"):
        OfflineTrainer(OfflineConfig(steps=1, data=str(tmp_path / "d")), policy, data, progress=False)
    assert main(["train", "offline", "--data", str(tmp_path / "d"), "--steps", "1", "--image-size", "32",
                 "--aux-ctg", "true", "--run-root", str(tmp_path / "runs"), "--torch-threads", "1",
                 "--no-progress"]) != 0
    err = capsys.readouterr().err
    assert "OfflineConfig.aux_ctg" in err and "--ctg.num-bearings" in err


def test_env_probes_match_the_field_function():
    from navol.nav.sampler import EpisodeSamplerConfig
    from navol.sim.camera import CameraConfig
    from navol.sim.env import NavEnv, NavEnvConfig
    from navol.train.env_setup import env_cost_to_go
    from tests.sim.conftest import small_room_scene
    env = NavEnv(small_room_scene(1, "ctg-room"), NavEnvConfig(
        num_envs=3, camera=CameraConfig(width=12, height=12),
        sampler=EpisodeSamplerConfig(min_geodesic=2.0, max_geodesic=6.0, min_keypoints=2)))
    env.reset(0)
    got = env_cost_to_go(env, CTG)
    assert got.shape == (3, 8) and (got < 0).any(axis=1).all()  # every start has a way toward its goal
    for e in range(3):  # each env in its own expert field (its goal, its randomised radius)
        np.testing.assert_array_equal(got[e], cost_to_go_probes(env.fields[e], env.robot.poses[e:e + 1], CTG)[0])
