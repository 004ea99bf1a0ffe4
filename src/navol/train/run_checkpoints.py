"""Training checkpoints: the run's checkpoint folder and JSON-able RNG states, without pickle.

A run keeps ``checkpoints/iter-NNNNNN/`` directories. Each one is a policy
checkpoint written by :func:`navol.policy.save_checkpoint` (``config.json``,
``model.safetensors``, ``training_state/`` with the optimizer, the global torch
RNG, the iteration and JSON extras), so ``--init`` accepts any of them. The
training loop's own generators (rollout noise, minibatch order, loss noise,
expert/policy mixer) are stored per rank in the JSON extras, encoded by the
helpers here. A checkpoint is written into a hidden temporary directory,
flushed to disk and renamed into place only when complete
(:func:`navol.atomic.replace_dir`), so a directory named ``iter-*`` is always
whole: a run killed at any moment loses at most the iteration in progress.
Temporaries of killed runs (hidden ``.<name>.tmp-*`` / ``.<name>.old-*``) are
removed at the next save. A checkpoint that is whole but unreadable (a disk
error, a file truncated by hand) is skipped by
:meth:`CheckpointManager.latest_loadable` in favour of the one before it.
"""

from __future__ import annotations

import base64
import logging
import os
import re
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from navol.atomic import replace_dir, temp_sibling
from navol.errors import CheckpointError

logger = logging.getLogger(__name__)

__all__ = ["CheckpointManager", "list_checkpoints", "generator_states", "restore_generators", "numpy_states", "restore_numpy"]

_NAME = re.compile(r"^iter-(\d{6,})$")
#: Hidden temporaries of :func:`navol.atomic.temp_sibling`: ``.<target>.tmp-PID-HEX`` / ``.<target>.old-PID-HEX``
#: (older runs also left ``.tmp-iter-N-PID`` / ``.old-iter-N-PID``).
_TEMP = re.compile(r"^\.(?:.*\.)?(?:tmp|old)-")


def list_checkpoints(root: str | os.PathLike) -> list[tuple[int, Path]]:
    """The complete checkpoints (iteration, path) in folder ``root``, oldest first; temporaries are ignored.
    Reads only (unlike :class:`CheckpointManager`, which cleans other processes' temporaries)."""
    root = Path(root)
    if not root.is_dir():
        return []
    found = []
    for p in root.iterdir():
        m = _NAME.match(p.name)
        if m and p.is_dir():
            found.append((int(m.group(1)), p))
    return sorted(found)


class CheckpointManager:
    """The ``checkpoints/`` folder of a run: atomic writes, newest-first lookup, pruning."""

    def __init__(self, root: str | os.PathLike, keep: int = 2):
        self.root = Path(root)
        self.keep = keep
        self._clean_temporaries()  # leftovers of a run killed while saving or pruning

    def path_for(self, iteration: int) -> Path:
        """Final directory of the checkpoint after ``iteration`` completed iterations."""
        return self.root / f"iter-{iteration:06d}"

    def list(self) -> list[tuple[int, Path]]:
        """Complete checkpoints (iteration, path), oldest first; temporaries are ignored."""
        return list_checkpoints(self.root)

    def latest(self) -> Path | None:
        """The newest complete checkpoint, or None."""
        items = self.list()
        return items[-1][1] if items else None

    def latest_loadable(self, load: Callable[[Path], object]) -> Path | None:
        """The newest checkpoint that ``load(path)`` reads without :class:`CheckpointError`, or None.

        An unreadable newer checkpoint is logged and skipped (the previous one
        is used); when checkpoints exist but none is readable the error names
        them all, rather than silently restarting the run from scratch.
        """
        items = self.list()
        problems = []
        for _, path in reversed(items):
            try:
                load(path)
            except CheckpointError as e:
                logger.warning("%s is unreadable (%s); falling back to the previous checkpoint", path, e)
                problems.append(str(e))
                continue
            return path
        if items:
            raise CheckpointError(f"{self.root}: none of the {len(items)} checkpoints is readable: "
                                  + "; ".join(problems))
        return None

    @staticmethod
    def iteration_of(path: str | os.PathLike) -> int:
        """The iteration (or step) count of a checkpoint directory named ``iter-NNNNNN``."""
        m = _NAME.match(Path(path).name)
        if not m:
            raise CheckpointError(f"{path}: not a run checkpoint (named iter-NNNNNN)")
        return int(m.group(1))

    def save(self, iteration: int, write: Callable[[Path], None]) -> Path:
        """Call ``write(tmp_dir)`` then swap ``tmp_dir`` in as ``iter-NNNNNN`` (:func:`navol.atomic.replace_dir`).

        ``write`` must create everything of the checkpoint inside the directory
        it is given (which does not exist yet). Older checkpoints beyond
        ``keep`` are removed afterwards; leftover temporaries of killed runs too.
        """
        self.root.mkdir(parents=True, exist_ok=True)
        final = self.path_for(iteration)
        tmp = temp_sibling(final)
        try:
            write(tmp)
            if not tmp.is_dir():
                raise CheckpointError(f"{tmp}: checkpoint writer created no directory")
            replace_dir(tmp, final)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        self._prune()
        logger.info("checkpoint %s", final)
        return final

    def _prune(self) -> None:
        """Remove checkpoints beyond ``keep``: each is first renamed to a hidden name (one atomic
        rename), then deleted, so a kill mid-delete never leaves a broken ``iter-*`` directory."""
        items = self.list()
        for _, p in items[:-self.keep]:
            hidden = temp_sibling(p, "old")
            os.replace(p, hidden)
            shutil.rmtree(hidden, ignore_errors=True)
        self._clean_temporaries()

    def _clean_temporaries(self) -> None:
        """Delete hidden temporaries that other (killed) processes left."""
        if not self.root.is_dir():
            return
        mine = re.compile(rf"-{os.getpid()}(?:-|$)")
        for p in self.root.iterdir():
            if _TEMP.match(p.name) and not mine.search(p.name):
                shutil.rmtree(p, ignore_errors=True)


def generator_states(gens: dict[str, torch.Generator]) -> dict[str, str]:
    """``{name: base64 of gen.get_state()}`` (JSON-able) for torch CPU generators."""
    return {k: base64.b64encode(g.get_state().numpy().tobytes()).decode("ascii") for k, g in gens.items()}


def restore_generators(gens: dict[str, torch.Generator], states: dict[str, str]) -> None:
    """Restore generator states saved by :func:`generator_states` (a missing name is an error)."""
    for k, g in gens.items():
        if k not in states:
            raise CheckpointError(f"training state has no RNG state for {k!r} (has {sorted(states)})")
        raw = np.frombuffer(base64.b64decode(states[k]), dtype=np.uint8).copy()
        g.set_state(torch.from_numpy(raw))


def numpy_states(rngs: dict[str, np.random.Generator]) -> dict[str, dict]:
    """``{name: rng.bit_generator.state}`` (JSON-able dicts)."""
    return {k: r.bit_generator.state for k, r in rngs.items()}


def restore_numpy(rngs: dict[str, np.random.Generator], states: dict[str, dict]) -> None:
    """Restore numpy generator states saved by :func:`numpy_states`."""
    for k, r in rngs.items():
        if k not in states:
            raise CheckpointError(f"training state has no numpy RNG state for {k!r}")
        r.bit_generator.state = states[k]
