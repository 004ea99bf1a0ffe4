"""A benchmark directory: manifest, episode files in both layouts, scenes.

Layout of a benchmark directory ``DIR``::

    DIR/manifest.json                                  BenchmarkManifest
    DIR/episodes/navol/<scene>/sample_<N>.npy          (N, 7) NavOL layout
    DIR/episodes/navdp/<scene>_start_goal_pairs.npy    (N, 5) NavDP layout
    DIR/scenes/<scene>.npz                             only for scenes without a spec

Scenes with a procedural spec are regenerated from it on load (the default
``scene_source="spec"``); scenes with a path are read from the file (and
procedural scenes too with ``scene_source="file"`` when their file was
shipped). Either way the scene's ``content_hash()`` must
equal the manifest's, else :class:`~navol.errors.SceneError` — a benchmark
never silently runs on a different scene. Likewise every scene's episodes must
hash to the manifest's ``episodes_hash`` (else :class:`~navol.errors.InputError`):
a start moved by a centimetre is caught on load, by ``navol bench eval`` and
``navol bench verify`` alike.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from navol.bench.episodes import EpisodeSet, load_episodes, navdp_episode_file, navol_episode_file, save_episodes
from navol.bench.manifest import BenchmarkManifest, SceneEntry
from navol.errors import InputError, SceneError
from navol.scenes.held_out import BENCHMARKS_ENV, benchmark_search_path  # one search path for both

__all__ = ["Benchmark", "write_benchmark", "load_scene_entry", "SceneRegenerator", "find_shipped_benchmark",
           "SHIPPED_BENCHMARK"]

#: The held-out benchmark shipped in the repository's ``benchmarks/`` directory.
SHIPPED_BENCHMARK = "navol-procedural-v1"

logger = logging.getLogger(__name__)

#: Turns a procedural scene spec (JSON-able dict) into a Scene.
SceneRegenerator = Callable[[Mapping[str, Any]], Any]


def _default_regenerator() -> SceneRegenerator:
    """The procedural generator's ``spec -> Scene`` function (imported lazily)."""
    try:
        from navol.scenes.procedural import generate_from_spec  # type: ignore[attr-defined]
    except ImportError as e:  # pragma: no cover - depends on the scenes part being present
        raise InputError(f"cannot regenerate procedural scenes: navol.scenes.procedural is unavailable ({e})") \
            from None
    return generate_from_spec


def load_scene_entry(entry: SceneEntry, root: str | os.PathLike,
                     regenerate: SceneRegenerator | None = None, verify: bool = True, scene_source: str = "spec"):
    """The Scene of a manifest entry, its content hash checked against the manifest.

    entry: the :class:`SceneEntry`; root: benchmark directory (base of
    relative paths); regenerate: ``spec -> Scene`` for procedural scenes
    (default: the procedural generator); scene_source: ``"spec"`` regenerates
    entries that have a spec, ``"file"`` reads entries that have a path.
    Raises :class:`SceneError` naming the scene when the hash differs.
    """
    from navol.scenes import Scene

    if scene_source not in ("spec", "file"):
        raise InputError(f"scene_source must be 'spec' or 'file', got {scene_source!r}")
    if entry.spec is not None and (scene_source == "spec" or entry.path is None):
        scene = (regenerate or _default_regenerator())(entry.spec)
        source = f"scene {entry.name!r} (regenerated from spec {entry.spec})"
    else:
        p = Path(entry.path)  # type: ignore[arg-type]
        p = p if p.is_absolute() else Path(root) / p
        scene = Scene.load(p)
        source = f"scene {entry.name!r} ({p})"
    if verify:
        got = scene.content_hash()
        if got != entry.content_hash:
            hint = (" (the benchmark ships the scene file: --scene-source file evaluates on it)"
                    if entry.spec is not None and entry.path is not None and scene_source == "spec" else "")
            raise SceneError(source, f"content hash {got[:16]}... does not match the manifest's "
                             f"{entry.content_hash[:16]}...: the scene differs from the one the benchmark "
                             f"was built on (changed generator version or file); rebuild the benchmark{hint}")
    return scene


def find_shipped_benchmark(name: str = SHIPPED_BENCHMARK, explicit: str | os.PathLike | None = None) -> Path:
    """The directory of a shipped benchmark, looked up explicitly (no guessing from install paths).

    In order: ``explicit`` (a benchmark directory, e.g. a ``--benchmark`` flag);
    ``$NAVOL_BENCHMARKS/<name>``; ``./benchmarks/<name>`` in the current
    directory; ``benchmarks/<name>`` of the source checkout this package was
    imported from (an editable install). The first that holds a
    ``manifest.json`` wins; none is an :class:`InputError` listing where it looked.
    """
    if explicit is not None:
        p = Path(explicit)
        if not (p / "manifest.json").is_file():
            raise InputError(f"{p}: not a benchmark directory (no manifest.json)")
        return p
    tried = [root / name for root in benchmark_search_path()]
    for p in tried:
        if (p / "manifest.json").is_file():
            return p
    raise InputError(f"benchmark {name!r} not found in {[str(t) for t in tried]}: pass its directory (--benchmark "
                     f"DIR), set ${BENCHMARKS_ENV}, or run from the repository root")


class Benchmark:
    """A loaded benchmark: its manifest and episodes, scenes loaded on demand.

    root: the directory; manifest: :class:`BenchmarkManifest`; episodes:
    scene name -> :class:`EpisodeSet` (from the NavOL layout files, checked
    against the NavDP ones and the manifest's episode list).
    """

    def __init__(self, root: str | os.PathLike, regenerate: SceneRegenerator | None = None,
                 verify: bool = True, scene_source: str = "spec"):
        self.root = Path(root)
        self.manifest = BenchmarkManifest.load(self.root)
        self._regenerate = regenerate
        self._verify = verify
        self._source = scene_source
        self._scenes: dict[str, Any] = {}
        #: scenes whose manifest entry has no episode hash (old manifests): loaded, but verify_all fails
        self.unhashed: list[str] = []
        self.episodes: dict[str, EpisodeSet] = {s.name: self._load_episodes(s) for s in self.manifest.scenes}
        if self.unhashed:
            logger.warning("%s: the manifest has no episode hash for scenes %s (written before episodes were "
                           "hashed): their episode files are not checked; rebuild the benchmark",
                           self.root, self.unhashed)

    def _load_episodes(self, entry: SceneEntry) -> EpisodeSet:
        infos = self.manifest.episodes_of(entry.name)
        ids = [e.episode_id for e in infos]
        n = len(infos)
        if ids != list(range(n)):
            raise InputError(f"{self.root}: manifest episode ids of scene {entry.name!r} are not 0..{n - 1}")
        navol_path = navol_episode_file(self.root / "episodes" / "navol", entry.name, n)
        eps = load_episodes(navol_path, "navol")
        if len(eps) != n:
            raise InputError(f"{navol_path}: holds {len(eps)} episodes, manifest lists {n}")
        navdp_path = navdp_episode_file(self.root / "episodes" / "navdp", entry.name)
        if navdp_path.exists():
            dp = load_episodes(navdp_path, "navdp")
            if not np.array_equal(dp.to_array("navdp"), eps.to_array("navdp")):
                raise InputError(f"{navdp_path}: NavDP episodes differ from {navol_path}")
        if not entry.episodes_hash:
            self.unhashed.append(entry.name)
        elif eps.content_hash() != entry.episodes_hash:
            raise InputError(f"{navol_path}: episodes of scene {entry.name!r} hash to {eps.content_hash()[:16]}..., "
                             f"the manifest's episodes_hash is {entry.episodes_hash[:16]}...: the episode file "
                             "was changed after the benchmark was built; restore it or rebuild the benchmark")
        return eps

    @property
    def name(self) -> str:
        """The benchmark's name."""
        return self.manifest.name

    @property
    def scene_names(self) -> list[str]:
        """Scene names in manifest order."""
        return [s.name for s in self.manifest.scenes]

    def scene(self, name: str):
        """The verified Scene ``name`` (regenerated or loaded once, then cached)."""
        if name not in self._scenes:
            self._scenes[name] = load_scene_entry(self.manifest.scene(name), self.root, self._regenerate,
                                                  self._verify, self._source)
        return self._scenes[name]

    def verify_all(self) -> dict[str, int]:
        """Check every scene against its manifest hash: the scene evaluation would use (regenerated
        from its spec or read from its file, per ``scene_source``) and, besides, every shipped scene
        file that exists. Raises :class:`SceneError` on the first mismatch or unreadable file.

        The episodes were checked against their hashes on load; a manifest that
        lacks an episode hash fails here (:class:`InputError`): unverifiable is
        not verified. Returns the counts checked: ``{"regenerated": n, "files": m}``.
        """
        if self.unhashed:
            raise InputError(f"{self.root}: the manifest has no episodes_hash for scenes {self.unhashed}, so "
                             "their episodes cannot be verified; rebuild the benchmark with navol bench build")
        counts = {"regenerated": 0, "files": 0}
        for entry in self.manifest.scenes:
            self.scene(entry.name)
            from_spec = entry.spec is not None and (self._source == "spec" or entry.path is None)
            counts["regenerated" if from_spec else "files"] += 1
            if from_spec and entry.path is not None:
                p = Path(entry.path) if Path(entry.path).is_absolute() else self.root / entry.path
                if p.exists():  # a shipped file beside the spec is checked too
                    load_scene_entry(entry, self.root, self._regenerate, True, "file")
                    counts["files"] += 1
        return counts

    def __len__(self) -> int:
        return sum(len(e) for e in self.episodes.values())


def write_benchmark(root: str | os.PathLike, manifest: BenchmarkManifest, episodes: Mapping[str, EpisodeSet],
                    scenes: Mapping[str, Any] | None = None) -> Path:
    """Write a benchmark directory (see the module docstring); returns ``root``.

    episodes: scene name -> :class:`EpisodeSet` whose length matches the
    manifest; scenes: scene name -> Scene, saved to ``scenes/<name>.npz`` for
    entries that have a ``path`` (procedural ones are regenerated instead).
    Entries without an ``episodes_hash`` get it filled in (``manifest`` is
    updated in place); one that does not match its episodes is an error.
    """
    import dataclasses

    root = Path(root)
    for k, entry in enumerate(list(manifest.scenes)):
        eps = episodes.get(entry.name)
        n = len(manifest.episodes_of(entry.name))
        if eps is None or len(eps) != n:
            raise InputError(f"write_benchmark: scene {entry.name!r} needs {n} episodes, got "
                             f"{None if eps is None else len(eps)}")
        if not entry.episodes_hash:
            entry = manifest.scenes[k] = dataclasses.replace(entry, episodes_hash=eps.content_hash())
        elif entry.episodes_hash != eps.content_hash():
            raise InputError(f"write_benchmark: scene {entry.name!r}: the manifest's episodes_hash does not match "
                             "the episodes written")
        save_episodes(navol_episode_file(root / "episodes" / "navol", entry.name, n), eps, "navol")
        save_episodes(navdp_episode_file(root / "episodes" / "navdp", entry.name), eps, "navdp")
        if entry.path is not None and scenes is not None and entry.name in scenes:
            p = Path(entry.path)  # type: ignore[arg-type]
            scenes[entry.name].save(p if p.is_absolute() else root / p)
    manifest.save(root)
    logger.info("wrote benchmark %r (%d scenes, %d episodes) to %s", manifest.name, len(manifest.scenes),
                len(manifest.episodes), root)
    return root
