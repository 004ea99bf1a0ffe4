"""The rollout worker: the policy acts in N envs for T steps, the expert labels every state.

One step, in order:

1. **act** — the policy encodes the observation (tokens, updating its RGB
   memory) and samples one trajectory, or ``samples`` trajectories ranked by
   the critic;
2. **label** — the expert's label for *this* state (waypoints, validity,
   safety) is the one the env reported together with this observation;
3. **mix** — the executed trajectory is the policy's where the mixer says so
   (probability rho), else the expert's;
4. **store** — tokens, goal, label and flags go into the rollout storage;
5. **step** — the env executes; finished envs auto-reset, their policy memory
   and mixer draw are reset, their episode metrics are collected; the labels
   returned with the new observation become the next step's labels.

The env is ``navol.sim.NavEnv`` (or anything with its interface); the policy
is ``navol.policy.NavPolicy``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from navol.train.mixer import ExecutionMixer, mix_trajectories
from navol.train.storage import RolloutStorage

logger = logging.getLogger(__name__)

__all__ = ["RolloutWorker", "RolloutStats", "Labels", "labels_from_info"]


@dataclass
class Labels:
    """Expert labels of the current state of every env.

    waypoints: (N, K, 3) float32 cumulative (x, y, yaw), base frame [m, rad];
    valid: (N,) bool (False: no path, masked in the loss); safety: (N,) float32.
    """

    waypoints: torch.Tensor
    valid: torch.Tensor
    safety: torch.Tensor


def labels_from_info(info: Mapping[str, Any], device: torch.device | str = "cpu") -> Labels:
    """The expert labels the env attached to its latest observation (``info['expert']``)."""
    exp = info["expert"]
    wp = torch.as_tensor(np.asarray(exp["waypoints"]), dtype=torch.float32, device=device)
    valid = torch.as_tensor(np.asarray(exp["valid"]), dtype=torch.bool, device=device)
    safety = torch.as_tensor(np.asarray(exp["safety"]), dtype=torch.float32, device=device)
    safety = torch.where(valid, safety, torch.zeros_like(safety))  # NaN/garbage of invalid labels
    return Labels(wp, valid, safety)


@dataclass
class RolloutStats:
    """Metrics of one rollout (per rank): sums and counts, so ranks can be all-reduced."""

    env_steps: int = 0
    seconds: float = 0.0
    expert_steps: int = 0
    valid_labels: int = 0
    episodes: int = 0
    successes: float = 0.0
    spl: float = 0.0
    collisions: float = 0.0
    step_collisions: float = 0.0
    phase_seconds: dict[str, float] = field(default_factory=dict)

    def sums(self) -> dict[str, float]:
        """Summable scalars (for all_reduce_sum)."""
        out = {k: float(getattr(self, k)) for k in ("env_steps", "seconds", "expert_steps", "valid_labels",
                                                    "episodes", "successes", "spl", "collisions",
                                                    "step_collisions")}
        out.update({f"phase_{k}": v for k, v in self.phase_seconds.items()})
        return out

    def timed(self, name: str, t0: float) -> float:
        t1 = time.perf_counter()
        self.phase_seconds[name] = self.phase_seconds.get(name, 0.0) + t1 - t0
        return t1


class RolloutWorker:
    """Drives ``env`` with ``policy`` (mixed with the expert) and fills ``storage``.

    samples: trajectories sampled per env-step (1 = one sample, no critic;
    >1 = ranked by the critic, best executed); generator: the only source of
    diffusion noise in the rollout. ``store_frames`` keeps each entry's raw RGB
    memory and depth (encoder fine-tuning). With ``critic_on_policy = p > 0``
    each entry's critic is trained, with probability p (drawn from
    ``critic_rng``), on the policy's own trajectory with its safety from
    ``safety_fn(env, trajs (N, S, K, 3)) -> (N, S)`` on the episode's map, instead
    of the expert's. sampler / denoise_steps: the policy's sampler and step
    count for rollout actions (None: its inference defaults).
    """

    def __init__(self, env: Any, policy: Any, storage: RolloutStorage, mixer: ExecutionMixer,
                 samples: int = 1, generator: torch.Generator | None = None,
                 store_frames: bool = False, critic_on_policy: float = 0.0,
                 safety_fn: Callable[[Any, np.ndarray], np.ndarray] | None = None,
                 critic_rng: np.random.Generator | None = None, sampler: str | None = None,
                 denoise_steps: int | None = None):
        self.env, self.policy, self.storage, self.mixer = env, policy, storage, mixer
        self.sample_kw = {k: v for k, v in (("sampler", sampler), ("steps", denoise_steps)) if v}
        self.samples = samples
        self.generator = generator
        self.store_frames = store_frames
        if critic_on_policy > 0 and (safety_fn is None or critic_rng is None):
            raise ValueError("RolloutWorker: critic_on_policy > 0 needs safety_fn and critic_rng")
        self.critic_on_policy, self.safety_fn, self.critic_rng = critic_on_policy, safety_fn, critic_rng
        self.device = storage.device
        self.obs: Mapping[str, Any] | None = None
        self.labels: Labels | None = None
        self._frames: torch.Tensor | None = None

    # -- episode boundaries --------------------------------------------------------------------
    def reset(self, seed: int) -> None:
        """Reset every env with ``seed``, the policy memory and the mixer's draws."""
        out = self.env.reset(seed=seed)
        self.obs, info = out if isinstance(out, tuple) else (out, self.env.last_info)
        self.labels = labels_from_info(info, self.device)
        self.policy.reset(None)
        self.mixer.episodes_started(np.arange(self.mixer.num_envs))
        self._frames = None

    def _episodes_ended(self, done: np.ndarray, info: Mapping[str, Any], stats: RolloutStats) -> None:
        ids = np.nonzero(done)[0]
        if ids.size == 0:
            return
        ep = info["episode"]
        stats.episodes += int(ids.size)
        stats.successes += float(np.asarray(ep["success"], dtype=np.float64)[ids].sum())
        stats.spl += float(np.asarray(ep["spl"], dtype=np.float64)[ids].sum())
        stats.collisions += float(np.asarray(ep["collisions"], dtype=np.float64)[ids].sum())
        self.policy.reset(torch.as_tensor(ids))
        self.mixer.episodes_started(ids)
        if self._frames is not None:
            self._frames[torch.as_tensor(ids)] = 0

    # -- one step ------------------------------------------------------------------------------
    @torch.no_grad()
    def _act(self, obs: Mapping[str, Any]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        tokens = self.policy.encode(obs)
        goal = self.policy.goal_features(obs)
        trajs = self.policy.sample(tokens, goal, self.samples, generator=self.generator, **self.sample_kw)
        if self.samples == 1:
            return tokens, goal, trajs[:, 0]
        values = self.policy.critic(tokens, trajs)
        best = values.argmax(dim=1)
        return tokens, goal, trajs[torch.arange(trajs.shape[0]), best]

    def _frame_history(self, obs: Mapping[str, Any]) -> tuple[torch.Tensor, torch.Tensor]:
        rgb = torch.as_tensor(np.asarray(obs["rgb"]))
        stride = getattr(getattr(self.policy, "cfg", None), "memory_stride", 1)
        if self._frames is None:  # every step of the memory's span; the memory reads every stride-th
            span = (self.storage.spec.obs_shape[0] - 1) * stride + 1
            self._frames = torch.zeros((rgb.shape[0], span, *rgb.shape[1:]), dtype=torch.uint8)
        self._frames = torch.cat([self._frames[:, 1:], rgb[:, None]], dim=1)
        return self._frames[:, ::stride], torch.as_tensor(np.asarray(obs["depth"]), dtype=torch.float32)

    def _critic_targets(self, policy_traj: torch.Tensor, lab: Labels) -> tuple[torch.Tensor, torch.Tensor]:
        """Critic trajectory (N, K, 3) and its safety target (N,) for the current state."""
        if self.critic_on_policy <= 0:
            return lab.waypoints, lab.safety
        pick = self.critic_rng.random(policy_traj.shape[0]) < self.critic_on_policy
        if not pick.any():
            return lab.waypoints, lab.safety
        traj = policy_traj.detach().cpu()
        own = torch.as_tensor(self.safety_fn(self.env, traj.numpy()[:, None])[:, 0], dtype=torch.float32)
        sel = torch.as_tensor(pick, device=self.device)
        critic = torch.where(sel[:, None, None], traj.to(self.device), lab.waypoints)
        return critic, torch.where(sel, own.to(self.device), lab.safety)

    def step(self, stats: RolloutStats) -> None:
        """One env-step for all envs: act, label, mix, store, step (see the module doc)."""
        t = time.perf_counter()
        tokens, goal, policy_traj = self._act(self.obs)
        t = stats.timed("act", t)
        lab = self.labels  # labels of the state self.obs was observed in
        use_policy = torch.as_tensor(self.mixer.choose(), device=self.device)
        executed, by_expert = mix_trajectories(policy_traj.to(self.device), lab.waypoints, use_policy, lab.valid)
        frames = self._frame_history(self.obs) if self.store_frames else (None, None)
        critic_traj, target = self._critic_targets(policy_traj, lab)
        self.storage.add(tokens, goal, lab.waypoints, target, lab.valid, by_expert, *frames,
                         critic_trajs=critic_traj)
        t = stats.timed("store", t)
        obs, _reward, terminated, truncated, info = self.env.step(executed.cpu().numpy())
        t = stats.timed("env", t)
        done = np.asarray(terminated, dtype=bool) | np.asarray(truncated, dtype=bool)
        self._episodes_ended(done, info, stats)
        self.obs, self.labels = obs, labels_from_info(info, self.device)
        stats.env_steps += int(done.shape[0])
        stats.expert_steps += int(by_expert.sum())
        stats.valid_labels += int(lab.valid.sum())
        stats.step_collisions += float(np.asarray(info.get("collided", np.zeros(done.shape)), dtype=np.float64).sum())
        stats.timed("episode", t)

    def collect(self, num_steps: int, progress: bool = False) -> RolloutStats:
        """Run ``num_steps`` steps (the storage must be empty and hold exactly that many)."""
        if self.obs is None:
            raise RuntimeError("RolloutWorker.collect: call reset(seed) first")
        stats = RolloutStats()
        t0 = time.perf_counter()
        steps = range(num_steps)
        if progress:
            from tqdm import tqdm
            steps = tqdm(steps, desc="rollout", leave=False, unit="step")
        self.policy.eval()
        for _ in steps:
            self.step(stats)
        stats.seconds = time.perf_counter() - t0
        return stats
