"""Builders the training workflows share: the policy, its checkpoints, scenes and envs.

The training loops take these parts as arguments; this module is where the
CLI (and tests) make them from a config, so the loops never reach into other
packages' constructors themselves.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path
from typing import Any

import torch

from navol.errors import CheckpointError

logger = logging.getLogger(__name__)

__all__ = ["build_policy", "init_policy", "save_policy", "load_policy_weights", "generate_scenes",
           "env_image_size"]


def build_policy(preset: str, finetune_encoder: bool = False, image_size: int = 0):
    """A fresh ``NavPolicy`` of ``preset`` (``freeze_encoder = not finetune_encoder``).

    image_size: override the policy's input size in pixels (0 = the preset's).
    """
    from navol.policy import NavPolicy, policy_config
    cfg = policy_config(preset)
    repl: dict[str, Any] = {"freeze_encoder": not finetune_encoder}
    if image_size:
        repl["preprocess"] = dataclasses.replace(cfg.preprocess, image_size=image_size)
    return NavPolicy(dataclasses.replace(cfg, **repl))


def init_policy(init: str, preset: str, finetune_encoder: bool = False, image_size: int = 0):
    """``init = "scratch"`` -> :func:`build_policy`; else a checkpoint directory to start from.

    A loaded policy's encoder is frozen or trainable as ``finetune_encoder`` says
    (its weights are unchanged either way).
    """
    if init == "scratch":
        return build_policy(preset, finetune_encoder, image_size)
    from navol.policy import NavPolicy, load_checkpoint
    policy, _ = load_checkpoint(init)
    if policy.cfg.freeze_encoder == finetune_encoder:
        cfg = dataclasses.replace(policy.cfg, freeze_encoder=not finetune_encoder)
        fresh = NavPolicy(cfg)
        fresh.load_state_dict(policy.state_dict(), strict=True)
        policy = fresh
    logger.info("policy initialised from %s (preset %s)", init, policy.cfg.preset)
    return policy


def save_policy(policy, path: Path, training_state=None) -> Path:
    """Write a policy checkpoint (``navol.policy.save_checkpoint``) at ``path``."""
    from navol.policy import save_checkpoint
    module = policy.module if hasattr(policy, "module") else policy
    return save_checkpoint(path, module, training_state)


def load_policy_weights(policy, checkpoint: str | Path):
    """Load a checkpoint's weights into the existing ``policy`` (same config); return its TrainingState.

    The policy object (and so the optimizer's parameter references) is kept.
    """
    from navol.policy import load_checkpoint
    loaded, ts = load_checkpoint(checkpoint)
    a = dataclasses.replace(loaded.cfg, freeze_encoder=True)
    b = dataclasses.replace(policy.cfg, freeze_encoder=True)
    if a != b:
        raise CheckpointError(f"{checkpoint}: policy config differs from the run's "
                              f"(preset {loaded.cfg.preset!r} vs {policy.cfg.preset!r})")
    with torch.no_grad():
        policy.load_state_dict(loaded.state_dict(), strict=True)
    return ts


def generate_scenes(specs: list, size: float = 1.0) -> list:
    """The procedural scenes of ``specs`` (:class:`navol.train.schedule.SceneSpec`), in order."""
    from navol.train.schedule import generate_scenes as _gen
    return _gen(specs, size)


def env_image_size(cfg: Any) -> int:
    """The square image size the env renders for this training config (pixels)."""
    if getattr(cfg, "image_size", 0):
        return int(cfg.image_size)
    from navol.policy import policy_config
    return int(policy_config(cfg.policy_preset).preprocess.image_size)
