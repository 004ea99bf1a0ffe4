"""The rollout buffer of the online loop: exactly T x N entries per rollout, preallocated.

One entry is what the update needs for one env-step: the visual tokens the
policy computed while acting (reused, never recomputed, when the encoder is
frozen), the point goal, the expert's label for the state the observation was
taken in, its safety target and validity, and whether the executed trajectory
was the expert's. The buffer's size is computed before anything is allocated
and checked against a memory limit, so an oversized run fails at start-up with
the knob to turn, not hours later with an out-of-memory kill.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import torch

from navol.errors import ConfigError
from navol.geometry import NUM_WAYPOINTS

__all__ = ["StorageSpec", "RolloutStorage", "Minibatch"]

_FIELDS = ("tokens", "goal", "expert", "safety", "valid", "by_expert", "critic_trajs")
_OBS_FIELDS = ("rgb_frames", "depth")


@dataclass(frozen=True)
class StorageSpec:
    """Shapes of one rollout buffer.

    num_steps: T rollout steps; num_envs: N envs of this rank; token_shape: the
    shape of one observation's tokens (e.g. (L, D)); goal_dim: size of one goal
    vector; horizon: K waypoints per label; keep_rollouts: past rollouts kept
    besides the latest; token_dtype: dtype tokens are stored in.
    """

    num_steps: int
    num_envs: int
    token_shape: tuple[int, ...]
    goal_dim: int = 3
    horizon: int = NUM_WAYPOINTS
    keep_rollouts: int = 0
    token_dtype: torch.dtype = torch.float32
    obs_shape: tuple[int, int, int] | None = None

    @property
    def slots(self) -> int:
        """Rollouts held at once (latest + kept)."""
        return self.keep_rollouts + 1

    def bytes_per_entry(self) -> int:
        """Bytes one env-step occupies (tokens, goal, label, safety, flags)."""
        tok = math.prod(self.token_shape) * torch.empty((), dtype=self.token_dtype).element_size()
        obs = 0
        if self.obs_shape is not None:
            m, h, w = self.obs_shape
            obs = m * h * w * 3 + h * w * 4
        return tok + obs + 4 * self.goal_dim + 2 * 4 * self.horizon * 3 + 4 + 1 + 1

    def total_bytes(self) -> int:
        """Bytes of the whole buffer: slots x T x N x bytes_per_entry."""
        return self.slots * self.num_steps * self.num_envs * self.bytes_per_entry()

    def check_memory(self, limit_gb: float) -> None:
        """Raise :class:`ConfigError` naming the knobs when the buffer exceeds ``limit_gb``."""
        need = self.total_bytes()
        if need > limit_gb * 1e9:
            per = self.bytes_per_entry()
            raise ConfigError(
                f"rollout buffer needs {need / 1e9:.2f} GB = (keep_rollouts+1={self.slots}) x "
                f"num_steps={self.num_steps} x num_envs={self.num_envs} x {per / 1e3:.1f} kB per entry "
                f"(tokens {tuple(self.token_shape)} {self.token_dtype}"
                f"{', raw frames ' + str(self.obs_shape) if self.obs_shape else ''}), over "
                f"memory_limit_gb={limit_gb}; lower num_steps, num_envs or keep_rollouts, use a policy "
                f"with fewer/smaller tokens{', keep the encoder frozen' if self.obs_shape else ''}, "
                f"or raise memory_limit_gb")


@dataclass
class Minibatch:
    """One minibatch drawn from the buffer; every tensor leads with the batch size B.

    tokens: (B, *token_shape); goal: (B, goal_dim) float32 [m, base frame];
    expert: (B, K, 3) float32 cumulative (x, y, yaw) [m, rad, base frame];
    safety: (B,) float32; valid: (B,) bool; by_expert: (B,) bool;
    rgb_frames: (B, M, H, W, 3) uint8 oldest first and depth: (B, H, W)
    float32 [m] when the storage keeps raw observations, else None;
    critic_trajs: (B, K, 3) trajectories the critic is trained on with target
    ``safety`` (None in a batch: the expert's); rays: (B, R) float32 clearance rays [m]
    (:mod:`navol.nav.clearance_rays`) and ctg: (B, P) float32 cost-to-go probes in [-1, 1]
    (:mod:`navol.nav.cost_to_go`), auxiliary targets of datasets collected with them.
    """

    tokens: torch.Tensor
    goal: torch.Tensor
    expert: torch.Tensor
    safety: torch.Tensor
    valid: torch.Tensor
    by_expert: torch.Tensor
    rgb_frames: torch.Tensor | None = None
    depth: torch.Tensor | None = None
    critic_trajs: torch.Tensor | None = None
    rays: torch.Tensor | None = None
    ctg: torch.Tensor | None = None

    def cat(self, other: "Minibatch") -> "Minibatch":
        """This batch followed by ``other`` (both with or both without raw frames).

        A side without ``critic_trajs`` contributes its expert trajectories (what None means);
        ``rays`` and ``ctg`` are kept only when both sides have them."""
        def both(a, b):
            return None if a is None and b is None else torch.cat([a, b])

        def if_both(a, b):
            return None if a is None or b is None else torch.cat([a, b])
        ct = None
        if self.critic_trajs is not None or other.critic_trajs is not None:
            ct = torch.cat([self.expert if self.critic_trajs is None else self.critic_trajs,
                            other.expert if other.critic_trajs is None else other.critic_trajs])
        return Minibatch(torch.cat([self.tokens, other.tokens]), torch.cat([self.goal, other.goal]),
                         torch.cat([self.expert, other.expert]), torch.cat([self.safety, other.safety]),
                         torch.cat([self.valid, other.valid]), torch.cat([self.by_expert, other.by_expert]),
                         both(self.rgb_frames, other.rgb_frames), both(self.depth, other.depth), ct,
                         if_both(self.rays, other.rays), if_both(self.ctg, other.ctg))


class RolloutStorage:
    """Preallocated buffer of ``slots x T x N`` entries on ``device``.

    ``add`` writes one step for all N envs; after T adds the rollout is full.
    ``minibatches`` iterates E epochs of shuffled minibatches over every filled
    entry (latest rollout plus up to ``keep_rollouts`` earlier ones); ``clear``
    ends the update: the latest rollout is dropped (``keep_rollouts`` = 0) or
    kept as history, and the next rollout starts at step 0.
    """

    def __init__(self, spec: StorageSpec, device: torch.device | str = "cpu",
                 memory_limit_gb: float | None = None):
        if memory_limit_gb is not None:
            spec.check_memory(memory_limit_gb)
        self.spec = spec
        self.device = torch.device(device)
        R, T, N, K = spec.slots, spec.num_steps, spec.num_envs, spec.horizon
        kw = {"device": self.device}
        self.tokens = torch.zeros((R, T, N, *spec.token_shape), dtype=spec.token_dtype, **kw)
        self.goal = torch.zeros((R, T, N, spec.goal_dim), dtype=torch.float32, **kw)
        self.expert = torch.zeros((R, T, N, K, 3), dtype=torch.float32, **kw)
        self.safety = torch.zeros((R, T, N), dtype=torch.float32, **kw)
        self.valid = torch.zeros((R, T, N), dtype=torch.bool, **kw)
        self.by_expert = torch.zeros((R, T, N), dtype=torch.bool, **kw)
        self.critic_trajs = torch.zeros((R, T, N, K, 3), dtype=torch.float32, **kw)
        self.fields = _FIELDS
        if spec.obs_shape is not None:
            m, h, w = spec.obs_shape
            self.rgb_frames = torch.zeros((R, T, N, m, h, w, 3), dtype=torch.uint8, **kw)
            self.depth = torch.zeros((R, T, N, h, w), dtype=torch.float32, **kw)
            self.fields = _FIELDS + _OBS_FIELDS
        self.step = 0            # next step index in the current slot
        self.slot = 0            # slot being filled
        self.filled_slots = 0    # earlier complete rollouts kept (<= keep_rollouts)

    # -- filling -------------------------------------------------------------------------------
    @property
    def full(self) -> bool:
        """True once the current rollout holds T steps."""
        return self.step == self.spec.num_steps

    def __len__(self) -> int:
        """Entries available to the update: kept rollouts x T x N + filled steps x N."""
        return (self.filled_slots * self.spec.num_steps + self.step) * self.spec.num_envs

    def add(self, tokens: torch.Tensor, goal: torch.Tensor, expert: torch.Tensor,
            safety: torch.Tensor, valid: torch.Tensor, by_expert: torch.Tensor,
            rgb_frames: torch.Tensor | None = None, depth: torch.Tensor | None = None,
            critic_trajs: torch.Tensor | None = None) -> None:
        """Store one step for all N envs (shapes as :class:`Minibatch` with B = N).

        ``safety`` is the critic target of ``critic_trajs`` (default: the expert
        trajectory). rgb_frames and depth are required exactly when the spec
        has obs_shape.
        """
        if self.full:
            raise RuntimeError(f"RolloutStorage: already holds num_steps={self.spec.num_steps} steps; "
                               "call clear() after the update")
        N = self.spec.num_envs
        vals = dict(tokens=tokens, goal=goal, expert=expert, safety=safety, valid=valid,
                    by_expert=by_expert, critic_trajs=expert if critic_trajs is None else critic_trajs)
        if self.spec.obs_shape is not None:
            if rgb_frames is None or depth is None:
                raise ValueError("RolloutStorage.add: this buffer stores raw frames (encoder fine-tuning); "
                                 "pass rgb_frames and depth")
            vals.update(rgb_frames=torch.as_tensor(rgb_frames), depth=torch.as_tensor(depth))
        for name, v in vals.items():
            buf = getattr(self, name)
            if tuple(v.shape) != tuple(buf.shape[3:]) and tuple(v.shape) != (N, *buf.shape[3:]):
                raise ValueError(f"RolloutStorage.add: {name} has shape {tuple(v.shape)}, "
                                 f"expected {(N, *buf.shape[3:])}")
            buf[self.slot, self.step].copy_(v.detach().reshape(N, *buf.shape[3:]))
        self.step += 1

    def clear(self) -> None:
        """End the update: drop the latest rollout, or keep it as history when keep_rollouts > 0."""
        if self.spec.keep_rollouts > 0 and self.full:
            self.filled_slots = min(self.filled_slots + 1, self.spec.keep_rollouts)
            self.slot = (self.slot + 1) % self.spec.slots
        self.step = 0

    # -- reading -------------------------------------------------------------------------------
    def _flat_index(self) -> torch.Tensor:
        """Flat indices (slot * T * N + t * N + n) of every entry available to the update."""
        T, N, R = self.spec.num_steps, self.spec.num_envs, self.spec.slots
        cur = torch.arange(self.step * N) + self.slot * T * N
        past = [torch.arange(T * N) + ((self.slot - k) % R) * T * N
                for k in range(1, self.filled_slots + 1)]
        return torch.cat([cur, *past])

    def gather(self, index: torch.Tensor) -> Minibatch:
        """The entries at flat indices ``index`` (as returned by the iterator's order)."""
        index = index.to(self.device)
        out = {}
        for name in self.fields:
            buf = getattr(self, name)
            out[name] = buf.reshape(-1, *buf.shape[3:])[index]
        return Minibatch(**out)

    def minibatches(self, batch_size: int, epochs: int,
                    generator: torch.Generator | None = None) -> Iterator[Minibatch]:
        """Yield ``epochs`` passes of shuffled minibatches of ``batch_size`` entries.

        Every available entry is visited once per epoch; the last minibatch of
        an epoch is smaller when ``len(self)`` is not a multiple of batch_size.
        The order comes only from ``generator`` (CPU), so it is reproducible.
        """
        flat = self._flat_index()
        if len(flat) == 0:
            raise RuntimeError("RolloutStorage.minibatches: the buffer is empty")
        for _ in range(epochs):
            perm = flat[torch.randperm(len(flat), generator=generator)]
            for start in range(0, len(perm), batch_size):
                yield self.gather(perm[start:start + batch_size])

    def num_minibatches(self, batch_size: int, epochs: int) -> int:
        """Minibatches :meth:`minibatches` yields for these settings."""
        return epochs * math.ceil(len(self) / batch_size)

    def expert_fraction(self) -> float:
        """Fraction of the current rollout's env-steps executed by the expert."""
        if self.step == 0:
            return 0.0
        return float(self.by_expert[self.slot, :self.step].float().mean())
