"""Tiny policy configs and observations made in code."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from navol.policy.compressor import CompressorConfig
from navol.policy.denoiser import DenoiserConfig
from navol.policy.encoder import EncoderConfig
from navol.policy.policy import NavPolicy, NavPolicyConfig
from navol.policy.preprocess import PreprocessConfig
from tests.conftest import single_torch_thread


def tiny_config(**kw) -> NavPolicyConfig:
    """A few-thousand-parameter policy: 32 px, width 32, 2 layers."""
    enc = EncoderConfig(kind="conv", width=32, patch=8, hidden=8)
    cfg = NavPolicyConfig(
        name="tiny", d_model=32, memory_size=2, goal_types=("point", "image", "pixel", "none"),
        preprocess=PreprocessConfig(image_size=32), rgb_encoder=enc, depth_encoder=enc, goal_encoder=enc,
        compressor=CompressorConfig(num_queries=4, num_layers=1, num_heads=2, dim_ff=32),
        denoiser=DenoiserConfig(num_layers=2, num_heads=2, dim_ff=64, goal_slots=1, waypoints_per_token=2))
    return replace(cfg, **kw)


def make_obs(n: int = 3, h: int = 24, w: int = 32, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    return {"rgb": rng.integers(0, 256, (n, h, w, 3), dtype=np.uint8),
            "depth": rng.uniform(0.0, 6.0, (n, h, w)).astype(np.float32),
            "goal": rng.uniform(-4, 4, (n, 2)).astype(np.float32),
            "image_goal": rng.integers(0, 256, (n, h, w, 3), dtype=np.uint8),
            "pixel_goal": rng.uniform(0, w, (n, 2)).astype(np.float32)}


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Run policy tests on one torch thread, restored afterwards: on a CPU shared with other
    jobs, OpenMP barriers of tiny ops stall badly (measured: 24 s vs 210 s for the overfit test)."""
    with single_torch_thread():
        yield


@pytest.fixture
def tiny_policy() -> NavPolicy:
    torch.manual_seed(0)
    return NavPolicy(tiny_config()).eval()
