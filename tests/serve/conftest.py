"""A real uvicorn policy server on loopback with a freshly initialised cpu-small checkpoint."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from navol.policy import NavPolicy, load_checkpoint, policy_config, save_checkpoint
from navol.serve.server import ServerConfig, ServerThread, create_app
from navol.serve.service import PolicyService, ServiceConfig
from navol.sim.camera import Intrinsics
from tests.conftest import single_torch_thread

B, H, W = 2, 24, 32
INTR = Intrinsics.from_hfov(W, H)


def small_checkpoint(directory) -> str:
    """cpu-small with every goal type, saved and returned as a checkpoint directory."""
    torch.manual_seed(0)
    cfg = replace(policy_config("cpu-small"), goal_types=("point", "image", "pixel", "none"))
    return str(save_checkpoint(directory, NavPolicy(cfg)))


@pytest.fixture(scope="module", autouse=True)
def one_torch_thread():
    """One intra-op thread while this module runs (restored after): on a shared, oversubscribed CPU
    two spinning OpenMP threads made a cpu-small plan ~20x slower (median 0.18 s vs 3.5 s, A/B)."""
    with single_torch_thread():
        yield


@pytest.fixture(scope="session")
def checkpoint_dir(tmp_path_factory) -> str:
    return small_checkpoint(tmp_path_factory.mktemp("serve") / "ckpt")


@pytest.fixture(scope="session")
def service(checkpoint_dir) -> PolicyService:
    policy, _ = load_checkpoint(checkpoint_dir)
    return PolicyService(policy, ServiceConfig(num_samples=16, seed=0, torch_threads=0))


@pytest.fixture(scope="session")
def server(service):
    app = create_app(service, ServerConfig(max_body_mb=4.0))
    with ServerThread(app) as st:
        yield st


def frames(b: int = B, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Random (b, H, W, 3) uint8 RGB and (b, H, W) float32 depth in [0.2, 4] m."""
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, (b, H, W, 3), dtype=np.uint8)
    depth = rng.uniform(0.2, 4.0, (b, H, W)).astype(np.float32)
    return rgb, depth
