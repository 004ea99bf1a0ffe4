"""The learning rate over a run: a factor of the configured rate after each optimiser step.

``constant`` keeps the rate; ``cosine`` anneals it to 0 over the run's ``steps`` on a half cosine,
``0.5 · (1 + cos(π · t / T))`` before step ``t + 1`` of ``T`` (diffusion_policy's default schedule,
``lr_scheduler: cosine`` in its training configs, through ``diffusers.optimization.get_scheduler``;
there after a warm-up, here without one so that it changes only the end of a run). The last
updates of an annealed run are small, so its final checkpoints differ little; a constant rate
keeps taking full steps to the end. The factor is a pure function of the step count, so a resumed
run continues on the same curve; a run stopped by a time limit ends before the rate reaches 0.
"""

from __future__ import annotations

import math

__all__ = ["LR_SCHEDULES", "lr_factor"]

#: the schedules ``lr_factor`` knows
LR_SCHEDULES = ("constant", "cosine")


def lr_factor(schedule: str, step: int, total: int) -> float:
    """The learning-rate multiplier for the update that follows ``step`` completed updates of ``total``.

    ``constant``: 1. ``cosine``: 1 at step 0, 0.5 halfway, ``0.5 (1 + cos(π (T − 1) / T))`` for the
    last update (never exactly 0: every update moves the weights). Raises ValueError for another name
    or a step outside [0, total).
    """
    if schedule not in LR_SCHEDULES:
        raise ValueError(f"lr schedule must be one of {', '.join(LR_SCHEDULES)}, got {schedule!r}")
    if not 0 <= step < total:
        raise ValueError(f"step must lie in [0, {total}), got {step}")
    if schedule == "constant":
        return 1.0
    return 0.5 * (1.0 + math.cos(math.pi * step / total))
