"""torch.distributed helpers: one process per rank, started by torchrun (or a test's spawn).

``init_distributed`` reads torchrun's environment (RANK, WORLD_SIZE, LOCAL_RANK,
MASTER_ADDR, MASTER_PORT); without it the run is a single process and every
helper here is a no-op. The backend is gloo on CPU and nccl on CUDA. Multi-node
runs work through torchrun's own rendezvous (``--nnodes``, ``--rdzv-endpoint``);
nothing here depends on the number of nodes.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TypeVar

import torch
import torch.distributed as dist

from navol.errors import ConfigError

logger = logging.getLogger(__name__)

__all__ = ["DistContext", "init_distributed", "shutdown", "wrap_ddp", "all_reduce_mean",
           "all_reduce_sum", "shard", "barrier", "resolve_device"]

T = TypeVar("T")


@dataclass(frozen=True)
class DistContext:
    """Where this process stands: rank, world size, local rank, backend and device."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0
    backend: str = "none"
    device: torch.device = torch.device("cpu")

    @property
    def is_main(self) -> bool:
        """True on rank 0, the only rank that logs, writes TensorBoard and checkpoints."""
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        """True when more than one process takes part."""
        return self.world_size > 1


def resolve_device(pref: str, local_rank: int = 0) -> torch.device:
    """``'cpu'``, ``'cuda'`` or ``'auto'`` -> a torch.device (cuda:LOCAL_RANK for CUDA)."""
    if pref == "auto":
        pref = "cuda" if torch.cuda.is_available() else "cpu"
    if pref == "cuda":
        if not torch.cuda.is_available():
            raise ConfigError("device: 'cuda' requested but torch.cuda.is_available() is False")
        torch.cuda.set_device(local_rank)
        return torch.device("cuda", local_rank)
    return torch.device("cpu")


def init_distributed(device_pref: str = "cpu", env: dict[str, str] | None = None,
                     init_method: str | None = None) -> DistContext:
    """Initialise the process group from torchrun's env vars (no-op for one process).

    env: the environment to read (default ``os.environ``); init_method: an
    explicit rendezvous URL (tests use ``file://``), else ``env://``.
    """
    env = dict(os.environ) if env is None else env
    world = int(env.get("WORLD_SIZE", "1"))
    rank = int(env.get("RANK", "0"))
    local = int(env.get("LOCAL_RANK", str(rank)))
    device = resolve_device(device_pref, local)
    if world <= 1:
        return DistContext(device=device)
    backend = "nccl" if device.type == "cuda" else "gloo"
    if not dist.is_initialized():
        dist.init_process_group(backend=backend, init_method=init_method or "env://",
                                rank=rank, world_size=world)
    logger.info("rank %d/%d (local %d) on %s, backend %s", rank, world, local, device, backend)
    return DistContext(rank=rank, world_size=world, local_rank=local, backend=backend, device=device)


def shutdown(ctx: DistContext) -> None:
    """Destroy the process group when one was created."""
    if ctx.distributed and dist.is_initialized():
        dist.destroy_process_group()


def barrier(ctx: DistContext) -> None:
    """Wait for every rank (no-op for one process)."""
    if ctx.distributed:
        dist.barrier()


def wrap_ddp(module: torch.nn.Module, ctx: DistContext,
             find_unused_parameters: bool = True) -> torch.nn.Module:
    """Wrap ``module`` in DistributedDataParallel when distributed, else return it.

    DDP broadcasts rank 0's parameters and buffers at construction, so every
    rank starts from identical weights; gradients of trainable parameters are
    averaged during ``backward``. Parameters with ``requires_grad=False``
    (a frozen encoder) are ignored. ``find_unused_parameters`` allows parts of
    the policy that a loss does not touch (other goal encoders).
    """
    if not ctx.distributed:
        return module
    from torch.nn.parallel import DistributedDataParallel
    ids = [ctx.device.index] if ctx.device.type == "cuda" else None
    return DistributedDataParallel(module, device_ids=ids,
                                   find_unused_parameters=find_unused_parameters)


def all_reduce_sum(values: dict[str, float], ctx: DistContext) -> dict[str, float]:
    """Sum each scalar over ranks (float64 on the context's device)."""
    if not ctx.distributed or not values:
        return dict(values)
    keys = sorted(values)
    t = torch.tensor([float(values[k]) for k in keys], dtype=torch.float64, device=ctx.device)
    dist.all_reduce(t, op=dist.ReduceOp.SUM)
    return {k: float(v) for k, v in zip(keys, t.tolist())}


def all_reduce_mean(values: dict[str, float], ctx: DistContext) -> dict[str, float]:
    """Mean of each scalar over ranks."""
    summed = all_reduce_sum(values, ctx)
    return {k: v / ctx.world_size for k, v in summed.items()}


def shard(items: Sequence[T], ctx: DistContext) -> list[T]:
    """This rank's disjoint share of ``items`` (round-robin: items[rank::world_size]).

    Raises ValueError when there are fewer items than ranks, since a rank
    without a share would have nothing to run on.
    """
    if len(items) < ctx.world_size:
        raise ValueError(f"cannot split {len(items)} items over {ctx.world_size} ranks; "
                         "use at least one scene per rank (raise scenes.num_scenes)")
    return list(items[ctx.rank::ctx.world_size])
