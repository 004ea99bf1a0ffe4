"""Episode recording in a NavEnv, its pictures and mp4, and ``navol viz episode``."""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

import imageio.v2 as imageio
import numpy as np
import pytest
import torch
from PIL import Image

from navol.cli import viz as viz_cli
from navol.policy import NavPolicy, policy_config, save_checkpoint
from navol.sim.camera import CameraConfig
from navol.sim.env import FixedEpisode, NavEnv, NavEnvConfig
from navol.viz.episode import record_episode, write_episode
from tests.conftest import make_room, single_torch_thread


@pytest.fixture(scope="module", autouse=True)
def one_torch_thread():
    """One intra-op thread while this module runs (restored after): on a shared, oversubscribed CPU
    two spinning OpenMP threads made a cpu-small plan ~20x slower (median 0.18 s vs 3.5 s, A/B)."""
    with single_torch_thread():
        yield


def _room():
    return make_room(6.0, boxes=[((2.5, 2.0, 0.0), (3.5, 3.0, 1.0))])


def _cfg() -> NavEnvConfig:
    return NavEnvConfig(num_envs=1, camera=CameraConfig(width=48, height=40), expert_labels=False)


def test_record_and_write_episode(tmp_path):
    env = NavEnv(_room(), replace(_cfg(), randomize=replace(_cfg().randomize, start_goal=False, camera_pitch=False)),
                 episodes=[FixedEpisode(0, (1.0, 1.0, 0.6), (4.5, 4.5))])
    torch.manual_seed(0)
    policy = NavPolicy(policy_config("cpu-small")).eval()
    rec = record_episode(env, policy, seed=1, max_steps=4, num_samples=5)
    assert rec.num_steps == 4 and rec.candidates.shape == (4, 5, 24, 3) and rec.values.shape == (4, 5)
    assert rec.poses.shape == (5, 3) and np.allclose(rec.poses[0], [1.0, 1.0, 0.6])
    assert len(rec.expert_path) >= 2 and np.allclose(rec.expert_path[-1], [4.5, 4.5], atol=0.1)
    files = write_episode(rec, env.wmaps[0], tmp_path, map_px=240)
    for key in ("topdown", "camera_first", "camera_mid", "camera_last", "video", "summary"):
        assert files[key].is_file() and files[key].stat().st_size > 500, key
    top = np.asarray(Image.open(files["topdown"]))
    cam = np.asarray(Image.open(files["camera_first"]))
    assert top.shape[0] >= 480 and top.std() > 20
    assert cam.shape[:2] == (160, 192) and cam.std() > 5
    frames = imageio.mimread(files["video"])
    assert len(frames) == 4 and frames[0].shape[1] == 192 + 240 and np.std(frames[-1]) > 10
    summary = json.loads(files["summary"].read_text())
    assert summary["steps"] == 4 and summary["result"]["reason"] == "max_steps"


def test_viz_episode_cli(tmp_path, capsys):
    scene_path = tmp_path / "room.npz"
    _room().save(scene_path)
    torch.manual_seed(0)
    ckpt = save_checkpoint(tmp_path / "ckpt", NavPolicy(policy_config("cpu-small")))
    p = argparse.ArgumentParser()
    viz_cli.register(p.add_subparsers())
    args = p.parse_args(["viz", "episode", "--checkpoint", str(ckpt), "--scene", str(scene_path), "--episode",
                         "1,1,0.6,4.5,4.5", "--out", str(tmp_path / "out"), "--max-steps", "3", "--samples", "4",
                         "--sampler", "ddim", "--steps", "3", "--no-video", "--camera.width", "40",
                         "--camera.height", "32", "--torch-threads", "0"])
    assert args.func(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["result"]["steps"] == 3 and "video" not in out["files"]
    assert (tmp_path / "out" / "topdown.png").is_file() and (tmp_path / "out" / "camera_last.png").is_file()
    with pytest.raises(Exception, match="--episode"):
        viz_cli.parse_episode("1,2,3", 0)
