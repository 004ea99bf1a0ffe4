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

import numpy as np
import torch

from navol.errors import CheckpointError

logger = logging.getLogger(__name__)

__all__ = ["build_policy", "init_policy", "save_policy", "load_policy_weights", "generate_scenes",
           "env_config", "env_factory", "env_image_shape", "env_state", "env_negative_safety", "env_manifest"]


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
    loaded, _ = load_checkpoint(init)
    # a fresh module with the checkpoint's weights: the encoder's trainability follows finetune_encoder
    policy = NavPolicy(dataclasses.replace(loaded.cfg, freeze_encoder=not finetune_encoder))
    policy.load_state_dict(loaded.state_dict(), strict=True)
    logger.info("policy initialised from %s (preset %s)", init, policy.cfg.name)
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
                              f"(preset {loaded.cfg.name!r} vs {policy.cfg.name!r})")
    with torch.no_grad():
        policy.load_state_dict(loaded.state_dict(), strict=True)
    return ts


def generate_scenes(specs: list, size: float = 1.0) -> list:
    """The procedural scenes of ``specs`` (:class:`navol.train.schedule.SceneSpec`), in order."""
    from navol.train.schedule import generate_scenes as _gen
    return _gen(specs, size)


def env_config(cfg: Any):
    """The NavEnvConfig of a training/collection config with ``num_envs`` applied."""
    return dataclasses.replace(cfg.env, num_envs=int(cfg.num_envs))


def env_factory(cfg: Any):
    """``make_env(scenes, num_envs)`` building a ``navol.sim.NavEnv`` over ``scenes`` (stacked)."""
    def make_env(scenes: list, num_envs: int):
        from navol.sim.env import NavEnv
        return NavEnv.from_scenes(scenes, dataclasses.replace(cfg.env, num_envs=int(num_envs)))
    return make_env


def env_image_shape(cfg: Any) -> tuple[int, int]:
    """(H, W) of the images the config's env renders."""
    return int(cfg.env.camera.height), int(cfg.env.camera.width)


def env_state(env) -> dict:
    """World poses (N, 3) float32 of a NavEnv's robots, for the dataset."""
    return {"poses": np.asarray(env.robot.poses, dtype=np.float32)}


def env_negative_safety(env, trajs: np.ndarray) -> np.ndarray:
    """Safety (N, S) float32 of base-frame trajectories (N, S, K, 3) on each env's episode map.

    Same score and parameters as the expert's label safety (``env.expert.cfg.safety``).
    """
    from navol.nav.safety import trajectory_safety
    return trajectory_safety(list(env.wmaps), env.robot.poses, trajs, env.expert.cfg.safety)


def env_manifest(env) -> dict:
    """Camera, robot and randomisation parameters of a NavEnv, for dataset manifests."""
    from navol.config import to_dict
    k = env.intrinsics
    cam = {"width": int(k.width), "height": int(k.height), "fx": float(k.fx), "fy": float(k.fy),
           "cx": float(k.cx), "cy": float(k.cy), **to_dict(env.cfg.camera)}
    return {"camera": cam, "robot": to_dict(env.cfg.robot), "env": to_dict(env.cfg)}
