"""The clearance-ray auxiliary target: collected with the data, predicted from the tokens, trained offline."""

import dataclasses
import json

import numpy as np
import pytest
import torch

from navol.cli import main
from navol.errors import ConfigError, InputError
from navol.nav.clearance_rays import ClearanceRaysConfig, clearance_rays
from navol.policy.checkpoint import load_checkpoint
from navol.train.config import OfflineConfig
from navol.train.dataset import ExpertDataset
from navol.train.offline import OfflineTrainer
from navol.train.policy_init import build_policy
from navol.train.storage import Minibatch
from tests.train.test_cli_train import TINY_ENV

RAYS = ClearanceRaysConfig(num_rays=6, fov_deg=180.0, max_range=2.0)


def _tokens(policy, n=3):
    cfg = policy.cfg
    return torch.randn(n, cfg.num_tokens, cfg.d_model)


def test_the_ray_head_reads_the_tokens_and_its_loss_trains_the_encoder():
    policy = build_policy("cpu-small", finetune_encoder=True, image_size=32, seed=0, aux_rays=RAYS)
    rgb = torch.randint(0, 255, (3, 1, 32, 32, 3), dtype=torch.uint8)
    depth = torch.rand(3, 32, 32) * 3
    tokens = policy.encode_sequence(rgb, depth)
    assert policy.predict_rays(tokens).shape == (3, 6)
    expert = torch.cumsum(torch.full((3, 24, 3), 0.1), 1)
    args = (tokens, torch.zeros(3, 2), expert, torch.zeros(3), torch.ones(3, dtype=torch.bool))
    assert "aux" not in policy.loss(*args)  # no targets: no ray loss
    out = policy.loss(*args, rays=torch.full((3, 6), 1.0))
    assert torch.isfinite(out["aux"]) and out["aux"] > 0
    out["aux"].backward()
    assert policy.aux_head.weight.grad.abs().sum() > 0
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in policy.rgbd_encoder.parameters())
    with pytest.raises(InputError, match="rays"):
        policy.loss(*args, rays=torch.ones(3, 5))


def test_a_policy_without_the_head_is_unchanged_and_says_so():
    a = build_policy("cpu-small", image_size=32, seed=3)
    b = build_policy("cpu-small", image_size=32, seed=3, aux_rays=RAYS)
    assert not hasattr(a, "aux_head")
    sa, sb = a.state_dict(), b.state_dict()
    assert set(sb) - set(sa) == {"aux_head.weight", "aux_head.bias"}
    for k in sa:  # the head is built last: the other weights are drawn as before
        assert torch.equal(sa[k], sb[k]), k
    with pytest.raises(ConfigError, match="aux_rays"):
        a.predict_rays(_tokens(a))


def test_minibatches_keep_rays_only_when_both_sides_have_them():
    def mb(rays):
        n = 2
        return Minibatch(torch.zeros(n, 1), torch.zeros(n, 2), torch.zeros(n, 24, 3), torch.zeros(n),
                         torch.ones(n, dtype=torch.bool), torch.ones(n, dtype=torch.bool), rays=rays)
    both = mb(torch.ones(2, 6)).cat(mb(torch.zeros(2, 6)))
    assert both.rays.shape == (4, 6) and both.rays[:2].eq(1).all()
    assert mb(torch.ones(2, 6)).cat(mb(None)).rays is None


def test_collect_with_rays_then_pretrain_with_the_ray_head_from_the_cli(tmp_path):
    data, runs = tmp_path / "data", tmp_path / "runs"
    assert main(["data", "collect", "--out", str(data), "--num-envs", "2", "--num-steps", "4", "--num-negatives", "1",
                 "--rays.num-rays", "6", "--rays.max-range", "2.0", "--torch-threads", "1", "--no-progress",
                 *TINY_ENV]) == 0
    ds = ExpertDataset.open(data)
    assert ds.rays_config() == RAYS and ds.arrays["rays"].shape == (8, 6)
    r = ds.arrays["rays"]
    assert (r >= 0).all() and (r <= 2.0).all() and (r > 0).any()
    assert main(["train", "offline", "--data", str(data), "--steps", "2", "--batch-size", "4", "--image-size", "32",
                 "--aux-rays", "true", "--log-every", "1", "--run-root", str(runs), "--run-name", "off",
                 "--torch-threads", "1", "--no-progress"]) == 0
    rows = [json.loads(x) for x in (runs / "off" / "metrics.jsonl").read_text().splitlines()]
    assert all(np.isfinite(row["train/aux"]) for row in rows if "train/loss" in row)
    policy, _ = load_checkpoint(runs / "off" / "checkpoints" / "iter-000002")
    assert policy.cfg.aux_rays == RAYS and hasattr(policy, "aux_head")  # strict load, head included
    # the policy acts as before: the head plays no part in planning
    obs = {"rgb": np.zeros((1, 32, 32, 3), np.uint8), "depth": np.ones((1, 32, 32), np.float32),
           "goal": np.array([[2.0, 0.0]], np.float32)}
    assert np.isfinite(policy.act(obs)).all()


def test_data_without_rays_is_refused_for_a_ray_head(tmp_path, capsys):
    from tests.train.test_offline import _dataset
    data = _dataset(tmp_path / "d")
    assert data.rays_config() is None
    policy = build_policy("cpu-small", finetune_encoder=True, image_size=32, seed=0, aux_rays=RAYS)
    cfg = dataclasses.replace(OfflineConfig(), steps=1, data=str(tmp_path / "d"))
    with pytest.raises(InputError, match="clearance rays"):
        OfflineTrainer(cfg, policy, data, progress=False)
    assert main(["train", "offline", "--data", str(tmp_path / "d"), "--steps", "1", "--image-size", "32",
                 "--aux-rays", "true", "--run-root", str(tmp_path / "runs"), "--torch-threads", "1",
                 "--no-progress"]) != 0
    err = capsys.readouterr().err
    assert "OfflineConfig.aux_rays" in err and "--rays.num-rays" in err
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").rglob("model.safetensors"))


def test_env_rays_match_the_map_function(tmp_path):
    from navol.sim.camera import CameraConfig
    from navol.sim.env import NavEnv, NavEnvConfig
    from navol.nav.sampler import EpisodeSamplerConfig
    from navol.train.env_setup import env_clearance_rays
    from tests.sim.conftest import small_room_scene
    env = NavEnv(small_room_scene(1, "rays-room"), NavEnvConfig(
        num_envs=3, camera=CameraConfig(width=12, height=12),
        sampler=EpisodeSamplerConfig(min_geodesic=2.0, max_geodesic=6.0, min_keypoints=2)))
    env.reset(0)
    got = env_clearance_rays(env, RAYS)
    for e in range(3):  # each env on its own episode map (its randomised radius)
        np.testing.assert_array_equal(got[e], clearance_rays(env.wmaps[e], env.robot.poses[e:e + 1], RAYS)[0])
