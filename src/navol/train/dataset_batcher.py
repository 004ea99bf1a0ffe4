"""``DatasetBatcher``: minibatches of a collected expert dataset, with each sample's RGB memory and critic target.

Used by offline pretraining (every step), by the online loop's replay of an
offline dataset and by the held-out diagnostics probe (the same frames and tokens).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from navol.train.dataset import ExpertDataset
from navol.train.storage import Minibatch

__all__ = ["DatasetBatcher"]


class DatasetBatcher:
    """Turns dataset indices into :class:`Minibatch` es with RGB memory and critic targets."""

    def __init__(self, data: ExpertDataset, memory_size: int, device: torch.device | str = "cpu",
                 memory_stride: int = 1):
        self.data = data
        self.a = data.arrays
        self.mem = data.memory_index(memory_size, memory_stride)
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
                      by_expert=torch.ones(len(idx), dtype=torch.bool, device=dev), critic_trajs=t(critic),
                      rays=t(a["rays"][idx]) if "rays" in a else None,
                      ctg=t(a["ctg"][idx]) if "ctg" in a else None)
        if self.tokens is not None:
            return Minibatch(tokens=self.tokens[torch.as_tensor(idx, device=dev)], **common)
        return Minibatch(tokens=torch.empty(len(idx), 0, device=dev), rgb_frames=t(self.frames(idx), torch.uint8),
                         depth=t(a["depth"][idx]), **common)
