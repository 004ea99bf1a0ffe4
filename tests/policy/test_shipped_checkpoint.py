"""The shipped checkpoint checkpoints/cpu-small-v2, its predecessor cpu-small-v1 and the cpu-small-v2 recipe's
first candidate (committed in results/cpu-small-v2) load strictly and act (no data needed: they are in the repo)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from navol.policy import load_checkpoint
from navol.sim.camera import CameraConfig

ROOT = Path(__file__).resolve().parents[2]
CKPT = ROOT / "checkpoints" / "cpu-small-v1"
V2 = ROOT / "checkpoints" / "cpu-small-v2"


def test_shipped_checkpoint_carries_its_recipe():
    policy, state = load_checkpoint(CKPT)
    assert state is None  # shipped without optimizer state
    assert policy.cfg.inference.num_samples == 1 and policy.cfg.inference.rank is False  # what the benchmark measured
    meta = json.loads((CKPT / "training.json").read_text())
    assert meta["command"].startswith("python benchmarks/recipe_cpu_small_v1.py") and meta["wall_minutes"] > 0


def test_v2_carries_its_recipe_its_benchmark_result_and_its_calibration():
    policy, state = load_checkpoint(V2)
    assert state is None and policy.cfg.inference.num_samples == 1 and policy.cfg.inference.rank is False
    assert policy.cfg.inference.stop_rule == "none" and policy.cfg.inference.navdp_value_offset > 0  # calibrated
    meta = json.loads((V2 / "training.json").read_text())
    assert meta["command"].startswith("python benchmarks/recipe_cpu_small_v2.py --stage ")
    assert meta["checkpoint_of"] == f"prior/{meta['lever']}" and "v2 higher (the CI excludes 0)" in meta["benchmark"]
    assert "(the CI excludes 0)" in meta["against_shipped"]  # it beat the policy it replaced on the benchmark
    from navol.cli.demo import SHIPPED
    assert SHIPPED == V2.name  # the demo runs the shipped policy


@pytest.mark.parametrize("ckpt", [V2, CKPT, ROOT / "results" / "cpu-small-v2" / "prior" / "recovery" / "checkpoint"],
                         ids=["cpu-small-v2", "cpu-small-v1", "v2-first-candidate"])
def test_checkpoint_loads_strictly_and_acts_on_a_fixture_observation(ckpt):
    policy, _ = load_checkpoint(ckpt)  # strict: every key and shape must match its config
    assert policy.cfg.name == "cpu-small" and policy.cfg.compressor.kind == "grid"
    assert (ckpt / "model.safetensors").stat().st_size < 20e6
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
