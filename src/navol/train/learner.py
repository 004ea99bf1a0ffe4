"""The learner: optimizer steps of the policy's actor + critic loss, DDP-aware.

Both training workflows use it: the online loop runs ``update`` over a
:class:`~navol.train.storage.RolloutStorage` (E epochs of minibatches), the
offline loop calls ``step`` on batches it loads. The policy is any module with
``loss(tokens, goal, expert, safety, valid, generator=None) -> {"actor", "critic", ...}``
(``navol.policy.NavPolicy``); the learner forms ``actor + critic_weight * critic``,
clips the gradient norm and steps Adam. Under torch.distributed the loss runs
through a DistributedDataParallel wrapper, so gradients are averaged over ranks
and every rank's parameters stay identical.
"""

from __future__ import annotations

import inspect
import logging
import time
from dataclasses import dataclass

import torch
from torch import nn

from navol.config import check_choice, check_range
from navol.train.distributed import DistContext, all_reduce_mean, wrap_ddp
from navol.train.storage import Minibatch, RolloutStorage

logger = logging.getLogger(__name__)

__all__ = ["LearnerConfig", "Learner", "PolicyLoss", "ONLINE_OPTIMIZER", "OFFLINE_OPTIMIZER"]


@dataclass(frozen=True)
class LearnerConfig:
    """Optimisation settings; the defaults are the online loop's (:data:`ONLINE_OPTIMIZER`)."""

    lr: float = 1e-4  # learning rate
    weight_decay: float = 0.0  # weight decay (decoupled with adamw)
    max_grad_norm: float = 1.0  # gradient-norm clip (0 = no clipping)
    critic_weight: float = 0.01  # lambda: total loss = actor + lambda * critic
    optimizer: str = "adam"  # 'adam' or 'adamw'
    aux_weight: float = 1.0  # weight of each auxiliary loss (clearance rays, cost-to-go probes: a policy with the
                             # head, on data with the target)

    def __post_init__(self) -> None:
        check_range(self, "lr", 0.0, lo_open=True)
        check_range(self, "weight_decay", 0.0)
        check_range(self, "max_grad_norm", 0.0)
        check_range(self, "critic_weight", 0.0)
        check_choice(self, "optimizer", ("adam", "adamw"))
        check_range(self, "aux_weight", 0.0)


#: The optimiser defaults of the two trainers (their ``cpu-small`` presets), set only here:
#: :class:`~navol.train.config.OnlineConfig` and :class:`~navol.train.config.OfflineConfig`
#: take their ``lr`` / ``weight_decay`` / ``max_grad_norm`` / ``critic_weight`` defaults from
#: these. The online loop steps Adam on each fresh rollout; offline pretraining runs AdamW at
#: a higher rate over a fixed dataset. lambda = 0.01 for both: the sum-reduced safety
#: targets span ~-24..1, so the critic MSE is ~100x the actor's (the paper preset uses 0.1).
ONLINE_OPTIMIZER = LearnerConfig(lr=1e-4, weight_decay=0.0, max_grad_norm=1.0, critic_weight=0.01, optimizer="adam")
OFFLINE_OPTIMIZER = LearnerConfig(lr=3e-4, weight_decay=1e-4, max_grad_norm=1.0, critic_weight=0.01,
                                  optimizer="adamw")


class PolicyLoss(nn.Module):
    """``forward(...) = policy.loss(...)`` so that DDP sees the loss as its forward pass.

    DDP only synchronises gradients for computations that go through the
    wrapped module's ``forward``; calling ``policy.loss`` directly would skip it.
    """

    def __init__(self, policy: nn.Module):
        super().__init__()
        self.policy = policy
        params = inspect.signature(policy.loss).parameters
        self._takes_generator = "generator" in params
        self._takes_critic_trajs = "critic_trajs" in params
        self._takes_rays = "rays" in params
        self._takes_ctg = "ctg" in params
        self._takes_with_critic = "with_critic" in params

    def forward(self, tokens: torch.Tensor, goal: torch.Tensor, expert: torch.Tensor,
                safety: torch.Tensor, valid: torch.Tensor, rgb_frames: torch.Tensor | None = None,
                depth: torch.Tensor | None = None, critic_trajs: torch.Tensor | None = None,
                generator: torch.Generator | None = None, rays: torch.Tensor | None = None,
                ctg: torch.Tensor | None = None, with_critic: bool = True) -> dict[str, torch.Tensor]:
        """The policy's loss dict; with raw frames the tokens are re-encoded (encoder fine-tuning)."""
        if rgb_frames is not None:
            tokens = self.policy.encode_sequence(rgb_frames, depth)
        kw: dict = {}
        if critic_trajs is not None and self._takes_critic_trajs:
            kw["critic_trajs"] = critic_trajs
        if rays is not None and self._takes_rays:
            kw["rays"] = rays
        if ctg is not None and self._takes_ctg:
            kw["ctg"] = ctg
        if self._takes_generator:
            kw["generator"] = generator
        if not with_critic:
            if not self._takes_with_critic:
                raise ValueError("PolicyLoss: this policy's loss cannot skip its critic (no with_critic argument)")
            kw["with_critic"] = False
        return self.policy.loss(tokens, goal, expert, safety, valid, **kw)


class Learner:
    """Owns the optimizer of ``policy``'s trainable parameters and runs its updates."""

    def __init__(self, policy: nn.Module, cfg: LearnerConfig, ctx: DistContext | None = None):
        self.policy = policy
        self.cfg = cfg
        self.ctx = ctx or DistContext()
        self.params = [p for p in policy.parameters() if p.requires_grad]
        if not self.params:
            raise ValueError("Learner: the policy has no trainable parameters")
        self.loss_module = wrap_ddp(PolicyLoss(policy), self.ctx)
        opt_cls = torch.optim.AdamW if cfg.optimizer == "adamw" else torch.optim.Adam
        self.optimizer = opt_cls(self.params, lr=cfg.lr, weight_decay=cfg.weight_decay)

    def set_lr(self, lr: float) -> None:
        """Use learning rate ``lr`` from the next step on (every parameter group)."""
        for group in self.optimizer.param_groups:
            group["lr"] = lr

    def step(self, batch: Minibatch, generator: torch.Generator | None = None,
             critic_scale: float = 1.0) -> dict[str, float]:
        """One optimizer step on ``batch``; returns loss, actor, critic and grad_norm (floats).

        ``critic_scale`` multiplies the critic's weight for this step; 0 skips the critic's forward and
        backward passes, and the step's metrics then carry no "critic" (an offline run that trains the
        critic on every k-th step only: :attr:`~navol.train.config.OfflineConfig.critic_every`)."""
        self.policy.train()
        self.optimizer.zero_grad(set_to_none=True)
        out = self.loss_module(batch.tokens, batch.goal, batch.expert, batch.safety, batch.valid,
                               batch.rgb_frames, batch.depth, batch.critic_trajs, generator=generator,
                               rays=batch.rays, ctg=batch.ctg, with_critic=critic_scale > 0)
        actor, critic = out["actor"], out["critic"]
        total = actor + critic_scale * self.cfg.critic_weight * critic
        aux = [k for k in ("aux", "aux_ctg") if k in out]  # clearance rays, cost-to-go probes
        for k in aux:
            total = total + self.cfg.aux_weight * out[k]
        total.backward()
        if self.cfg.max_grad_norm > 0:
            norm = torch.nn.utils.clip_grad_norm_(self.params, self.cfg.max_grad_norm)
        else:
            norm = torch.linalg.vector_norm(torch.stack(
                [p.grad.norm() for p in self.params if p.grad is not None]))
        self.optimizer.step()
        metrics = {"loss": float(total.detach()), "actor": float(actor.detach()), "grad_norm": float(norm)}
        if critic_scale > 0:
            metrics["critic"] = float(critic.detach())
        metrics.update({k: float(out[k].detach()) for k in aux})
        return metrics

    def update(self, storage: RolloutStorage, batch_size: int, epochs: int,
               generator: torch.Generator | None = None,
               noise_generator: torch.Generator | None = None,
               progress: bool = False, extra=None) -> dict[str, float]:
        """E epochs of minibatches over ``storage``; metrics averaged over steps and ranks.

        batch_size is global: each rank takes ``batch_size // world_size`` of
        its own entries per step, so every rank makes the same number of steps.
        ``extra(b)``, if given, returns a :class:`Minibatch` appended to each rollout
        minibatch of b entries (the online loop's replay of offline data).
        Returns loss/actor/critic/grad_norm means, ``steps``, ``samples`` and
        ``samples_per_s`` (all ranks together).
        """
        local = max(1, batch_size // self.ctx.world_size)
        sums: dict[str, float] = {}
        steps = samples = 0
        t0 = time.perf_counter()
        batches = storage.minibatches(local, epochs, generator=generator)
        if progress:
            from tqdm import tqdm
            batches = tqdm(batches, total=storage.num_minibatches(local, epochs), desc="update",
                           leave=False, unit="mb")
        for mb in batches:
            if extra is not None:  # e.g. replayed offline samples (OnlineConfig.replay_data)
                mb = mb.cat(extra(mb.tokens.shape[0]))
            m = self.step(mb, generator=noise_generator)
            for k, v in m.items():
                sums[k] = sums.get(k, 0.0) + v
            steps += 1
            samples += mb.tokens.shape[0]
        dt = time.perf_counter() - t0
        means = {k: v / max(steps, 1) for k, v in sums.items()}
        means = all_reduce_mean(means, self.ctx)
        means["steps"] = float(steps)
        means["samples"] = float(samples * self.ctx.world_size)
        means["samples_per_s"] = means["samples"] / max(dt, 1e-9)
        return means

    # -- state for checkpoints -----------------------------------------------------------------
    def state_dict(self) -> dict:
        """The optimizer's state dict (tensors + plain Python scalars)."""
        return self.optimizer.state_dict()

    def load_state_dict(self, state: dict) -> None:
        """Restore the optimizer state saved by :meth:`state_dict`."""
        self.optimizer.load_state_dict(state)
