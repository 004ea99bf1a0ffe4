"""The policy of a training run: built fresh from a preset, started from a checkpoint, saved and reloaded.

The training loops take the policy as an argument; the CLI (and tests) make it here.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path
from typing import Any

import torch

from navol.errors import CheckpointError, ConfigError
from navol.policy.checkpoint import load_checkpoint, save_checkpoint
from navol.policy.policy import NavPolicy
from navol.policy.presets import policy_config

logger = logging.getLogger(__name__)

__all__ = ["NETWORK_OVERRIDES", "build_policy", "init_policy", "save_policy", "load_policy_weights", "init_seed", "seed_torch"]

#: stream tags of :func:`init_seed`: the initial weights, and torch's global RNG during training
_INIT_STREAM, _GLOBAL_STREAM = 0x1417, 0x6107


def init_seed(seed: int, stream: int = _INIT_STREAM) -> int:
    """A 63-bit torch seed derived from a run's master ``seed`` and a stream tag (stable across machines)."""
    import numpy as np
    return int(np.random.SeedSequence([int(seed), int(stream)]).generate_state(2, np.uint64)[0] >> np.uint64(1))


def seed_torch(seed: int) -> None:
    """Seed torch's global RNG (dropout and any unseeded draw) from a run's master ``seed``.

    Every rank gets the same stream; the run's own generators (episodes, minibatch order,
    diffusion noise) are seeded separately per rank by the trainers.
    """
    torch.manual_seed(init_seed(seed, _GLOBAL_STREAM))


#: network overrides of a policy built from scratch (``network=`` of :func:`build_policy`)
NETWORK_OVERRIDES = ("memory_size", "memory_stride", "patch")


def build_policy(preset: str, finetune_encoder: bool = False, image_size: int = 0, seed: int | None = None,
                 aux_rays=None, network: dict[str, int] | None = None, aux_ctg=None):
    """A fresh ``NavPolicy`` of ``preset`` (``freeze_encoder = not finetune_encoder``).

    image_size: override the policy's input size in pixels (0 = the preset's).
    network: overrides by name (:data:`NETWORK_OVERRIDES`; 0 = the preset's): ``memory_size`` and
    ``memory_stride`` of the frame memory, ``patch`` the pixels per token side of the RGB and depth encoders.
    aux_rays: a ``ClearanceRaysConfig`` the policy learns to predict (a ray head), None = the preset's;
    aux_ctg: likewise a ``CostToGoConfig`` (a cost-to-go head).
    seed: the initial weights are drawn from ``init_seed(seed)`` (bit-identical for the same seed
    on the same machine and thread count; torch's global RNG is left as it was); ``None`` draws
    them from torch's global RNG.
    """
    cfg = policy_config(preset)
    repl: dict[str, Any] = {"freeze_encoder": not finetune_encoder}
    if image_size:
        repl["preprocess"] = dataclasses.replace(cfg.preprocess, image_size=image_size)
    for name, aux in (("aux_rays", aux_rays), ("aux_ctg", aux_ctg)):
        if aux is not None:
            repl[name] = aux
    for name, value in (network or {}).items():
        if name not in NETWORK_OVERRIDES:
            raise ConfigError(f"network: {name!r} is not one of {NETWORK_OVERRIDES}")
        if value and name == "patch":
            for enc in ("rgb_encoder", "depth_encoder"):
                repl[enc] = dataclasses.replace(getattr(cfg, enc), patch=int(value))
        elif value:
            repl[name] = int(value)
    if seed is None:
        return NavPolicy(dataclasses.replace(cfg, **repl))
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(init_seed(seed))
        return NavPolicy(dataclasses.replace(cfg, **repl))


def init_policy(init: str, preset: str, finetune_encoder: bool = False, image_size: int = 0,
                seed: int | None = None, aux_rays=None, network: dict[str, int] | None = None, aux_ctg=None):
    """``init = "scratch"`` -> :func:`build_policy` (initial weights from ``seed``, ray head from
    ``aux_rays``, cost-to-go head from ``aux_ctg``); else a checkpoint directory to start from (its own
    heads, if any).

    A loaded policy's encoder is frozen or trainable as ``finetune_encoder`` says
    (its weights are unchanged either way).
    """
    if init == "scratch":
        return build_policy(preset, finetune_encoder, image_size, seed, aux_rays, network, aux_ctg)
    loaded, _ = load_checkpoint(init)
    # a fresh module with the checkpoint's weights: the encoder's trainability follows finetune_encoder
    policy = NavPolicy(dataclasses.replace(loaded.cfg, freeze_encoder=not finetune_encoder))
    policy.load_state_dict(loaded.state_dict(), strict=True)
    logger.info("policy initialised from %s (preset %s)", init, policy.cfg.name)
    return policy


def save_policy(policy, path: Path, training_state=None) -> Path:
    """Write a policy checkpoint (``navol.policy.save_checkpoint``) at ``path``."""
    module = policy.module if hasattr(policy, "module") else policy
    return save_checkpoint(path, module, training_state)


def load_policy_weights(policy, checkpoint: str | Path):
    """Load a checkpoint's weights into the existing ``policy`` (same config); return its TrainingState.

    The policy object (and so the optimizer's parameter references) is kept.
    """
    loaded, ts = load_checkpoint(checkpoint)
    a = dataclasses.replace(loaded.cfg, freeze_encoder=True)
    b = dataclasses.replace(policy.cfg, freeze_encoder=True)
    if a != b:
        raise CheckpointError(f"{checkpoint}: policy config differs from the run's "
                              f"(preset {loaded.cfg.name!r} vs {policy.cfg.name!r})")
    with torch.no_grad():
        policy.load_state_dict(loaded.state_dict(), strict=True)
    return ts
