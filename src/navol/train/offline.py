"""NavDP-style offline pretraining on a collected expert dataset (``navol train offline``).

Each optimizer step draws a minibatch of dataset samples, rebuilds their RGB
memory (the M previous frames of the same episode, black before its start),
encodes them with the policy (``encode_sequence``; gradients reach the
encoder unless it is frozen), and minimises the DDPM actor loss on the expert
trajectory plus lambda x the critic loss. The critic's trajectory for each
sample is, with equal probability, the expert's or one of the perturbed
negatives the collector stored with their map-computed safety, so it learns
to tell safe from unsafe. The learning rate follows ``lr_schedule`` (:mod:`navol.train.lr_schedule`)
over ``steps``. Checkpoints go to ``<run>/checkpoints/iter-<step>``
(atomic; ``--resume`` continues a run). With ``ema_power`` > 0 a checkpoint's model,
and the held-out diagnostics, are the running average of the weights
(:mod:`navol.train.weight_average`); the trained weights travel in its training state.
"""

from __future__ import annotations

import contextlib
import logging
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from navol.errors import CheckpointError, InputError
from navol.policy import TrainingState
from navol.train.config import OfflineConfig
from navol.train.dataset import AUX_TARGETS, ExpertDataset
from navol.train.dataset_batcher import DatasetBatcher
from navol.train.diagnostics import TrainingDiagnostics
from navol.train.distributed import DistContext, all_reduce_mean, barrier
from navol.train.learner import Learner
from navol.train.lr_schedule import lr_factor
from navol.train.policy_init import load_policy_weights, save_policy
from navol.train.train_clock import TrainClock
from navol.train.run_checkpoints import CheckpointManager, generator_states, restore_generators
from navol.train.run_log import MetricsLogger
from navol.train.sample_weights import centre_depth, draw_probabilities
from navol.train.weight_average import WeightAverage

logger = logging.getLogger(__name__)

__all__ = ["OfflineTrainer"]


class OfflineTrainer:
    """Pretrains ``policy`` on ``data`` (construct on every rank; rank 0 logs and checkpoints)."""

    def __init__(self, cfg: OfflineConfig, policy: Any, data: ExpertDataset, ctx: DistContext | None = None,
                 run_dir: Path | None = None, progress: bool = True):
        self.cfg, self.ctx, self.data = cfg, ctx or DistContext(), data
        self.progress = progress and self.ctx.is_main
        self.policy = policy.to(self.ctx.device)
        self.batcher = DatasetBatcher(data, policy.cfg.memory_size, self.ctx.device, policy.cfg.memory_stride)
        if policy.cfg.freeze_encoder:
            t0 = time.perf_counter()
            self.batcher.cache_tokens(self.policy)
            logger.info("encoder frozen: cached the tokens of %d samples in %.1f s",
                        len(self.batcher.tokens), time.perf_counter() - t0)
        self.learner = Learner(policy, cfg.learner_config(), self.ctx)
        self.average = WeightAverage(self.policy, cfg.ema_power) if cfg.ema_power > 0 else None
        self.rng = np.random.default_rng([cfg.seed, self.ctx.rank, 11])
        self.noise = torch.Generator().manual_seed(cfg.seed * 1000 + self.ctx.rank)
        self.step_count = 0
        self.clock = TrainClock(cfg.time_limit_clock)  # what time_limit_min counts, resumes included
        main = self.ctx.is_main and run_dir is not None
        self.ckpt = CheckpointManager(Path(run_dir) / "checkpoints", cfg.keep_checkpoints) if main else None
        self.metrics = MetricsLogger(run_dir if main else None,
                                     console_keys=("train/loss", "train/actor", "train/critic", "train/samples_per_s"))
        self.diag = TrainingDiagnostics.from_config(cfg.diag, policy.cfg.memory_size,
                                                    memory_stride=policy.cfg.memory_stride) if main else None
        self._check_targets(policy, data)
        valid = np.nonzero(data.arrays["valid"])[0]
        if len(valid) == 0:
            raise InputError(f"{data.path}: no valid expert labels to train on")
        self.indices = valid
        self.p = None  # draw probabilities of self.indices (None: uniform)
        if cfg.near_weight != 1.0:
            centre = centre_depth(data.arrays["depth"], valid)
            near = centre < cfg.near_depth
            self.p = draw_probabilities(centre, cfg.near_depth, cfg.near_weight)
            logger.info("near-obstacle samples (central depth under %.2f m): %.1f %% of the data, %.1f %% of a "
                        "minibatch in expectation", cfg.near_depth, 100 * near.mean(), 100 * self.p[near].sum())

    @staticmethod
    def _check_targets(policy: Any, data: ExpertDataset) -> None:
        """A policy with an auxiliary head (clearance rays, cost-to-go probes) needs data with the same
        target (InputError otherwise)."""
        for key, target in AUX_TARGETS.items():
            want, have = getattr(policy.cfg, f"aux_{key}"), data.target_config(key)
            used = getattr(want, target.size) > 0
            if used and have != want:
                raise InputError(f"{data.path}: the policy predicts {target.what} {want.to_json()} but the dataset "
                                 f"has {have.to_json() if have else 'none'} (navol data collect --{key}.*)")
            if have is not None and not used:
                logger.info("%s: the dataset's %s are not used (the policy has no head for them)", data.path,
                            target.what)

    def _draw(self) -> np.ndarray:
        local = max(1, self.cfg.batch_size // self.ctx.world_size)
        return self.rng.choice(self.indices, size=min(local, len(self.indices)), replace=False, p=self.p)

    def train_step(self) -> dict[str, float]:
        """One optimizer step on a fresh minibatch at the schedule's rate (and the weight average's update);
        counts it in ``step_count``, which the rate and the critic's steps (``critic_every``) follow."""
        lr = self.cfg.lr * lr_factor(self.cfg.lr_schedule, min(self.step_count, self.cfg.steps - 1), self.cfg.steps)
        self.learner.set_lr(lr)
        k = self.cfg.critic_every
        out = self.learner.step(self.batcher(self._draw(), self.rng), generator=self.noise,
                                critic_scale=float(k) if self.step_count % k == 0 else 0.0)
        if self.average is not None:
            self.average.update(self.policy)
        self.step_count += 1
        return {**out, "lr": lr}

    def run(self) -> dict[str, float]:
        """Train until ``cfg.steps``; logs every ``log_every`` steps; returns the last metrics."""
        sums: dict[str, float] = {}
        counts: dict[str, int] = {}  # steps that gave each metric ("critic": critic_every's steps only)
        n, t0, last = 0, time.perf_counter(), {}
        limit = self.cfg.time_limit_min * 60
        progress = None
        if self.progress:
            from tqdm import tqdm
            progress = tqdm(total=self.cfg.steps, initial=self.step_count, desc="offline", unit="step")
        while self.step_count < self.cfg.steps:
            for k, v in self.train_step().items():
                sums[k] = sums.get(k, 0.0) + v
                counts[k] = counts.get(k, 0) + 1
            n += 1
            if progress is not None:
                progress.update(1)
            if self.step_count % self.cfg.log_every == 0 or self.step_count == self.cfg.steps:
                last = self._log(sums, counts, n, time.perf_counter() - t0)
                sums, counts, n, t0 = {}, {}, 0, time.perf_counter()
            over = limit > 0 and all_reduce_mean(  # the run's total: time before a resume counts
                {"o": float(self.train_seconds > limit)}, self.ctx)["o"] > 0
            self._diagnose(final=over or self.step_count == self.cfg.steps)
            if self.step_count % self.cfg.checkpoint_every == 0 or self.step_count == self.cfg.steps or over:
                if over and n:
                    last = self._log(sums, counts, n, time.perf_counter() - t0)
                    sums, counts, n, t0 = {}, {}, 0, time.perf_counter()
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
            with self._saved_weights():
                scalars = self.diag(self.policy, self.step_count, final=final)
            if scalars:
                self.metrics.log(self.step_count, scalars)

    def _log(self, sums: dict[str, float], counts: dict[str, int], n: int, dt: float) -> dict[str, float]:
        means = all_reduce_mean({k: v / max(counts[k], 1) for k, v in sums.items()}, self.ctx)
        scalars = {f"train/{k}": v for k, v in means.items()}
        scalars["train/samples_per_s"] = n * self.cfg.batch_size / max(dt, 1e-9)
        scalars["time/elapsed_s"] = self.train_seconds
        self.metrics.log(self.step_count, scalars)
        return scalars

    @property
    def train_seconds(self) -> float:
        """Seconds this run has trained (``time_limit_clock``), over all its processes."""
        return self.clock.seconds

    def training_state(self):
        """``navol.policy.TrainingState`` with the optimizer, step count and this run's RNGs (and the
        trained weights when the model saved is their average)."""
        weights, steps = self.average.state(self.policy) if self.average is not None else (None, 0)
        extra = {"kind": "offline", "world_size": self.ctx.world_size, "torch": generator_states({"noise": self.noise}),
                 "train_seconds": self.train_seconds, "train_clock": self.clock.kind, "dataset": str(self.data.path)}
        if weights is not None:
            extra["ema_steps"] = steps
        return TrainingState(iteration=self.step_count, optimizer=self.learner.state_dict(),
                             torch_rng=torch.get_rng_state(), numpy_rng=self.rng.bit_generator.state,
                             extra=extra, weights=weights)

    def _saved_weights(self):
        """The policy as it is saved and diagnosed: holding the weight average, if any."""
        return self.average.applied(self.policy) if self.average is not None else contextlib.nullcontext()

    def _checkpoint(self) -> None:
        if self.ckpt is not None:
            state = self.training_state()
            with self._saved_weights():
                self.ckpt.save(self.step_count, lambda path: save_policy(self.policy, path, state))
        barrier(self.ctx)

    def resume(self, checkpoint: Path) -> None:
        """Continue from an offline checkpoint of this run (single-process RNG streams)."""
        st = load_policy_weights(self.policy, checkpoint)
        if st is None or st.extra.get("kind") != "offline":
            raise CheckpointError(f"{checkpoint}: no offline training state to resume from")
        self.learner.load_state_dict(st.optimizer)
        if (self.average is None) != (st.weights is None):
            raise CheckpointError(f"{checkpoint}: saved {'with' if st.weights is not None else 'without'} a weight "
                                  f"average; resume it with the same OfflineConfig.ema_power")
        if self.average is not None:
            self.average.restore(self.policy, st.weights, int(st.extra.get("ema_steps", st.iteration)))
        if self.ctx.world_size == st.extra.get("world_size") == 1:
            self.rng.bit_generator.state = st.numpy_rng
            restore_generators({"noise": self.noise}, st.extra["torch"])
        self.step_count = st.iteration
        self.clock.restore(float(st.extra.get("train_seconds", 0.0)))
