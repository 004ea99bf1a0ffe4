"""Per-environment memory of the encoded RGB patch tokens of the last M frames.

NavDP feeds the last ``M`` RGB frames (missing ones are black images) to the
compressor. Encoding each frame once and keeping its patch tokens gives the
same tokens at a fraction of the cost: the ViT runs on one frame per step, not
``M``. Frames are ordered oldest first, the current frame last.

With ``stride`` k > 1 the M frames are every k-th of the last (M − 1)·k + 1 steps
(the ring keeps them all), so a memory of 4 frames at stride 7 spans 3.15 s at the
0.15 s control step instead of 0.45 s.
"""

from __future__ import annotations

import torch

from navol.errors import InputError

__all__ = ["FrameMemory"]


class FrameMemory:
    """Ring of (N, (M − 1)·stride + 1, P, C) patch tokens, read as (N, M, P, C) every ``stride``-th frame;
    ``blank`` (P, C) tokens fill empty slots."""

    def __init__(self, size: int, stride: int = 1):
        if int(size) < 1 or int(stride) < 1:
            raise ValueError(f"FrameMemory: size and stride must be >= 1, got {size}, {stride}")
        self.size, self.stride = int(size), int(stride)
        self.span = (self.size - 1) * self.stride + 1  # frames the ring keeps
        self.buffer: torch.Tensor | None = None

    @property
    def num_envs(self) -> int | None:
        return None if self.buffer is None else self.buffer.shape[0]

    def push(self, tokens: torch.Tensor, blank: torch.Tensor | None = None, env_ids=None) -> torch.Tensor:
        """Append the current frame's tokens (N, P, C); returns the memory (N, M, P, C) (every ``stride``-th)
        (gradients, if any, flow to the current frame only).

        The first push (or one after :meth:`clear`) starts every env with
        ``M - 1`` blank frames. A push with another N raises InputError (call
        ``reset()`` first when the number of environments changes). ``env_ids`` (N,) int:
        the tokens are those of these envs of a larger memory (the others are left as they are).
        """
        if env_ids is not None:
            return self._push_rows(tokens, torch.as_tensor(env_ids, dtype=torch.long).reshape(-1))
        n, p, c = tokens.shape
        if self.buffer is None:
            if blank is None:
                raise ValueError("blank tokens are needed to start an empty memory")
            self.buffer = blank.to(tokens)[None, None].expand(n, self.span, p, c).clone()
        elif self.buffer.shape[0] != n:
            raise InputError(f"rgb: batch of {n} envs but the policy memory holds {self.buffer.shape[0]}; "
                             "call reset() before changing the number of environments")
        mem = torch.cat([self.buffer[:, 1:], tokens[:, None].to(self.buffer)], dim=1)
        self.buffer = mem.detach()  # stored frames never carry an autograd graph into later steps
        return mem[:, ::self.stride]

    def _push_rows(self, tokens: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        if self.buffer is None:
            raise InputError("rgb: the policy memory holds no envs yet; the first step must cover every env")
        if idx.numel() != tokens.shape[0] or (idx.numel() and not 0 <= int(idx.min()) <= int(idx.max())
                                              < self.buffer.shape[0]):
            raise InputError(f"env_ids: {idx.numel()} ids in [0, {self.buffer.shape[0]}) expected for "
                             f"{tokens.shape[0]} observations, got {idx.tolist()}")
        mem = torch.cat([self.buffer[idx, 1:], tokens[:, None].to(self.buffer)], dim=1)
        self.buffer[idx] = mem.detach()
        return mem[:, ::self.stride]

    def reset(self, env_ids, blank: torch.Tensor) -> None:
        """Clear the listed envs (indices or bool mask) to blank frames; None clears all."""
        if env_ids is None or self.buffer is None:
            self.buffer = None
            return
        idx = torch.as_tensor(env_ids)
        if idx.dtype == torch.bool:
            idx = idx.nonzero().flatten()
        if idx.numel():
            self.buffer[idx.long()] = blank.to(self.buffer)[None, None]
