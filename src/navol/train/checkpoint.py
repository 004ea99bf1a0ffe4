"""Training checkpoints: the run's checkpoint directory and the training state, without pickle.

A run keeps ``checkpoints/iter-NNNNNN/`` directories. Each one is a policy
checkpoint (``config.json``, ``model.safetensors``, written by ``navol.policy``)
plus ``training_state/``: ``optimizer.safetensors`` and ``rng.safetensors``
(tensors) and ``state.json`` (optimizer hyperparameters, numpy generator
states, iteration, scene schedule, anything else JSON-able). A checkpoint is
written into a hidden temporary directory and renamed into place only when
complete, so a directory named ``iter-*`` is always whole: a run killed at any
moment loses at most the iteration in progress.
"""

from __future__ import annotations

import json
import logging
import os
import re
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from navol.errors import CheckpointError

logger = logging.getLogger(__name__)

__all__ = ["TrainingState", "save_training_state", "load_training_state", "CheckpointManager",
           "flatten_optimizer_state", "unflatten_optimizer_state"]

STATE_DIR = "training_state"
SCHEMA_VERSION = 1
_NAME = re.compile(r"^iter-(\d{6,})$")


def flatten_optimizer_state(sd: dict) -> tuple[dict[str, torch.Tensor], dict]:
    """Split a torch optimizer ``state_dict`` into named tensors and a JSON-able rest."""
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, dict[str, Any]] = {}
    for pid, st in sd["state"].items():
        for key, val in st.items():
            if torch.is_tensor(val):
                tensors[f"state.{pid}.{key}"] = val.detach().cpu().contiguous()
            else:
                scalars.setdefault(str(pid), {})[key] = val
    meta = {"param_groups": json.loads(json.dumps(sd["param_groups"])), "scalars": scalars,
            "tensor_state_ids": sorted({int(k.split(".")[1]) for k in tensors})}
    return tensors, meta


def unflatten_optimizer_state(tensors: dict[str, torch.Tensor], meta: dict) -> dict:
    """Inverse of :func:`flatten_optimizer_state`."""
    state: dict[int, dict[str, Any]] = {}
    for name, val in tensors.items():
        _, pid, key = name.split(".", 2)
        state.setdefault(int(pid), {})[key] = val
    for pid, st in meta.get("scalars", {}).items():
        state.setdefault(int(pid), {}).update(st)
    groups = meta["param_groups"]
    for g in groups:
        if "betas" in g and isinstance(g["betas"], list):
            g["betas"] = tuple(g["betas"])
    return {"state": state, "param_groups": groups}


@dataclass
class TrainingState:
    """Everything besides the model needed to continue a run exactly.

    optimizer: a torch optimizer state_dict; torch_rng: named RNG states
    (uint8 tensors, from ``torch.Generator.get_state()`` / ``torch.get_rng_state()``);
    numpy_rng: named ``np.random.Generator.bit_generator.state`` dicts;
    iteration: completed iterations (or optimizer steps); extra: JSON-able.
    """

    optimizer: dict | None = None
    torch_rng: dict[str, torch.Tensor] = field(default_factory=dict)
    numpy_rng: dict[str, dict] = field(default_factory=dict)
    iteration: int = 0
    extra: dict[str, Any] = field(default_factory=dict)


def save_training_state(path: str | os.PathLike, state: TrainingState) -> Path:
    """Write ``state`` into directory ``path`` (created) as safetensors + JSON."""
    from safetensors.torch import save_file
    out = Path(path)
    out.mkdir(parents=True, exist_ok=True)
    meta: dict[str, Any] = {"schema_version": SCHEMA_VERSION, "iteration": int(state.iteration),
                            "numpy_rng": state.numpy_rng, "extra": state.extra}
    if state.optimizer is not None:
        tensors, opt_meta = flatten_optimizer_state(state.optimizer)
        save_file(tensors, str(out / "optimizer.safetensors"))
        meta["optimizer"] = opt_meta
    rng = {k: v.detach().cpu().contiguous() for k, v in state.torch_rng.items()}
    save_file(rng, str(out / "rng.safetensors"))
    (out / "state.json").write_text(json.dumps(meta, indent=1, sort_keys=True))
    return out


def load_training_state(path: str | os.PathLike) -> TrainingState:
    """Read a directory written by :func:`save_training_state`."""
    from safetensors.torch import load_file
    d = Path(path)
    meta_path = d / "state.json"
    if not meta_path.is_file():
        raise CheckpointError(f"{d}: no training state (state.json missing)")
    try:
        meta = json.loads(meta_path.read_text())
    except json.JSONDecodeError as e:
        raise CheckpointError(f"{meta_path}: corrupt JSON ({e})") from None
    if meta.get("schema_version") != SCHEMA_VERSION:
        raise CheckpointError(f"{meta_path}: schema_version {meta.get('schema_version')!r}, "
                              f"expected {SCHEMA_VERSION}")
    opt = None
    if "optimizer" in meta:
        opt = unflatten_optimizer_state(load_file(str(d / "optimizer.safetensors")), meta["optimizer"])
    rng = load_file(str(d / "rng.safetensors")) if (d / "rng.safetensors").is_file() else {}
    return TrainingState(optimizer=opt, torch_rng=rng, numpy_rng=meta.get("numpy_rng", {}),
                         iteration=int(meta["iteration"]), extra=meta.get("extra", {}))


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(str(path), os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


class CheckpointManager:
    """The ``checkpoints/`` folder of a run: atomic writes, newest-first lookup, pruning."""

    def __init__(self, root: str | os.PathLike, keep: int = 2):
        self.root = Path(root)
        self.keep = keep

    def path_for(self, iteration: int) -> Path:
        """Final directory of the checkpoint after ``iteration`` completed iterations."""
        return self.root / f"iter-{iteration:06d}"

    def list(self) -> list[tuple[int, Path]]:
        """Complete checkpoints (iteration, path), oldest first; temporaries are ignored."""
        if not self.root.is_dir():
            return []
        found = []
        for p in self.root.iterdir():
            m = _NAME.match(p.name)
            if m and p.is_dir():
                found.append((int(m.group(1)), p))
        return sorted(found)

    def latest(self) -> Path | None:
        """The newest complete checkpoint, or None."""
        items = self.list()
        return items[-1][1] if items else None

    def save(self, iteration: int, write: Callable[[Path], None]) -> Path:
        """Call ``write(tmp_dir)`` then rename ``tmp_dir`` to ``iter-NNNNNN`` atomically.

        ``write`` must create everything of the checkpoint inside the directory
        it is given (which does not exist yet). Older checkpoints beyond
        ``keep`` are removed afterwards; leftover temporaries of killed runs too.
        """
        self.root.mkdir(parents=True, exist_ok=True)
        final = self.path_for(iteration)
        tmp = self.root / f".tmp-{final.name}-{os.getpid()}"
        if tmp.exists():
            shutil.rmtree(tmp)
        write(tmp)
        if not tmp.is_dir():
            raise CheckpointError(f"{tmp}: checkpoint writer created no directory")
        for f in tmp.rglob("*"):
            if f.is_file():
                with open(f, "rb") as fh:
                    os.fsync(fh.fileno())
        if final.exists():
            old = self.root / f".old-{final.name}-{os.getpid()}"
            os.rename(final, old)
            os.rename(tmp, final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, final)
        _fsync_dir(self.root)
        self._prune()
        logger.info("checkpoint %s", final)
        return final

    def _prune(self) -> None:
        items = self.list()
        for _, p in items[:-self.keep]:
            shutil.rmtree(p, ignore_errors=True)
        for p in self.root.iterdir():
            if p.name.startswith((".tmp-", ".old-")) and not p.name.endswith(f"-{os.getpid()}"):
                shutil.rmtree(p, ignore_errors=True)


def generator_states(gens: dict[str, torch.Generator]) -> dict[str, torch.Tensor]:
    """``{name: gen.get_state()}`` for torch generators, plus the global CPU RNG as 'global'."""
    out = {k: g.get_state() for k, g in gens.items()}
    out["global"] = torch.get_rng_state()
    return out


def restore_generators(gens: dict[str, torch.Generator], states: dict[str, torch.Tensor]) -> None:
    """Restore generator states saved by :func:`generator_states` (missing names are an error)."""
    for k, g in gens.items():
        if k not in states:
            raise CheckpointError(f"training state has no RNG state for {k!r} (has {sorted(states)})")
        g.set_state(states[k])
    if "global" in states:
        torch.set_rng_state(states["global"])


def numpy_states(rngs: dict[str, np.random.Generator]) -> dict[str, dict]:
    """``{name: rng.bit_generator.state}`` (JSON-able dicts)."""
    return {k: r.bit_generator.state for k, r in rngs.items()}


def restore_numpy(rngs: dict[str, np.random.Generator], states: dict[str, dict]) -> None:
    """Restore numpy generator states saved by :func:`numpy_states`."""
    for k, r in rngs.items():
        if k not in states:
            raise CheckpointError(f"training state has no numpy RNG state for {k!r}")
        r.bit_generator.state = states[k]
