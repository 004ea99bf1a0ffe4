"""Building a benchmark: fixed start-goal pairs spanning easy to hard, pinned by a manifest.

For every scene (a procedural spec or a scene file): build the walkable map
for the benchmark agent (radius, height), draw start-goal pairs with
:class:`navol.nav.sampler.EpisodeSampler` so that each difficulty bin (by
keypoint count of the raw shortest path: ``easy`` / ``medium`` / ``hard``)
gets its quota, check every pair's feasibility with the expert (a valid expert
plan from the start pose, at the benchmark's agent size), record its geodesic
length L (SPL's L), Euclidean length and keypoints, and write the benchmark
directory (:func:`navol.bench.benchmark.write_benchmark`). Deterministic: the
same scenes, config and seed give byte-identical files.
"""

from __future__ import annotations

import logging
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from navol.bench.benchmark import write_benchmark
from navol.bench.episodes import EpisodeSet
from navol.bench.manifest import DIFFICULTIES, BenchmarkManifest, EpisodeInfo, SceneEntry
from navol.config import check, check_range, to_dict
from navol.errors import InputError, PlanningError, SceneError

__all__ = ["BenchmarkBuildConfig", "SceneSource", "parse_scene_arg", "difficulty_of", "build_benchmark",
           "import_benchmark", "episode_facts",
           "sample_scene_episodes"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class BenchmarkBuildConfig:
    """How a benchmark is built (agent, episode counts, difficulty bins, seed)."""

    name: str = "navol-benchmark"  # benchmark name (results and reports carry it)
    version: str = "1"  # benchmark version string
    episodes_per_scene: int = 100  # fixed pairs per scene
    seed: int = 0  # episode sampling seed (per scene: mixed with the scene name)
    agent_radius: float = 0.25  # robot radius the pairs are checked for [m]
    agent_height: float = 0.8  # robot height [m]
    camera_height: float = 0.3  # evaluation camera mount height above the floor [m] (anchors: 0.3)
    camera_pitch_deg: float = 0.0  # evaluation camera pitch [deg]
    camera_width: int = 96  # evaluation image width [px] (anchors: 640)
    camera_height_px: int = 96  # evaluation image height [px] (anchors: 360)
    hfov_deg: float = 67.78  # horizontal field of view [deg] (anchors: 67.78)
    min_geodesic: float = 2.0  # shortest accepted geodesic start-goal distance [m]
    max_geodesic: float = 30.0  # longest geodesic start-goal distance [m]
    medium_keypoints: int = 5  # keypoints (incl. both ends) from which a pair is "medium"
    hard_keypoints: int = 8  # keypoints from which a pair is "hard"
    quotas: tuple[float, float, float] = (1 / 3, 1 / 3, 1 / 3)  # share of easy / medium / hard pairs
    success_radius: float = 1.0  # success radius [m] (NavOL paper; NavDP code: 1.5)
    stop_speed: float = 0.5  # stopped below this speed [m/s]
    max_episode_seconds: float = 120.0  # episode time limit [s]
    yaw_offset_deg: float = 45.0  # start yaw = first path heading + U(-this, this) [deg]
    clearance_margin: float = 0.1  # start and goal keep agent_radius + this from obstacles [m]
    save_scene_files: bool = True  # also ship procedural scenes as .npz (usable if the generator changes)

    def __post_init__(self) -> None:
        check_range(self, "episodes_per_scene", 1, 100000)
        check_range(self, "agent_radius", 0.0, 2.0, lo_open=True)
        check_range(self, "agent_height", 0.05, 5.0)
        check_range(self, "min_geodesic", 0.0)
        check_range(self, "max_geodesic", self.min_geodesic, lo_open=True)
        check_range(self, "medium_keypoints", 3)
        check_range(self, "hard_keypoints", self.medium_keypoints + 1)
        q = self.quotas
        check(len(q) == 3 and min(q) >= 0 and abs(sum(q) - 1) < 1e-6, type(self).__name__, "quotas",
              f"must be 3 non-negative shares summing to 1, got {q}")
        check_range(self, "success_radius", 0.0, lo_open=True)
        check_range(self, "yaw_offset_deg", 0.0, 180.0)
        check_range(self, "clearance_margin", 0.0)

    def bin_counts(self) -> tuple[int, int, int]:
        """Episodes per bin (easy, medium, hard), summing to ``episodes_per_scene``."""
        n = self.episodes_per_scene
        c = [int(np.floor(n * q)) for q in self.quotas]
        for k in np.argsort([-(n * q - ci) for q, ci in zip(self.quotas, c)], kind="stable")[: n - sum(c)]:
            c[int(k)] += 1
        return c[0], c[1], c[2]

    def camera_dict(self) -> dict[str, Any]:
        """The evaluation camera as stored in the manifest."""
        return {"width": self.camera_width, "height": self.camera_height_px, "hfov_deg": self.hfov_deg,
                "mount_height": self.camera_height, "pitch_deg": self.camera_pitch_deg}


@dataclass(frozen=True)
class SceneSource:
    """A scene to build on: ``name`` plus a procedural ``spec`` or a file ``path``; ``level`` index."""

    name: str
    spec: dict[str, Any] | None = None
    path: str | None = None
    level: int = 0

    def load(self):
        """The Scene (generated from the spec or read from the file)."""
        if self.spec is not None:
            from navol.scenes.procedural import generate_from_spec

            return generate_from_spec(self.spec)
        from navol.scenes import Scene

        return Scene.load(self.path)  # type: ignore[arg-type]


def parse_scene_arg(text: str) -> SceneSource:
    """``STYLE:SEED[:SIZE]`` (procedural, e.g. ``home:1000003``) or a scene file path (``.npz``)."""
    parts = text.split(":")
    from navol.scenes.procedural import GENERATOR_VERSION, STYLES

    if parts[0] in STYLES and len(parts) in (2, 3):
        try:
            seed = int(parts[1])
            size = float(parts[2]) if len(parts) == 3 else 1.0
        except ValueError:
            raise InputError(f"scene {text!r}: expected STYLE:SEED[:SIZE] with an integer seed") from None
        spec = {"generator_version": GENERATOR_VERSION,
                "spec": {"style": parts[0], "seed": seed, "size": size}}
        return SceneSource(f"{parts[0]}-{seed}" + (f"-s{size:g}" if len(parts) == 3 else ""), spec=spec)
    p = Path(text)
    if p.suffix != ".npz":
        raise InputError(f"scene {text!r}: expected STYLE:SEED[:SIZE] (styles {STYLES}) or a .npz scene file")
    return SceneSource(p.stem, path=str(p))


def difficulty_of(keypoints: int, cfg: BenchmarkBuildConfig) -> str:
    """``easy`` below ``medium_keypoints``, ``hard`` from ``hard_keypoints``, else ``medium``."""
    if keypoints >= cfg.hard_keypoints:
        return "hard"
    return "medium" if keypoints >= cfg.medium_keypoints else "easy"


def _scene_rng(seed: int, name: str) -> np.random.Generator:
    """Per-scene generator: independent of the other scenes in the list."""
    return np.random.default_rng([int(seed), zlib.crc32(name.encode())])


def _sampler(cfg: BenchmarkBuildConfig, min_keypoints: int):
    from navol.nav.sampler import EpisodeSampler, EpisodeSamplerConfig

    return EpisodeSampler(EpisodeSamplerConfig(min_geodesic=cfg.min_geodesic, max_geodesic=cfg.max_geodesic,
                                               min_keypoints=min_keypoints,
                                               yaw_offset=float(np.radians(cfg.yaw_offset_deg))))


def _feasible(wmap, episodes: list, expert, margin: float) -> np.ndarray:
    """(M,) bool: start and goal keep ``agent_radius + margin`` clearance and the expert has a valid
    plan from the start pose (at the benchmark agent size)."""
    if not episodes:
        return np.zeros(0, bool)
    need = wmap.agent_radius + margin
    roomy = (wmap.clearance_at(np.stack([e.start[:2] for e in episodes])) >= need) & \
        (wmap.clearance_at(np.stack([e.goal for e in episodes])) >= need)
    episodes = [e for e, ok in zip(episodes, roomy) if ok]
    if not episodes:
        return roomy
    fields = [expert.field(wmap, e.goal) for e in episodes]
    lab = expert.query(np.stack([e.start for e in episodes]), np.stack([e.goal for e in episodes]), fields, wmap)
    out = roomy.copy()
    out[np.flatnonzero(roomy)] = lab.valid
    return out


def sample_scene_episodes(wmap, cfg: BenchmarkBuildConfig, rng: np.random.Generator, expert,
                          chunk: int = 8, patience: int = 4) -> list:
    """Feasible episodes filling the difficulty quotas.

    First a general sampler (any keypoint count >= 2) fills every bin that
    has room; then bins still short (hard first) get a sampler restricted to
    their minimum keypoint count. A bin that stays short after ``patience``
    fruitless rounds passes its remainder to the next easier bin (warning).
    Returns a list of :class:`navol.nav.sampler.Episode` in a seeded mixed order.
    """
    counts = dict(zip(DIFFICULTIES, cfg.bin_counts()))
    lows = {"easy": 2, "medium": cfg.medium_keypoints, "hard": cfg.hard_keypoints}
    got: dict[str, list] = {d: [] for d in DIFFICULTIES}

    def fill(min_kp: int, bins: tuple[str, ...]) -> None:
        sampler, idle = _sampler(cfg, min_kp), 0
        while any(len(got[d]) < counts[d] for d in bins) and idle < patience:
            try:
                eps = sampler.sample(wmap, rng, chunk)
            except PlanningError as e:
                logger.debug("%s: %s", wmap.name, e)
                idle += 1
                continue
            room = [e for e in eps if difficulty_of(e.num_keypoints, cfg) in bins]
            added = 0
            for e, ok in zip(room, _feasible(wmap, room, expert, cfg.clearance_margin)):
                d = difficulty_of(e.num_keypoints, cfg)
                if ok and len(got[d]) < counts[d]:
                    got[d].append(e)
                    added += 1
            idle = 0 if added else idle + 1

    fill(2, DIFFICULTIES)
    carry = 0
    for d in reversed(DIFFICULTIES):
        counts[d] += carry
        fill(lows[d], (d,))
        carry = counts[d] - len(got[d])
        if carry:
            logger.warning("%s: only %d of %d %s pairs found; %d moved to the next easier bin", wmap.name,
                           len(got[d]), counts[d], d, carry)
    if carry:
        raise PlanningError(f"{wmap.name}: could not sample {cfg.episodes_per_scene} feasible pairs "
                            f"(missing {carry}); the scene may be too small for geodesic >= {cfg.min_geodesic} m")
    out = [e for d in DIFFICULTIES for e in got[d]]
    order = rng.permutation(len(out))  # mix difficulties so parallel envs stay balanced
    return [out[i] for i in order]


def _usable_map(src: SceneSource, scene, cfg: BenchmarkBuildConfig, walk_cfg):
    """The benchmark agent's walkable map of ``src``, or a SceneError naming the scene file and why
    the scene cannot hold the benchmark's pairs (levels, no floor, too small for min_geodesic)."""
    from navol.nav.sampler import island_span
    from navol.nav.walkable import WalkableMap

    where = src.path or f"procedural scene {src.name}"
    if len(scene.levels) != 1:
        raise SceneError(where, f"has {len(scene.levels)} levels ({[lv.name for lv in scene.levels]}); a "
                                "benchmark scene has one (import it with --repair.split-levels false, or one "
                                "storey per file)")
    try:
        wmap = WalkableMap.build(scene, src.level, cfg.agent_radius, cfg.agent_height, walk_cfg)
    except SceneError as e:
        raise SceneError(where, f"no walkable map for the benchmark agent: {e.problem}") from None
    span = island_span(wmap)
    if span < cfg.min_geodesic:
        raise SceneError(where, f"too small for the benchmark's pairs: for agent radius {cfg.agent_radius} m the "
                                f"free area is {wmap.free_area():.1f} m^2 in {wmap.num_islands} islands and the "
                                f"longest geodesic on one is {span:.2f} m < min_geodesic {cfg.min_geodesic} m "
                                "(lower --min-geodesic or --agent-radius, or leave the scene out)")
    return wmap, where


def _scene_block(src: SceneSource, scene, cfg: BenchmarkBuildConfig, expert, walk_cfg):
    wmap, where = _usable_map(src, scene, cfg, walk_cfg)
    level = scene.levels[scene.level_index(src.level)]
    try:
        eps = sample_scene_episodes(wmap, cfg, _scene_rng(cfg.seed, src.name), expert)
    except PlanningError as e:
        raise SceneError(where, f"cannot supply the benchmark's pairs: {e}") from None
    z = level.floor_z
    start = np.array([[e.start[0], e.start[1], z] for e in eps])
    goal = np.array([[e.goal[0], e.goal[1], z] for e in eps])
    yaw = np.array([e.start[2] for e in eps])
    infos = [EpisodeInfo(src.name, i, int(e.num_keypoints), float(e.geodesic_length),
                         float(np.hypot(*(e.goal - e.start[:2]))), difficulty_of(int(e.num_keypoints), cfg))
             for i, e in enumerate(eps)]
    episodes = EpisodeSet(start, goal, yaw)
    entry = SceneEntry(src.name, scene.content_hash(), spec=src.spec,
                       path=f"scenes/{src.name}.npz" if (src.spec is None or cfg.save_scene_files) else None,
                       level=src.level, floor_z=float(z), episodes_hash=episodes.content_hash())
    return entry, episodes, infos


def build_benchmark(sources: Sequence[SceneSource], out_dir: str | Path, cfg: BenchmarkBuildConfig,
                    extra_seeds: dict[str, Any] | None = None) -> BenchmarkManifest:
    """Build and write a benchmark over ``sources`` into ``out_dir``; returns its manifest.

    Raises :class:`InputError` on duplicate scene names and
    :class:`~navol.errors.SceneError` naming the scene file (or procedural scene) that
    cannot supply enough feasible pairs, and why (several levels, no walkable floor,
    too small for ``min_geodesic``, the sampler's own message).
    """
    from navol import __version__
    from navol.nav.expert import Expert, ExpertConfig
    from navol.nav.walkable import WalkableMapConfig

    names = [s.name for s in sources]
    if len(set(names)) != len(names) or not names:
        raise InputError(f"build: scene names must be unique and non-empty, got {names}")
    expert_cfg, walk_cfg = ExpertConfig(), WalkableMapConfig()
    expert = Expert(expert_cfg)
    entries, episodes, infos, scenes = [], {}, [], {}
    for src in sources:
        scene = src.load()
        entry, eps, inf = _scene_block(src, scene, cfg, expert, walk_cfg)
        entries.append(entry)
        episodes[src.name], scenes[src.name] = eps, scene
        infos.extend(inf)
        kp = np.bincount([DIFFICULTIES.index(i.difficulty) for i in inf], minlength=3)
        logger.info("%s: %d pairs (easy/medium/hard %s), L median %.1f m", src.name, len(inf), kp.tolist(),
                    float(np.median([i.geodesic_length for i in inf])))
    planner = {"navol_version": __version__, "walkable": to_dict(walk_cfg), "expert": to_dict(expert_cfg),
               "sampler": to_dict(_sampler(cfg, 2).cfg), "build": to_dict(cfg)}
    seeds = {"episodes": cfg.seed, **(extra_seeds or {})}
    spec_seeds = {s.name: s.spec["spec"]["seed"] for s in sources if s.spec and "spec" in s.spec}
    if spec_seeds:
        seeds["scenes"] = spec_seeds
    manifest = BenchmarkManifest(cfg.name, cfg.version, entries, infos, cfg.agent_radius, cfg.agent_height,
                                 camera=cfg.camera_dict(), planner=planner, seeds=seeds,
                                 success_radius=cfg.success_radius, stop_speed=cfg.stop_speed,
                                 max_episode_seconds=cfg.max_episode_seconds, navol_version=__version__)
    write_benchmark(out_dir, manifest, episodes, scenes)
    return manifest


def episode_facts(wmap, episodes: EpisodeSet, source: str, corner_merge: float = 0.3,
                  max_length: float = 200.0) -> list[tuple[float, int]]:
    """(geodesic length L [m], keypoints) of each episode on ``wmap`` (exact pulled raw path).

    Raises :class:`~navol.errors.PlanningError` naming ``source`` and the row of
    an episode whose goal cannot be reached from its start at this agent size.
    """
    from navol.nav.goal_field import GoalField
    from navol.nav.path import polyline_lengths, raw_paths

    out = []
    for i in range(len(episodes)):
        field = GoalField.compute(wmap, episodes.goal[i, :2], "geodesic")
        lines, reached = raw_paths(wmap, field, episodes.start[i:i + 1, :2], max_length)
        if not (field.reachable and reached[0]):
            raise PlanningError(f"{source}: episode row {i} (start {episodes.start[i, :2].round(3).tolist()}, "
                                f"goal {episodes.goal[i, :2].round(3).tolist()}) is not reachable for agent radius "
                                f"{wmap.agent_radius} m on {wmap.name}")
        out.append((float(polyline_lengths(lines)[0]), int(lines.corners(corner_merge)[0] + 2)))
    return out


def import_benchmark(src: SceneSource, episode_file: str | Path, out_dir: str | Path, cfg: BenchmarkBuildConfig,
                     layout: str | None = None) -> BenchmarkManifest:
    """A one-scene benchmark from an existing NavOL ``(N, 7)`` or NavDP ``(N, 5)`` episode file.

    The pairs are kept as they are (file order = episode ids); L, keypoints and
    difficulty are computed on the scene for ``cfg``'s agent. Unreachable
    pairs are an error naming the file and row.
    """
    from navol import __version__
    from navol.bench.episodes import load_episodes
    from navol.nav.walkable import WalkableMap, WalkableMapConfig

    scene = src.load()
    level = scene.levels[scene.level_index(src.level)]
    eps = load_episodes(episode_file, layout, floor_z=level.floor_z)
    walk_cfg = WalkableMapConfig()
    wmap = WalkableMap.build(scene, src.level, cfg.agent_radius, cfg.agent_height, walk_cfg)
    facts = episode_facts(wmap, eps, str(episode_file))
    infos = [EpisodeInfo(src.name, i, kp, L, float(np.hypot(*(eps.goal[i, :2] - eps.start[i, :2]))),
                         difficulty_of(kp, cfg)) for i, (L, kp) in enumerate(facts)]
    entry = SceneEntry(src.name, scene.content_hash(), spec=src.spec, path=f"scenes/{src.name}.npz",
                       level=src.level, floor_z=float(level.floor_z), episodes_hash=eps.content_hash())
    manifest = BenchmarkManifest(cfg.name, cfg.version, [entry], infos, cfg.agent_radius, cfg.agent_height,
                                 camera=cfg.camera_dict(), planner={"navol_version": __version__,
                                                                    "walkable": to_dict(walk_cfg),
                                                                    "imported_from": str(episode_file)},
                                 seeds={}, success_radius=cfg.success_radius, stop_speed=cfg.stop_speed,
                                 max_episode_seconds=cfg.max_episode_seconds, navol_version=__version__)
    write_benchmark(out_dir, manifest, {src.name: eps}, {src.name: scene})
    return manifest
