"""Held-out scenes: the scene files that benchmarks evaluate on, which training must never use.

Procedural benchmark scenes are held out by their seeds (:mod:`navol.seeds`). Scene *files*
(imported real interiors) have no seed; they are held out by hash. Every benchmark manifest
(``benchmarks/<name>/manifest.json``) records the ``content_hash`` of each of its scenes
(:meth:`navol.scenes.scene.Scene.content_hash`). :func:`check_training_scene` refuses a training
scene whose content hash is one of them, or whose *geometry* hash
(:meth:`~navol.scenes.scene.Scene.geometry_hash`: vertices, faces and levels, unchanged by
renaming, re-colouring or other metadata) equals that of a scene file a benchmark ships, so a
re-exported or re-labelled copy of a benchmark scene is refused too.

Benchmark directories are looked for where :func:`navol.bench.benchmark.find_shipped_benchmark`
looks: ``$NAVOL_BENCHMARKS``, ``./benchmarks`` and the ``benchmarks/`` of the source checkout
this package was imported from, plus any roots passed in. This module reads manifests as
JSON, so it sits below both ``train`` and ``bench``.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

from navol.errors import ConfigError

logger = logging.getLogger(__name__)

__all__ = ["HeldOutScenes", "BENCHMARKS_ENV", "benchmark_search_path", "benchmark_roots", "held_out_scenes", "check_training_scene", "check_training_hashes"]

#: Environment variable naming a directory of benchmarks (the same one ``navol bench`` reads).
BENCHMARKS_ENV = "NAVOL_BENCHMARKS"


def benchmark_search_path() -> list[Path]:
    """Where shipped benchmarks are looked for, in order (existing or not): ``$NAVOL_BENCHMARKS``,
    ``./benchmarks`` and the ``benchmarks/`` of the source checkout this package was imported from."""
    cands = []
    if os.environ.get(BENCHMARKS_ENV):
        cands.append(Path(os.environ[BENCHMARKS_ENV]))
    cands.append(Path.cwd() / "benchmarks")
    src = Path(__file__).resolve().parents[2]  # .../src when imported from a checkout
    if src.name == "src":
        cands.append(src.parent / "benchmarks")
    return cands


def benchmark_roots(extra: Iterable[str | os.PathLike] = ()) -> list[Path]:
    """Existing directories that may hold benchmark directories (``extra``, then
    :func:`benchmark_search_path`), without duplicates."""
    out: list[Path] = []
    seen: set[Path] = set()
    for c in [Path(p) for p in extra] + benchmark_search_path():
        if c.is_dir() and c.resolve() not in seen:
            seen.add(c.resolve())
            out.append(c)
    return out


@dataclass(frozen=True)
class HeldOutScenes:
    """Hashes of every benchmark scene found.

    content: content hash -> "benchmark/scene"; files: (path of a shipped scene file, its
    "benchmark/scene" label), whose geometry hashes are computed when first needed.
    """

    content: dict[str, str]
    files: tuple[tuple[Path, str], ...]

    def geometry(self) -> dict[str, str]:
        """Geometry hash -> "benchmark/scene" of every shipped scene file (loaded once per process)."""
        return _geometry_hashes(self.files)


_GEOMETRY_CACHE: dict[tuple[str, int, int], str] = {}


def _geometry_hashes(files: tuple[tuple[Path, str], ...]) -> dict[str, str]:
    from navol.scenes.scene import Scene

    out: dict[str, str] = {}
    for path, label in files:
        st = path.stat()
        key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
        if key not in _GEOMETRY_CACHE:
            _GEOMETRY_CACHE[key] = Scene.load(path).geometry_hash()
        out[_GEOMETRY_CACHE[key]] = label
    return out


def held_out_scenes(roots: Iterable[str | os.PathLike] = ()) -> HeldOutScenes:
    """Every scene of every benchmark manifest under :func:`benchmark_roots` (``roots`` first).

    A manifest that cannot be read is a :class:`ConfigError`: the guard fails closed.
    """
    content: dict[str, str] = {}
    files: list[tuple[Path, str]] = []
    for root in benchmark_roots(roots):
        for man in sorted(root.glob("*/manifest.json")):
            try:
                data = json.loads(man.read_text(encoding="utf-8"))
                entries = [(str(s["name"]), str(s["content_hash"]), s.get("path")) for s in data["scenes"]]
            except (OSError, ValueError, KeyError, TypeError) as e:
                raise ConfigError(f"{man}: benchmark manifest unreadable ({type(e).__name__}: {e}), so training "
                                  "cannot check that its scenes are not benchmark scenes; fix or remove it") from None
            for name, chash, rel in entries:
                label = f"{man.parent.name}/{name}"
                content[chash] = label
                if rel and (man.parent / rel).is_file():
                    files.append((man.parent / rel, label))
    return HeldOutScenes(content, tuple(files))


def check_training_scene(scene, source: str, field: str = "scenes.files",
                         held_out: HeldOutScenes | None = None) -> str:
    """Raise :class:`ConfigError` naming ``field`` and ``source`` if ``scene`` is a benchmark scene.

    scene: a :class:`~navol.scenes.scene.Scene` about to be used for training. Returns its
    content hash.
    """
    chash = scene.content_hash()
    check_training_hashes(chash, scene.geometry_hash(), source, field, held_out)
    return chash


def check_training_hashes(content_hash: str, geometry_hash: str, source: str, field: str = "scenes.files",
                          held_out: HeldOutScenes | None = None) -> None:
    """:func:`check_training_scene` on a scene's two hashes (for callers that cache them)."""
    held = held_out if held_out is not None else held_out_scenes()
    label = held.content.get(content_hash)
    if label is None and held.files:
        label = held.geometry().get(geometry_hash)
    if label is not None:
        raise ConfigError(f"{field}: {source} is benchmark scene {label} (same "
                          f"{'content' if content_hash in held.content else 'geometry'} hash); benchmark scenes "
                          "are held out and cannot be used for training")
