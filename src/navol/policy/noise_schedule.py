"""Diffusion noise schedule (diffusers) and the samplers chosen at inference time.

Training follows NavDP: ``DDPMScheduler(num_train_timesteps=10,
beta_schedule="squaredcos_cap_v2", clip_sample=True, prediction_type="epsilon")``.
At inference the sampler (``"ddpm"`` or ``"ddim"``) and its step count are
free, provided the steps do not exceed the training steps; DDIM uses
"trailing" spacing so that few steps still start from the noisiest level.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from navol.config import check_choice, check_range
from navol.errors import ConfigError

__all__ = ["NoiseScheduleConfig", "NoiseSchedule", "SAMPLERS"]

SAMPLERS = ("ddpm", "ddim")


@dataclass(frozen=True)
class NoiseScheduleConfig:
    """The training noise schedule (fixed by the checkpoint)."""

    num_train_timesteps: int = 10  # DDPM training steps (NavDP: 10)
    beta_schedule: str = "squaredcos_cap_v2"  # diffusers beta schedule name
    clip_sample: bool = True  # clip the predicted x0 to [-1, 1] in each step (NavDP: True)

    def __post_init__(self) -> None:
        check_range(self, "num_train_timesteps", 1, 1000)
        check_choice(self, "beta_schedule", ("linear", "scaled_linear", "squaredcos_cap_v2"))


class NoiseSchedule:
    """Forward noising for the loss and reverse samplers for inference."""

    def __init__(self, cfg: NoiseScheduleConfig):
        from diffusers import DDPMScheduler  # heavy import kept lazy

        self.cfg = cfg
        with torch.device("cpu"):  # real numbers even when the policy is built on the meta device for loading
            self.train = DDPMScheduler(num_train_timesteps=cfg.num_train_timesteps,
                                       beta_schedule=cfg.beta_schedule, clip_sample=cfg.clip_sample,
                                       prediction_type="epsilon")
        self._samplers: dict[tuple[str, int], object] = {}

    @property
    def num_train_timesteps(self) -> int:
        return self.cfg.num_train_timesteps

    def add_noise(self, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """q(x_t | x_0): x0, noise (B, ...) float32, t (B,) int64 -> (B, ...)."""
        return self.train.add_noise(x0, noise, t)

    def sampler(self, kind: str, steps: int):
        """A diffusers scheduler of ``kind`` ("ddpm"/"ddim") set to ``steps`` steps.

        Raises ConfigError for an unknown kind or ``steps`` outside
        [1, num_train_timesteps].
        """
        if kind not in SAMPLERS:
            raise ConfigError(f"sampler: must be one of {SAMPLERS}, got {kind!r}")
        if not 1 <= int(steps) <= self.num_train_timesteps:
            raise ConfigError(f"inference steps: must be in [1, {self.num_train_timesteps}] "
                              f"(the training steps), got {steps}")
        key = (kind, int(steps))
        if key not in self._samplers:
            if kind == "ddpm":
                from diffusers import DDPMScheduler
                s = DDPMScheduler.from_config(self.train.config)
            else:
                from diffusers import DDIMScheduler
                s = DDIMScheduler.from_config(self.train.config, timestep_spacing="trailing")
            s.set_timesteps(int(steps))
            self._samplers[key] = s
        return self._samplers[key]

    def step(self, sampler, eps: torch.Tensor, t: int, x: torch.Tensor,
             generator: torch.Generator | None) -> torch.Tensor:
        """One reverse step x_t -> x_{t-1} with the given sampler (DDIM: eta = 0)."""
        return sampler.step(model_output=eps, timestep=int(t), sample=x, generator=generator).prev_sample
