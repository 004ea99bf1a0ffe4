"""The shipped checkpoint checkpoints/cpu-small-v1 loads strictly and acts (no data needed: it is in the repo)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from navol.policy import load_checkpoint
from navol.sim.camera import CameraConfig

ROOT = Path(__file__).resolve().parents[2]
CKPT = ROOT / "checkpoints" / "cpu-small-v1"


def test_shipped_checkpoint_loads_strictly_and_acts_on_a_fixture_observation():
    policy, state = load_checkpoint(CKPT)  # strict: every key and shape must match its config
    assert state is None  # shipped without optimizer state
    assert policy.cfg.name == "cpu-small" and policy.cfg.compressor.kind == "grid"
    assert (CKPT / "model.safetensors").stat().st_size < 20e6
    meta = json.loads((CKPT / "training.json").read_text())
    assert meta["command"].startswith("python benchmarks/recipe_cpu_small_v1.py") and meta["wall_minutes"] > 0
    rng = np.random.default_rng(0)
    cam = CameraConfig(width=96, height=96)  # the benchmark's camera
    obs = {"rgb": rng.integers(0, 256, (2, cam.height, cam.width, 3), dtype=np.uint8),
           "depth": rng.uniform(0.3, 4.0, (2, cam.height, cam.width)).astype(np.float32),
           "goal": np.array([[3.0, 1.0], [-2.0, 4.0]], np.float32)}
    policy.eval()
    with torch.no_grad():
        traj = policy.act(obs)
    assert traj.shape == (2, 24, 3) and traj.dtype == np.float32 and np.isfinite(traj).all()
    steps = np.diff(np.concatenate([np.zeros((2, 1, 3), np.float32), traj], 1), axis=1)
    assert np.abs(steps[..., :2]).max() <= 0.25 + 1e-5
