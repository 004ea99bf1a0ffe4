"""``WeightAverage``: an exponential moving average of a policy's weights over training.

The average, not the last iterate, is what a run saves as its model (diffusion_policy trains its
diffusion policies so: ``diffusion_policy/model/diffusion/ema_model.py``, ``EMAModel``). After
optimiser step ``t`` every floating-point entry of the module's state (parameters and buffers) is
moved toward the trained value,

    avg ← decay_t · avg + (1 − decay_t) · w,   decay_t = min(max_decay, 1 − (1 + t)^−power)

(``EMAModel.get_decay`` with ``inv_gamma`` 1: a warm-up, so the first steps do not drag a random
initialisation along; power 0.75, diffusion_policy's setting, reaches 0.998 after 3882 steps, an
average over the last ~500). Integer buffers are copied, not averaged.
"""

from __future__ import annotations

import contextlib
from typing import Iterator

import torch
from torch import nn

from navol.errors import CheckpointError

__all__ = ["WeightAverage", "ema_decay"]


def ema_decay(step: int, power: float, max_decay: float = 0.9999) -> float:
    """The decay after optimiser step ``step`` (1-based; 0 before the first step)."""
    if step <= 0:
        return 0.0
    return min(max_decay, 1.0 - (1.0 + step) ** -power)


class WeightAverage:
    """The running average of ``module``'s floating-point state (a copy; the module is not touched)."""

    def __init__(self, module: nn.Module, power: float, max_decay: float = 0.9999):
        self.power, self.max_decay, self.steps = float(power), float(max_decay), 0
        self.average = {k: v.detach().clone() for k, v in module.state_dict().items() if v.is_floating_point()}

    @torch.no_grad()
    def update(self, module: nn.Module) -> None:
        """Fold ``module``'s current state in, after one more optimiser step."""
        self.steps += 1
        d = ema_decay(self.steps, self.power, self.max_decay)
        state = module.state_dict()
        for k, avg in self.average.items():
            avg.lerp_(state[k].detach(), 1.0 - d)

    @contextlib.contextmanager
    def applied(self, module: nn.Module) -> Iterator[nn.Module]:
        """``module`` holding the average inside the block (to save or evaluate it), its own weights after."""
        trained = {k: v.detach().clone() for k, v in module.state_dict().items() if k in self.average}
        module.load_state_dict(self.average, strict=False)
        try:
            yield module
        finally:
            module.load_state_dict(trained, strict=False)

    def state(self, module: nn.Module) -> tuple[dict[str, torch.Tensor], int]:
        """What a resume needs beside a checkpoint whose model is the average: (``module``'s own
        floating-point weights, the number of steps averaged)."""
        return {k: v.detach().cpu().clone() for k, v in module.state_dict().items() if k in self.average}, self.steps

    def restore(self, module: nn.Module, trained: dict[str, torch.Tensor], steps: int) -> None:
        """Resume: ``module`` holds the saved average (the checkpoint's model); it gets back its trained
        weights ``trained`` and this average the model's."""
        missing = set(self.average) - set(trained)
        if missing:
            raise CheckpointError(f"weight average: the saved trained weights lack {sorted(missing)[:3]}")
        self.average = {k: v.detach().clone() for k, v in module.state_dict().items() if k in self.average}
        module.load_state_dict({k: trained[k] for k in self.average}, strict=False)
        self.steps = int(steps)
