"""Choosing the main online update rule before the benchmark is seen: closed-loop validation in the
training pool.

The two seed-0 N checkpoints (``N-latest``, ``N-replay``) each drive the same episodes in the
target family's *training* scenes (seeds below the benchmark's reserved range, the benchmark's
robot and camera, its 120 s cap); the rule with the higher success rate becomes the main N, a tie
goes to the paper's rule (``latest``). The benchmark's scenes are never touched.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

from navol.config import check_range

logger = logging.getLogger(__name__)

__all__ = ["SelectionConfig", "validate_checkpoint", "choose_rule"]


@dataclasses.dataclass(frozen=True)
class SelectionConfig:
    """Closed-loop validation episodes of the rule selection."""

    envs: int = 96  # episodes (one per env), the same for every checkpoint
    seed: int = 424243  # env reset seed of the episodes
    max_time: float = 120.0  # episode cap [s] (the benchmark's)
    num_scenes: int = 40  # the training pool (scene seeds 0..num_scenes-1)
    scenes_per_build: int = 8  # the first scenes of the pool's schedule that the episodes run in

    def __post_init__(self) -> None:
        check_range(self, "envs", 1)
        check_range(self, "max_time", 0.0, lo_open=True)
        check_range(self, "num_scenes", 1)
        check_range(self, "scenes_per_build", 1)


def validate_checkpoint(checkpoint: str | Path, cfg: SelectionConfig) -> dict[str, float]:
    """``val/*`` of one checkpoint (1 sample, no ranking) on the selection episodes."""
    from navol.policy import load_checkpoint
    from navol.train.diagnostics import DiagnosticsConfig, closed_loop_validation
    from navol.train.env_setup import env_negative_safety, training_pool_env

    dcfg = DiagnosticsConfig(val_envs=cfg.envs, val_seed=cfg.seed, val_max_time=cfg.max_time, val_samples=1)
    policy, _ = load_checkpoint(checkpoint)
    res = closed_loop_validation(policy, lambda n: training_pool_env(n, cfg.max_time, cfg.num_scenes,
                                                                     cfg.scenes_per_build),
                                 dcfg, env_negative_safety)
    logger.info("selection: %s -> %s", checkpoint, res)
    return res


def choose_rule(results: dict[str, dict[str, float]]) -> str:
    """The rule with the highest ``val/success``; ties go to ``latest`` (the paper's rule)."""
    return max(sorted(results), key=lambda r: (results[r]["val/success"], r == "latest"))
