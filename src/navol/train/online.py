"""The NavOL online imitation loop: rollout, label, store, update, log, checkpoint.

Each iteration of :class:`OnlineTrainer`:

* **rollout / label / store** — :class:`~navol.train.rollout.RolloutWorker`
  runs T steps in this rank's N envs; the executed trajectory is the policy's
  with probability rho (per episode or per step), else the expert's; the
  expert's label of every visited state, its validity and safety, and the
  tokens the policy computed are stored (exactly T x N entries);
* **update** — E epochs of minibatches of DDPM actor loss + lambda x critic
  loss (:class:`~navol.train.learner.Learner`; DDP under torchrun), then the
  buffer is cleared (or kept for ``keep_rollouts`` more iterations);
* **log** — losses, rollout success/SPL/collisions, expert fraction, speeds
  and time per phase, all-reduced over ranks, to TensorBoard and the console
  (rank 0);
* **checkpoint** — every ``checkpoint_every`` iterations and at the end,
  atomically (rank 0): model, optimizer, every RNG state, the iteration and
  the scene schedule. ``resume`` restores them; the episodes that were in
  progress when the run stopped are restarted (env state is not saved).

Run it as ``navol train online ...`` or, on several processes, ``torchrun
--nproc_per_node=P -m navol.cli train online ...`` (same flags).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from navol.errors import CheckpointError, ConfigError
from navol.policy import TrainingState
from navol.train.config import OnlineConfig
from navol.train.dataset import ExpertDataset
from navol.train.dataset_batcher import DatasetBatcher
from navol.train.diagnostics import TrainingDiagnostics
from navol.train.distributed import DistContext, all_reduce_sum, barrier
from navol.train.env_setup import env_image_shape, env_negative_safety
from navol.train.learner import Learner
from navol.train.mixer import ExecutionMixer
from navol.train.policy_init import load_policy_weights, save_policy
from navol.train.rollout import RolloutStats, RolloutWorker
from navol.train.train_clock import TrainClock
from navol.train.run_checkpoints import (CheckpointManager, generator_states, numpy_states, restore_generators,
                                          restore_numpy)
from navol.train.run_log import MetricsLogger, PhaseTimer
from navol.train.scene_rotation import SceneSchedule, generate_scenes
from navol.train.storage import RolloutStorage, StorageSpec

logger = logging.getLogger(__name__)

__all__ = ["OnlineTrainer", "rollout_metrics", "CONSOLE_KEYS"]

CONSOLE_KEYS = ("train/loss", "train/actor", "train/critic", "rollout/success", "rollout/spl",
                "rollout/expert_frac", "rollout/sps", "train/samples_per_s")


def _seed(*parts: int) -> int:
    """A 63-bit seed derived from integer parts (stable across runs and machines)."""
    return int(np.random.SeedSequence(list(parts)).generate_state(1, dtype=np.uint64)[0] >> 1)


@dataclass
class _Rngs:
    """Every random stream of a rank: rollout noise, minibatch order, loss noise, mixer and
    critic-target draws."""

    sample: torch.Generator
    order: torch.Generator
    noise: torch.Generator
    mixer: np.random.Generator
    critic: np.random.Generator

    @classmethod
    def create(cls, seed: int, rank: int) -> "_Rngs":
        g = [torch.Generator().manual_seed(_seed(seed, rank, k)) for k in (1, 2, 3)]
        return cls(g[0], g[1], g[2], np.random.default_rng([seed, rank, 4]), np.random.default_rng([seed, rank, 6]))

    def numpy_dict(self) -> dict[str, np.random.Generator]:
        return {"mixer": self.mixer, "critic": self.critic}

    def torch_dict(self) -> dict[str, torch.Generator]:
        return {"sample": self.sample, "order": self.order, "noise": self.noise}


def rollout_metrics(s: dict[str, float], world_size: int) -> dict[str, float]:
    """``rollout/*`` scalars from all-reduced :class:`RolloutStats` sums (NaN-free)."""
    out = {"rollout/expert_frac": s["expert_steps"] / max(s["env_steps"], 1.0),
           "rollout/valid_frac": s["valid_labels"] / max(s["env_steps"], 1.0),
           "rollout/sps": s["env_steps"] / max(s["seconds"] / world_size, 1e-9),
           "rollout/episodes": s["episodes"],
           "rollout/collisions_per_step": s["step_collisions"] / max(s["env_steps"], 1.0)}
    if s["episodes"] > 0:
        out.update({"rollout/success": s["successes"] / s["episodes"], "rollout/spl": s["spl"] / s["episodes"],
                    "rollout/collisions": s["collisions"] / s["episodes"]})
    for k, v in s.items():
        if k.startswith("phase_"):
            out[f"time/rollout_{k[6:]}"] = v / world_size
    return out


class OnlineTrainer:
    """One rank's online imitation run (construct on every rank; rank 0 logs and checkpoints).

    policy: a ``navol.policy.NavPolicy``; make_env(scenes, num_envs) builds this
    rank's env for a list of ``navol.scenes.Scene``; run_dir: the run directory
    (rank 0: created by the caller with the resolved config; other ranks may
    pass the same path or None).
    """

    def __init__(self, cfg: OnlineConfig, policy: Any, make_env: Callable[[list, int], Any],
                 ctx: DistContext | None = None, run_dir: Path | None = None,
                 make_scenes: Callable[[list], list] | None = None, progress: bool = True,
                 safety_fn: Callable[[Any, np.ndarray], np.ndarray] | None = None):
        self.cfg, self.ctx, self.run_dir = cfg, ctx or DistContext(), run_dir
        self.progress = progress and self.ctx.is_main
        if cfg.finetune_encoder == policy.cfg.freeze_encoder:
            raise ConfigError(f"OnlineConfig.finetune_encoder={cfg.finetune_encoder} but the policy's "
                              f"freeze_encoder={policy.cfg.freeze_encoder}; build it with the same setting")
        self.policy = policy.to(self.ctx.device)
        self.make_env = make_env
        self.safety_fn = safety_fn or env_negative_safety
        self.make_scenes = make_scenes or (lambda specs: generate_scenes(specs, cfg.scenes.size, cfg.scenes.clutter))
        self.rngs = _Rngs.create(cfg.seed, self.ctx.rank)
        self.schedule = SceneSchedule(cfg.scenes, self.ctx, cfg.seed)
        self.learner = Learner(policy, cfg.learner_config(), self.ctx)
        self.storage = self._make_storage()
        self.mixer = ExecutionMixer(cfg.rho, cfg.rho_mode, cfg.num_envs, self.rngs.mixer)
        self.iteration = 0
        self.timer = PhaseTimer()
        self.clock = TrainClock(cfg.time_limit_clock)  # what time_limit_min counts, resumes included
        main = self.ctx.is_main and run_dir is not None
        self.ckpt = CheckpointManager(Path(run_dir) / "checkpoints", cfg.keep_checkpoints) if main else None
        self.metrics = MetricsLogger(run_dir if main else None, console_keys=CONSOLE_KEYS)
        self.worker: RolloutWorker | None = None
        self.env = None
        self.replay = self._make_replay()
        self.diag = (TrainingDiagnostics.from_config(cfg.diag, policy.cfg.memory_size, self._make_val_env,
                                                     self.safety_fn, policy.cfg.memory_stride)
                     if self.ctx.is_main else None)

    # -- construction --------------------------------------------------------------------------
    def _make_storage(self) -> RolloutStorage:
        cfg, pc = self.cfg, self.policy.cfg
        obs_shape = None
        if cfg.finetune_encoder:
            obs_shape = (pc.memory_size, *env_image_shape(cfg))
        spec = StorageSpec(cfg.num_steps, cfg.num_envs, (pc.num_tokens, pc.d_model), goal_dim=2,
                           horizon=pc.horizon, keep_rollouts=cfg.keep_rollouts, obs_shape=obs_shape)
        return RolloutStorage(spec, self.ctx.device, memory_limit_gb=cfg.memory_limit_gb)

    def _build_env(self) -> None:
        """(Re)build this rank's env on the schedule's current scenes and reset it."""
        specs = self.schedule.specs()
        scenes = self.make_scenes(specs)
        if self.env is not None and hasattr(self.env, "close"):
            self.env.close()
        self.env = self.make_env(scenes, self.cfg.num_envs)
        self.worker = RolloutWorker(self.env, self.policy, self.storage, self.mixer, self.cfg.rollout_samples,
                                    self.rngs.sample, store_frames=self.cfg.finetune_encoder,
                                    critic_on_policy=self.cfg.critic_on_policy, safety_fn=self.safety_fn,
                                    critic_rng=self.rngs.critic, sampler=self.cfg.rollout_sampler,
                                    denoise_steps=self.cfg.rollout_steps or None)
        self.worker.reset(seed=_seed(self.cfg.seed, self.ctx.rank, self.iteration, 5))
        if self.ctx.is_main:
            logger.info("env: %d envs on scenes %s", self.cfg.num_envs,
                        ", ".join(s.label for s in specs))

    def _make_replay(self):
        """``extra(b)`` for the learner: b · f / (1 − f) offline samples per rollout minibatch of b
        (tokens of the frozen encoder cached once), or None without ``replay_data``."""
        cfg = self.cfg
        if not cfg.replay_data:
            return None
        data = ExpertDataset.open(cfg.replay_data)
        pc = self.policy.cfg
        batcher = DatasetBatcher(data, pc.memory_size, self.ctx.device, pc.memory_stride)
        t0 = time.perf_counter()
        batcher.cache_tokens(self.policy)
        logger.info("replay: cached the tokens of %d offline samples in %.1f s", len(data), time.perf_counter() - t0)
        valid = np.nonzero(data.arrays["valid"])[0]
        rng = np.random.default_rng([cfg.seed, self.ctx.rank, 0x5E])
        frac = cfg.replay_fraction

        def extra(b: int):
            k = max(1, round(b * frac / (1.0 - frac)))
            return batcher(rng.choice(valid, size=min(k, len(valid)), replace=False), rng)
        return extra

    def _make_val_env(self, num_envs: int):
        """Closed-loop validation env: the schedule's first scene subset (fixed), time cap
        ``diag.val_max_time``; built with ``make_env`` like the rollout env."""
        specs = SceneSchedule(self.cfg.scenes, DistContext(), self.cfg.seed).specs()
        env = self.make_env(self.make_scenes(specs), num_envs)
        if hasattr(env, "cfg"):  # NavEnv reads its termination config at every step
            term = dataclasses.replace(env.cfg.termination, max_time=self.cfg.diag.val_max_time)
            env.cfg = dataclasses.replace(env.cfg, termination=term)
        return env

    # -- phases --------------------------------------------------------------------------------
    def _rollout(self) -> RolloutStats:
        if self.worker is None or self.schedule.advance(self.iteration):
            self._build_env()
        return self.worker.collect(self.cfg.num_steps, progress=self.progress)

    def _update(self) -> dict[str, float]:
        m = self.learner.update(self.storage, self.cfg.batch_size, self.cfg.epochs, self.rngs.order,
                                self.rngs.noise, progress=self.progress, extra=self.replay)
        self.storage.clear()
        return m

    def _log(self, stats: RolloutStats, train: dict[str, float]) -> dict[str, float]:
        sums = all_reduce_sum(stats.sums(), self.ctx)
        scalars = rollout_metrics(sums, self.ctx.world_size)
        scalars.update({f"train/{k}": v for k, v in train.items()})
        scalars.update(self.timer.pop())
        scalars["time/elapsed_s"] = self.train_seconds
        if self.diag is not None:
            scalars.update(self.diag(self.policy, self.iteration, final=self.iteration == self.cfg.iterations))
        self.metrics.log(self.iteration, scalars)
        return scalars

    def run_iteration(self) -> dict[str, float]:
        """Rollout (act + label + store), update, log, checkpoint when due; returns the logged scalars."""
        with self.timer("rollout"):
            stats = self._rollout()
        with self.timer("update"):
            train = self._update()
        self.iteration += 1
        with self.timer("checkpoint"):
            if self.iteration % self.cfg.checkpoint_every == 0 or self.iteration == self.cfg.iterations:
                self._checkpoint()
        with self.timer("log"):
            return self._log(stats, train)

    @property
    def train_seconds(self) -> float:
        """Seconds this run has trained (``time_limit_clock``), over all its processes."""
        return self.clock.seconds

    def _out_of_time(self, t0: float) -> bool:
        """True (same on every rank) once ``time_limit_min`` of the run's total training time has passed
        (time before a resume included, so a killed and resumed run gets the budget of one)."""
        if self.cfg.time_limit_min <= 0:
            return False
        over = float(self.train_seconds > self.cfg.time_limit_min * 60)
        return all_reduce_sum({"over": over}, self.ctx)["over"] > 0

    def run(self) -> dict[str, float]:
        """Iterate until ``cfg.iterations`` (or the time limit); returns the last iteration's scalars."""
        last: dict[str, float] = {}
        t0 = time.perf_counter()
        if self.diag is not None and self.iteration == 0:  # the starting point (e.g. the prior) as step 0
            start = self.diag(self.policy, 0, final=True)
            if start:
                self.metrics.log(0, start)
        while self.iteration < self.cfg.iterations:
            last = self.run_iteration()
            if self._out_of_time(t0):
                if self.iteration % self.cfg.checkpoint_every:
                    self._checkpoint()
                if self.ctx.is_main:
                    logger.info("time limit of %.1f min reached after %d iterations",
                                self.cfg.time_limit_min, self.iteration)
                break
        self.metrics.close()
        if self.env is not None and hasattr(self.env, "close"):
            self.env.close()
        return last

    # -- checkpoints ---------------------------------------------------------------------------
    def _local_state(self) -> dict[str, Any]:
        """This rank's RNG states and scene schedule."""
        return {"torch": generator_states(self.rngs.torch_dict()),
                "numpy": numpy_states(self.rngs.numpy_dict()), "schedule": self.schedule.state()}

    def _gather_states(self) -> list[dict[str, Any]]:
        """Every rank's :meth:`_local_state` (an in-memory gather; rank 0 writes them as JSON)."""
        local = self._local_state()
        if not self.ctx.distributed:
            return [local]
        import torch.distributed as dist
        out: list[Any] = [None] * self.ctx.world_size
        dist.all_gather_object(out, local)
        return out

    def training_state(self, states: list[dict[str, Any]] | None = None):
        """A ``navol.policy.TrainingState``: optimizer (identical on all ranks), iteration, the
        global torch RNG, and in ``extra`` each rank's generators and scene schedule."""
        states = states if states is not None else self._gather_states()
        return TrainingState(iteration=self.iteration, optimizer=self.learner.state_dict(),
                             torch_rng=torch.get_rng_state(), numpy_rng=None,
                             extra={"kind": "online", "world_size": self.ctx.world_size,
                                    "train_seconds": self.train_seconds, "train_clock": self.clock.kind,
                                    "ranks": {str(r): st for r, st in enumerate(states)}})

    def _checkpoint(self) -> None:
        state = self.training_state()  # collective: every rank takes part
        if self.ckpt is not None:
            self.ckpt.save(self.iteration, lambda path: save_policy(self.policy, path, state))
        barrier(self.ctx)

    def resume(self, checkpoint: Path) -> None:
        """Restore model, optimizer, RNGs, iteration and scene schedule from ``checkpoint``.

        Every rank reads the checkpoint (multi-node runs need a shared run
        directory); the number of processes must be the one it was written with.
        """
        st = load_policy_weights(self.policy, checkpoint)
        if st is None or st.extra.get("kind") != "online":
            raise CheckpointError(f"{checkpoint}: no online training state to resume from")
        if st.extra.get("world_size") != self.ctx.world_size:
            raise CheckpointError(f"{checkpoint}: written by {st.extra.get('world_size')} processes, "
                                  f"resumed with {self.ctx.world_size}; use the same --nproc_per_node")
        self.learner.load_state_dict(st.optimizer)
        mine = st.extra["ranks"][str(self.ctx.rank)]
        restore_generators(self.rngs.torch_dict(), mine["torch"])
        restore_numpy(self.rngs.numpy_dict(), mine["numpy"])
        self.schedule.load_state(mine["schedule"])
        if st.torch_rng is not None and self.ctx.is_main:
            torch.set_rng_state(st.torch_rng)
        self.iteration = st.iteration
        self.clock.restore(float(st.extra.get("train_seconds", 0.0)))
        self.worker = None  # rebuild the env on the restored schedule at the next rollout
        if self.ctx.is_main:
            logger.info("resumed from %s at iteration %d", checkpoint, self.iteration)
