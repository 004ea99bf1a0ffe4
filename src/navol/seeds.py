"""The seed range reserved for held-out benchmark scenes.

Procedural benchmark scenes (``benchmarks/navol-procedural-v1``) are generated
from seeds ``>= RESERVED_SEED_MIN``. No training scene may use them, so the
benchmark stays held out. The guard lives here, below both ``train`` and
``bench``, so neither imports the other for it and it cannot be switched off by
an import failure: :class:`navol.train.config.SceneSetConfig` checks its whole
seed range when constructed and :func:`navol.train.scene_rotation.generate_scenes`
checks every seed again before it generates a training scene; ``navol bench
build`` refuses seeds below the range unless told otherwise. A reserved seed
raises :class:`~navol.errors.ConfigError` naming the field.
"""

from __future__ import annotations

from typing import Iterable

from navol.errors import ConfigError

__all__ = ["RESERVED_SEED_MIN", "is_reserved_seed", "check_training_seeds"]

#: Smallest scene seed reserved for benchmark (held-out) scenes.
RESERVED_SEED_MIN = 1_000_000


def is_reserved_seed(seed: int) -> bool:
    """True when ``seed`` lies in the benchmark-only range (``>= RESERVED_SEED_MIN``)."""
    return int(seed) >= RESERVED_SEED_MIN


def check_training_seeds(seeds: int | Iterable[int], field: str = "scene_seeds") -> None:
    """Raise :class:`ConfigError` naming ``field`` if any training scene seed is reserved.

    seeds: one seed or an iterable of seeds (e.g. ``range(first, first + n)``);
    ``range`` objects are checked in O(1).
    """
    if isinstance(seeds, range):
        top = max(seeds[0], seeds[-1]) if len(seeds) else None
        bad = [top] if top is not None and is_reserved_seed(top) else []
    elif isinstance(seeds, int):
        bad = [seeds] if is_reserved_seed(seeds) else []
    else:
        bad = [int(s) for s in seeds if is_reserved_seed(s)]
    if bad:
        raise ConfigError(f"{field}: scene seeds >= {RESERVED_SEED_MIN:,} are reserved for the held-out "
                          f"benchmark scenes and cannot be used for training (got {bad[:5]})")
