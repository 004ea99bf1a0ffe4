"""NavDP-style offline pretraining on a collected expert dataset (``navol train offline``).

Each optimizer step draws a minibatch of dataset samples, rebuilds their RGB
memory (the M previous frames of the same episode, black before its start),
encodes them with the policy (``encode_sequence``; gradients reach the
encoder unless it is frozen), and minimises the DDPM actor loss on the expert
trajectory plus lambda x the critic loss. The critic's trajectory for each
sample is, with equal probability, the expert's or one of the perturbed
negatives the collector stored with their map-computed safety, so it learns
to tell safe from unsafe. Checkpoints go to ``<run>/checkpoints/iter-<step>``
(atomic; ``--resume`` continues a run).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from navol.train import factory
from navol.train.checkpoint import CheckpointManager, generator_states, restore_generators
from navol.train.config import OfflineConfig
from navol.train.dataset import ExpertDataset
from navol.train.diagnostics import TrainingDiagnostics
from navol.train.distributed import DistContext, all_reduce_mean, barrier
from navol.train.learner import Learner, LearnerConfig
from navol.train.run import MetricsLogger
from navol.train.storage import Minibatch

logger = logging.getLogger(__name__)

__all__ = ["OfflineTrainer", "DatasetBatcher"]


class DatasetBatcher:
    """Turns dataset indices into :class:`Minibatch` es with RGB memory and critic targets."""

    def __init__(self, data: ExpertDataset, memory_size: int, device: torch.device | str = "cpu"):
        self.data = data
        self.a = data.arrays
        self.mem = data.memory_index(memory_size)
        self.device = torch.device(device)
        self.has_negatives = "neg_trajs" in self.a
        self.tokens: torch.Tensor | None = None

    def frames(self, idx: np.ndarray) -> np.ndarray:
        """RGB memory of samples ``idx`` (B,): (B, M, H, W, 3) uint8, oldest first, black before the episode."""
        m = self.mem[idx]                                     # (B, M), -1 = before the episode
        rgb = self.a["rgb"][np.maximum(m, 0)]                 # (B, M, H, W, 3)
        rgb[m < 0] = 0
        return rgb

    @torch.no_grad()
    def cache_tokens(self, policy: Any, chunk: int = 256) -> None:
        """Encode every sample once (frozen encoder): minibatches then carry cached tokens.

        With a frozen encoder the tokens of a sample never change, so re-encoding its
        RGB memory at every step (M frames per sample) is wasted work — the online loop
        likewise reuses the tokens computed during its rollout.
        """
        n = len(self.a["goal"])
        parts = []
        was_training = policy.training
        policy.eval()  # no dropout in cached tokens
        for lo in range(0, n, chunk):
            idx = np.arange(lo, min(n, lo + chunk))
            parts.append(policy.encode_sequence(torch.as_tensor(self.frames(idx), device=self.device),
                                                torch.as_tensor(np.ascontiguousarray(self.a["depth"][idx]),
                                                                dtype=torch.float32, device=self.device)))
        self.tokens = torch.cat(parts)
        policy.train(was_training)

    def __call__(self, idx: np.ndarray, rng: np.random.Generator) -> Minibatch:
        """Minibatch of samples ``idx`` (B,); ``rng`` picks each sample's critic trajectory."""
        a, dev = self.a, self.device
        expert = a["expert"][idx].astype(np.float32)
        safety = a["safety"][idx].astype(np.float32)
        critic = expert.copy()
        if self.has_negatives:
            s = a["neg_trajs"].shape[1]
            pick = rng.integers(0, s + 1, size=len(idx))     # 0 = expert, j = negative j-1
            neg = pick > 0
            critic[neg] = a["neg_trajs"][idx[neg], pick[neg] - 1]
            safety = np.where(neg, a["neg_safety"][idx, np.maximum(pick - 1, 0)], safety).astype(np.float32)
        t = lambda x, dt=torch.float32: torch.as_tensor(np.ascontiguousarray(x), dtype=dt, device=dev)
        common = dict(goal=t(a["goal"][idx]), expert=t(expert), safety=t(safety), valid=t(a["valid"][idx], torch.bool),
                      by_expert=torch.ones(len(idx), dtype=torch.bool, device=dev), critic_trajs=t(critic))
        if self.tokens is not None:
            return Minibatch(tokens=self.tokens[torch.as_tensor(idx, device=dev)], **common)
        return Minibatch(tokens=torch.empty(len(idx), 0, device=dev), rgb_frames=t(self.frames(idx), torch.uint8),
                         depth=t(a["depth"][idx]), **common)


class OfflineTrainer:
    """Pretrains ``policy`` on ``data`` (construct on every rank; rank 0 logs and checkpoints)."""

    def __init__(self, cfg: OfflineConfig, policy: Any, data: ExpertDataset, ctx: DistContext | None = None,
                 run_dir: Path | None = None, progress: bool = True):
        self.cfg, self.ctx, self.data = cfg, ctx or DistContext(), data
        self.progress = progress and self.ctx.is_main
        self.policy = policy.to(self.ctx.device)
        self.batcher = DatasetBatcher(data, policy.cfg.memory_size, self.ctx.device)
        if policy.cfg.freeze_encoder:
            t0 = time.perf_counter()
            self.batcher.cache_tokens(self.policy)
            logger.info("encoder frozen: cached the tokens of %d samples in %.1f s",
                        len(self.batcher.tokens), time.perf_counter() - t0)
        self.learner = Learner(policy, LearnerConfig(cfg.lr, cfg.weight_decay, cfg.max_grad_norm,
                                                     cfg.critic_weight, optimizer="adamw"), self.ctx)
        self.rng = np.random.default_rng([cfg.seed, self.ctx.rank, 11])
        self.noise = torch.Generator().manual_seed(cfg.seed * 1000 + self.ctx.rank)
        self.step_count = 0
        self._started = time.perf_counter()
        main = self.ctx.is_main and run_dir is not None
        self.ckpt = CheckpointManager(Path(run_dir) / "checkpoints", cfg.keep_checkpoints) if main else None
        self.metrics = MetricsLogger(run_dir if main else None,
                                     console_keys=("train/loss", "train/actor", "train/critic", "train/samples_per_s"))
        self.diag = TrainingDiagnostics.from_config(cfg.diag, policy.cfg.memory_size) if main else None
        valid = np.nonzero(data.arrays["valid"])[0]
        if len(valid) == 0:
            from navol.errors import InputError
            raise InputError(f"{data.path}: no valid expert labels to train on")
        self.indices = valid

    def _draw(self) -> np.ndarray:
        local = max(1, self.cfg.batch_size // self.ctx.world_size)
        return self.rng.choice(self.indices, size=min(local, len(self.indices)), replace=False)

    def train_step(self) -> dict[str, float]:
        """One optimizer step on a fresh minibatch."""
        return self.learner.step(self.batcher(self._draw(), self.rng), generator=self.noise)

    def run(self) -> dict[str, float]:
        """Train until ``cfg.steps``; logs every ``log_every`` steps; returns the last metrics."""
        sums: dict[str, float] = {}
        n, t0, last = 0, time.perf_counter(), {}
        start = t0
        limit = self.cfg.time_limit_min * 60
        progress = None
        if self.progress:
            from tqdm import tqdm
            progress = tqdm(total=self.cfg.steps, initial=self.step_count, desc="offline", unit="step")
        while self.step_count < self.cfg.steps:
            for k, v in self.train_step().items():
                sums[k] = sums.get(k, 0.0) + v
            n += 1
            self.step_count += 1
            if progress is not None:
                progress.update(1)
            if self.step_count % self.cfg.log_every == 0 or self.step_count == self.cfg.steps:
                last = self._log(sums, n, time.perf_counter() - t0)
                sums, n, t0 = {}, 0, time.perf_counter()
            over = limit > 0 and all_reduce_mean(
                {"o": float(time.perf_counter() - start > limit)}, self.ctx)["o"] > 0
            self._diagnose(final=over or self.step_count == self.cfg.steps)
            if self.step_count % self.cfg.checkpoint_every == 0 or self.step_count == self.cfg.steps or over:
                if over and n:
                    last = self._log(sums, n, time.perf_counter() - t0)
                    sums, n, t0 = {}, 0, time.perf_counter()
                self._checkpoint()
            if over:
                logger.info("time limit of %.1f min reached after %d steps", self.cfg.time_limit_min,
                            self.step_count)
                break
        if progress is not None:
            progress.close()
        self.metrics.close()
        return last

    def _diagnose(self, final: bool) -> None:
        """Held-out ``diag/*`` metrics when due (rank 0), into metrics.jsonl and TensorBoard."""
        if self.diag is not None:
            scalars = self.diag(self.policy, self.step_count, final=final)
            if scalars:
                self.metrics.log(self.step_count, scalars)

    def _log(self, sums: dict[str, float], n: int, dt: float) -> dict[str, float]:
        means = all_reduce_mean({k: v / max(n, 1) for k, v in sums.items()}, self.ctx)
        scalars = {f"train/{k}": v for k, v in means.items()}
        scalars["train/samples_per_s"] = n * self.cfg.batch_size / max(dt, 1e-9)
        scalars["time/elapsed_s"] = time.perf_counter() - self._started
        self.metrics.log(self.step_count, scalars)
        return scalars

    def training_state(self):
        """``navol.policy.TrainingState`` with the optimizer, step count and this run's RNGs."""
        from navol.policy import TrainingState
        return TrainingState(iteration=self.step_count, optimizer=self.learner.state_dict(),
                             torch_rng=torch.get_rng_state(), numpy_rng=self.rng.bit_generator.state,
                             extra={"kind": "offline", "world_size": self.ctx.world_size,
                                    "torch": generator_states({"noise": self.noise}),
                                    "dataset": str(self.data.path)})

    def _checkpoint(self) -> None:
        if self.ckpt is not None:
            state = self.training_state()
            self.ckpt.save(self.step_count, lambda path: factory.save_policy(self.policy, path, state))
        barrier(self.ctx)

    def resume(self, checkpoint: Path) -> None:
        """Continue from an offline checkpoint of this run (single-process RNG streams)."""
        from navol.errors import CheckpointError
        st = factory.load_policy_weights(self.policy, checkpoint)
        if st is None or st.extra.get("kind") != "offline":
            raise CheckpointError(f"{checkpoint}: no offline training state to resume from")
        self.learner.load_state_dict(st.optimizer)
        if self.ctx.world_size == st.extra.get("world_size") == 1:
            self.rng.bit_generator.state = st.numpy_rng
            restore_generators({"noise": self.noise}, st.extra["torch"])
        self.step_count = st.iteration
