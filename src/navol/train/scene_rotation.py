"""The scene schedule: which training scenes each rank's envs run in, iteration by iteration.

The pool has ``num_scenes`` procedural scenes (seed ``seed + i``, style
round-robin for ``mixed``); each distributed rank owns a disjoint share. A rank
loads ``scenes_per_build`` of its scenes at a time (one compound asset for its
env); with ``rotate_every = k > 0`` it draws a new subset every k iterations.
The schedule's state (its generator and the current subset) goes into every
checkpoint, so a resumed run trains on the same scenes it would have.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from navol.errors import CheckpointError
from navol.scenes.procedural import ProceduralConfig, generate_scene
from navol.seeds import check_training_seeds
from navol.train.config import SceneSetConfig
from navol.train.distributed import DistContext, shard

logger = logging.getLogger(__name__)

__all__ = ["SceneSpec", "SceneSchedule", "scene_pool", "generate_scenes"]

_MIXED = ("home", "office", "cluttered")


@dataclass(frozen=True)
class SceneSpec:
    """One procedural training scene: generator style and seed."""

    style: str
    seed: int

    def to_json(self) -> dict:
        return {"style": self.style, "seed": self.seed}


def scene_pool(cfg: SceneSetConfig) -> list[SceneSpec]:
    """The whole training pool (every rank sees the same list)."""
    styles = _MIXED if cfg.style == "mixed" else (cfg.style,)
    return [SceneSpec(styles[i % len(styles)], cfg.seed + i) for i in range(cfg.num_scenes)]


class SceneSchedule:
    """This rank's share of the pool and the subset its env holds at each iteration."""

    def __init__(self, cfg: SceneSetConfig, ctx: DistContext, seed: int):
        self.cfg = cfg
        self.share = shard(scene_pool(cfg), ctx)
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
        return sorted(int(i) for i in self.rng.choice(len(self.share), size=k, replace=False))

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
    """Generate the procedural scenes of ``specs`` (navol.scenes.procedural), in order, at the
    generator's ``size`` and ``clutter`` knobs."""
    check_training_seeds([s.seed for s in specs], "training scene seed")
    out = []
    for s in specs:
        out.append(generate_scene(ProceduralConfig(style=s.style, seed=s.seed, size=size, clutter=clutter)))
    return out
