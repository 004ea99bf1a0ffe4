"""Critic-value calibration for the NavDP-compatible routes: what NavDP's stop threshold means here.

NavDP's clients reset the navigator with a stop threshold (-3 in NavDP's
``eval_pointgoal_wheeled.py``, -0.5 as its client's default); its server turns the robot in
place when the best critic value falls below it. The value is NavDP's safety score
``-sum_i 1[d_i < 0.5 m] + 0.1 * sum_i (d_{i+1} - d_i)`` (NavOL paper, eq. for v'), predicted by
NavDP's critic for its own ~3 m trajectories in its own scenes. A checkpoint trained here
predicts the same score for 6 m trajectories in tighter procedural interiors: the expert's own
plans score a median of about -6, so NavDP's -3 would stop nearly every plan and the robot
would stand still.

The calibration is an offset stored in the checkpoint (``inference.navdp_value_offset``) that
the NavDP-compatible routes add to every critic value they use and return. It is measured in
closed loop: the checkpoint drives fixed episodes in *training-pool* scenes (never the
benchmark's) with its own inference settings and the benchmark's robot and camera, and the
offset puts NavDP's threshold (``target``, -3) at the ``quantile`` (5 %) of the critic values of
the plans it executed: with NavDP's default threshold the robot turns in place on the steps
where its plan is among its least safe 5 %, as NavDP's robot does where its critic sees no safe
way ahead. Native ``/v1/plan`` returns raw values and applies no offset.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from pathlib import Path

import numpy as np

from navol.config import check_range

logger = logging.getLogger(__name__)

__all__ = ["CalibrationConfig", "closed_loop_values", "navdp_offset", "write_offset", "describe"]


@dataclasses.dataclass(frozen=True)
class CalibrationConfig:
    """Closed-loop episodes and the quantile of the NavDP stop-value calibration."""

    quantile: float = 0.05  # NavDP's threshold goes to this quantile of the executed plans' critic values
    target: float = -3.0  # NavDP's stop threshold (eval_pointgoal_wheeled.py) that the quantile maps to
    envs: int = 32  # parallel envs (one episode each at a time)
    steps: int = 200  # control steps driven (envs x steps values)
    seed: int = 515151  # env reset seed of the calibration episodes
    max_time: float = 120.0  # episode cap [s] (the benchmark's)
    num_scenes: int = 40  # the training pool: scene seeds 0..num_scenes-1
    scenes_per_build: int = 8  # the first scenes of the pool's schedule that the episodes run in

    def __post_init__(self) -> None:
        check_range(self, "quantile", 0.0, 1.0, lo_open=True, hi_open=True)
        check_range(self, "envs", 1)
        check_range(self, "steps", 1)
        check_range(self, "max_time", 0.0, lo_open=True)
        check_range(self, "num_scenes", 1)
        check_range(self, "scenes_per_build", 1)


def navdp_offset(values: np.ndarray, cfg: CalibrationConfig) -> float:
    """The offset that maps the ``cfg.quantile`` of ``values`` (critic values, any shape) to ``cfg.target``."""
    v = np.asarray(values, np.float64).reshape(-1)
    v = v[np.isfinite(v)]
    if v.size == 0:
        raise ValueError("navdp_offset: no finite critic values")
    return float(cfg.target - np.quantile(v, cfg.quantile))


def closed_loop_values(policy, cfg: CalibrationConfig) -> np.ndarray:
    """Critic values (envs x steps,) of the plans ``policy`` executes, with its own inference settings
    (sample count, ranking), in training-pool scenes with the benchmark's robot and camera."""
    import torch  # the config and the offset need no torch

    from navol.train.env_setup import training_pool_env

    env = training_pool_env(cfg.envs, cfg.max_time, cfg.num_scenes, cfg.scenes_per_build)
    policy.eval()
    policy.reset()
    gen = torch.Generator().manual_seed(cfg.seed)
    out = env.reset(seed=cfg.seed)
    obs = out[0] if isinstance(out, tuple) else out
    values = []
    try:
        for _ in range(cfg.steps):
            with torch.no_grad():
                plan = policy.plan(obs, generator=gen, score=True)  # the checkpoint's own inference settings
            values.append(plan.values[torch.arange(plan.best.shape[0]), plan.best].numpy())
            obs, _r, term, trunc, _info = env.step(plan.trajectory.numpy().astype(np.float32))
            done = np.nonzero(np.asarray(term, bool) | np.asarray(trunc, bool))[0]
            if done.size:
                policy.reset(done)
    finally:
        if hasattr(env, "close"):
            env.close()
        policy.reset()
    return np.concatenate(values)


def describe(values: np.ndarray, offset: float, cfg: CalibrationConfig, before: float) -> str:
    """Two lines on a calibration: the critic values' quantiles and what the offset does with NavDP's threshold
    (``before``: the offset the checkpoint held)."""
    qs = (0.01, 0.05, 0.25, 0.5, 0.75, 0.99)
    q = np.quantile(values, qs)
    return (f"critic values of {values.size} executed plans (training-pool closed loop): "
            + ", ".join(f"q{int(100 * p)} {v:.2f}" for p, v in zip(qs, q))
            + f"\nnavdp_value_offset = {offset:.3f} (maps q{100 * cfg.quantile:g} to {cfg.target:g}; NavDP's threshold "
            f"then stops {100 * np.mean(values + offset < cfg.target):.1f} % of these plans; the checkpoint holds "
            f"{before:.3f})")


def write_offset(checkpoint: str | Path, offset: float, cfg: CalibrationConfig, plans: int,
                 command: str | None = None) -> Path:
    """Store ``offset`` as the checkpoint's ``inference.navdp_value_offset`` with how it was measured
    (``calibration`` in its config.json: ``command``, by default ``navol policy calibrate CHECKPOINT --write``,
    the config and the number of plans); the checkpoint is reloaded strictly afterwards. Returns the file."""
    from navol.atomic import write_atomic
    from navol.policy import load_checkpoint

    path = Path(checkpoint) / "config.json"
    meta = json.loads(path.read_text())
    meta["config"]["inference"]["navdp_value_offset"] = round(offset, 4)
    meta.setdefault("calibration", {})["navdp_value_offset"] = {
        "command": command or f"navol policy calibrate {checkpoint} --write", **dataclasses.asdict(cfg),
        "plans": int(plans)}
    write_atomic(path, json.dumps(meta, indent=2) + "\n")
    load_checkpoint(checkpoint)  # still a valid, strict checkpoint
    return path
