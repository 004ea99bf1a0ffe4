"""The scene schedule: which training scenes each rank's envs run in, iteration by iteration.

The pool has ``num_scenes`` procedural scenes (seed ``seed + i``, style
round-robin for ``mixed``) and the scene files of ``files``; each distributed rank owns a
disjoint share of each kind, and every build takes ``file_share`` of its scenes from the files. A rank
loads ``scenes_per_build`` of its scenes at a time (one compound asset for its
env); with ``rotate_every = k > 0`` it draws a new subset every k iterations.
The schedule's state (its generator and the current subset) goes into every
checkpoint, so a resumed run trains on the same scenes it would have.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from navol.errors import CheckpointError
from navol.scenes.procedural import ProceduralConfig, generate_scene
from navol.seeds import check_training_seeds
from navol.train.config import SceneSetConfig
from navol.train.distributed import DistContext, shard
from navol.train.scene_files import hashed_scene_files, load_training_scene

logger = logging.getLogger(__name__)

__all__ = ["SceneSpec", "SceneSchedule", "scene_pool", "generate_scenes", "FILE_STYLE"]

_MIXED = ("home", "office", "cluttered")


@dataclass(frozen=True)
class SceneSpec:
    """One training scene: a procedural generator style and seed, or (style ``"file"``) a scene
    file's path and content hash."""

    style: str
    seed: int = -1
    path: str = ""
    content_hash: str = ""

    @property
    def is_file(self) -> bool:
        return self.style == FILE_STYLE

    @property
    def label(self) -> str:
        """Short name for logs: ``home#12`` or the file's name."""
        return Path(self.path).name if self.is_file else f"{self.style}#{self.seed}"

    def to_json(self) -> dict:
        if self.is_file:
            return {"style": self.style, "path": self.path, "hash": self.content_hash}
        return {"style": self.style, "seed": self.seed}


#: the style of scene-file specs
FILE_STYLE = "file"


def scene_pool(cfg: SceneSetConfig) -> list[SceneSpec]:
    """The whole training pool (every rank sees the same list): the procedural scenes, then the
    scene files (hashed and checked against the benchmarks' held-out scenes)."""
    styles = _MIXED if cfg.style == "mixed" else (cfg.style,)
    pool = [SceneSpec(styles[i % len(styles)], cfg.seed + i) for i in range(cfg.num_scenes)]
    return pool + [SceneSpec(FILE_STYLE, path=p, content_hash=h) for p, h in hashed_scene_files(cfg.files)]


class SceneSchedule:
    """This rank's share of the pool and the subset its env holds at each iteration."""

    def __init__(self, cfg: SceneSetConfig, ctx: DistContext, seed: int):
        self.cfg = cfg
        pool = scene_pool(cfg)
        procedural = [s for s in pool if not s.is_file]
        procedural = shard(procedural, ctx) if procedural else []
        files = [s for s in pool if s.is_file][ctx.rank::ctx.world_size]
        if not procedural and not files:
            raise ValueError(f"cannot split {len(pool)} scene files over {ctx.world_size} ranks; use at least one "
                             "scene per rank (more scenes.files, or procedural scenes beside them)")
        if cfg.files and not files:
            logger.warning("rank %d: the pool's %d scene files are fewer than the ranks; this rank trains on "
                           "procedural scenes only", ctx.rank, len(pool) - cfg.num_scenes)
        self.share = procedural + files
        self.num_files = len(files)
        self.rng = np.random.default_rng([seed, ctx.rank, 0x5CE4E])
        self.current: list[int] = self._draw()
        self.built_at = 0

    @property
    def rotates(self) -> bool:
        """True when this rank's share is larger than one build and rotation is on."""
        return self.cfg.rotate_every > 0 and len(self.share) > self.cfg.scenes_per_build

    def _draw(self) -> list[int]:
        k = min(self.cfg.scenes_per_build, len(self.share))
        if k == len(self.share):
            return list(range(k))
        if not self.num_files:
            return sorted(int(i) for i in self.rng.choice(len(self.share), size=k, replace=False))
        n_proc = len(self.share) - self.num_files
        k_file = min(self.num_files, max(1, round(self.cfg.file_share * k)) if n_proc else k)
        k_file = max(k_file, k - n_proc)  # too few procedural scenes: fill with files
        proc = self.rng.choice(n_proc, size=k - k_file, replace=False) if k > k_file else []
        file = n_proc + self.rng.choice(self.num_files, size=k_file, replace=False)
        return sorted(int(i) for i in [*proc, *file])

    def specs(self) -> list[SceneSpec]:
        """The scenes of the current subset."""
        return [self.share[i] for i in self.current]

    def advance(self, iteration: int) -> bool:
        """Before ``iteration``: draw a new subset when due; True if the scenes changed."""
        if not self.rotates or iteration == 0 or iteration % self.cfg.rotate_every:
            return False
        self.current = self._draw()
        self.built_at = iteration
        return True

    def state(self) -> dict:
        """JSON-able state for checkpoints."""
        return {"rng": self.rng.bit_generator.state, "current": list(self.current),
                "built_at": self.built_at, "share": [s.to_json() for s in self.share]}

    def load_state(self, state: dict) -> None:
        """Restore :meth:`state`; the share must match this config and rank."""
        if state["share"] != [s.to_json() for s in self.share]:
            raise CheckpointError("scene schedule in the checkpoint was made for another scene pool "
                                  "or rank layout (scenes.* or the number of processes changed)")
        self.rng.bit_generator.state = state["rng"]
        self.current = [int(i) for i in state["current"]]
        self.built_at = int(state["built_at"])


def generate_scenes(specs: list[SceneSpec], size: float = 1.0, clutter: float = 1.0) -> list:
    """The scenes of ``specs``, in order: procedural ones generated (navol.scenes.procedural) at
    the generator's ``size`` and ``clutter`` knobs, scene files loaded (their hash checked)."""
    check_training_seeds([s.seed for s in specs if not s.is_file], "training scene seed")
    out = []
    for s in specs:
        if s.is_file:
            out.append(load_training_scene(s.path, s.content_hash))
        else:
            out.append(generate_scene(ProceduralConfig(style=s.style, seed=s.seed, size=size, clutter=clutter)))
    return out
