"""The evaluator: run any Agent on every episode of a benchmark in parallel envs.

The benchmark's scenes are stacked into one compound asset and driven by one
:class:`navol.sim.env.NavEnv` with N envs and every randomisation off (fixed
start-goal pairs, the manifest's camera and agent size, default light and
palette); its termination rule is the manifest's (success radius, stop speed,
time limit). Episodes are handed to envs in benchmark order as envs finish. (Handing out
the longest shortest paths first does not shorten the idle tail: measured on the shipped
policy, 13.1 % idle env-steps against 8.5 % in benchmark order, 2 workers, 800 episodes;
an episode's length is decided by whether it fails, not by its L.)
The same benchmark, agent, N and seed give identical records (wall time
apart); another N runs the same episodes with the same outcomes: every env's
MPC solve, expert label and render is independent of the other envs of the
batch (measured: identical records at N = 1 and 3 for the oracle and
straight-to-goal); a policy's batched torch maths may differ in the last bits.

Each finished episode becomes an :class:`~navol.bench.records.EpisodeRecord`
scored by :func:`~navol.bench.records.score_episode` with the manifest's
geodesic L; the executed xy path is kept for failure plots.

Observations passed to agents: the env's ``rgb``, ``depth``, ``goal`` plus
``camera_height`` / ``camera_pitch`` (N,) (the robot knows its own mount).
Privileged agents (``agent.privileged``) also get ``expert_waypoints`` and
``expert_valid`` (the env's expert labels of the current state).

Cost: only privileged agents pay for expert labels. For every other agent the
env builds no goal field at all: SPL's L is the manifest's (computed once, when
the benchmark was built), the env does not track the geodesic distance per step
and plans no labels; terminations and path lengths are the same as with them
(``EvalConfig.always_label`` runs the slow reference path). One Evaluator keeps
its env (stacked scene, renderer BVH, walkable maps) across :meth:`Evaluator.run`
calls, so several agents (:meth:`Evaluator.run_many`, ``navol bench eval --agent A
--agent B``) pay for the scene builds once; each agent starts from a fresh
``reset(seed)`` and gets the records a separate evaluation would give.
Each result's ``meta`` holds the throughput (episodes/min, env-steps/s, the
seconds spent in the agent and in the env, the fraction of env-steps spent on
envs with no episode left to run while the last episodes finish) and the agent's ``settings`` where
it has them (a policy's sampler: samples, sampler, steps, rank).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from navol.bench.benchmark import Benchmark
from navol.bench.failures import FailureWindow, classify_failure
from navol.bench.records import ResultSet, score_episode
from navol.config import check, check_range, to_dict
from navol.errors import InputError
from navol.sim.agent import Agent

__all__ = ["EvalConfig", "Evaluator", "evaluate", "env_config_for"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class EvalConfig:
    """How a benchmark is evaluated."""

    num_envs: int = 32  # parallel envs N
    seed: int = 0  # env reset seed, and the sampling seed of policy and random agents
    width: int = 0  # image width override [px] (0 = the manifest camera's)
    height: int = 0  # image height override [px] (0 = the manifest camera's)
    backend: str = "embree"  # renderer backend: embree (CPU) or warp (CPU/CUDA)
    render_threads: int = 0  # renderer threads for casting and shading (0 = all cores)
    scenes: tuple[str, ...] = ()  # evaluate only these scenes (empty = all)
    episodes_per_scene: int = 0  # evaluate only the first K episodes of each scene (0 = all)
    keep_trajectories: bool = True  # store executed xy paths in the records (JSON)
    max_seconds: float = 0.0  # episode time limit override [s] (0 = the manifest's)
    always_label: bool = False  # compute expert labels and per-step geodesic distances for every agent,
                                # not only privileged ones (slow reference path; same records)

    def __post_init__(self) -> None:
        check_range(self, "num_envs", 1, 4096)
        check_range(self, "width", 0, 4096)
        check_range(self, "height", 0, 4096)
        check(self.backend in ("embree", "warp"), type(self).__name__, "backend",
              f"must be 'embree' or 'warp', got {self.backend!r}")
        check_range(self, "render_threads", 0, 256)
        check_range(self, "episodes_per_scene", 0)
        check_range(self, "max_seconds", 0.0)


def env_config_for(bench: Benchmark, cfg: EvalConfig, num_envs: int, expert_labels: bool,
                   track_geodesic: bool = True):
    """The NavEnvConfig of an evaluation: randomisation off, the manifest's camera, agent and rule."""
    from navol.config import from_dict
    from navol.nav.walkable import WalkableMapConfig
    from navol.sim.camera import CameraConfig
    from navol.sim.env import NavEnvConfig
    from navol.sim.randomization import RandomizationConfig
    from navol.sim.renderer import RendererConfig
    from navol.sim.termination import TerminationConfig

    m = bench.manifest
    cam = m.camera
    camera = CameraConfig(width=cfg.width or int(cam.get("width", 96)), height=cfg.height or int(cam.get("height", 96)),
                          hfov_deg=float(cam.get("hfov_deg", 67.78)), mount_height=float(cam.get("mount_height", 0.3)),
                          pitch_deg=float(cam.get("pitch_deg", 0.0)))
    rand = RandomizationConfig(start_goal=False, yaw_offset=False, camera_height=False, camera_pitch=False,
                               agent_size=False, agent_radius=m.agent_radius, agent_height=m.agent_height,
                               lighting=False, palette=False)
    term = TerminationConfig(arrive_distance=m.success_radius, arrive_speed=m.stop_speed,
                             max_time=cfg.max_seconds or m.max_episode_seconds)
    walk = from_dict(WalkableMapConfig, m.planner["walkable"]) if "walkable" in m.planner else WalkableMapConfig()
    renderer = RendererConfig(backend=cfg.backend, num_threads=cfg.render_threads)
    return NavEnvConfig(num_envs=num_envs, camera=camera, renderer=renderer,
                        randomize=rand, termination=term, walkable=walk, expert_labels=expert_labels,
                        track_geodesic=track_geodesic)


def _wmap(env, e: int):
    """The walkable map of env ``e``'s current episode (None for envs that keep none)."""
    maps = getattr(env, "wmaps", None)
    return None if maps is None else maps[e]


class _Slots:
    """Which benchmark episode each env runs, mirroring NavEnv's fixed-episode hand-out order."""

    def __init__(self, num_envs: int, total: int):
        self.total = total
        self.episode = np.arange(num_envs)  # episode index per env (>= total: idle)
        self.next = num_envs
        self.paths: list[list[np.ndarray]] = [[] for _ in range(num_envs)]
        self.wall = np.zeros(num_envs)
        self.window = FailureWindow(num_envs)  # each env's last headings and blocked moves
        self.wmaps: list = [None] * num_envs  # the walkable map of each env's episode

    def start(self, env: int, pose: np.ndarray, wmap) -> None:
        """Env ``env`` begins an episode at world ``pose`` (x, y, yaw) on map ``wmap``."""
        self.paths[env] = [pose[:2].copy()]
        self.window.start(env, float(pose[2]))
        self.wmaps[env] = wmap

    def step(self, env: int, pose: np.ndarray, blocked: bool) -> None:
        """Env ``env`` reached world ``pose``; ``blocked``: its move was blocked."""
        self.paths[env].append(pose[:2].copy())
        self.window.push(env, float(pose[2]), blocked)

    def failure(self, env: int, rec, agent_radius: float) -> str:
        """The failure label of the episode env ``env`` just ended with record ``rec``."""
        yaw, blocked = self.window.arrays(env)
        clearance = float(self.wmaps[env].clearance_at(self.paths[env][-1][None])[0]) if self.wmaps[env] else np.inf
        return classify_failure(rec.termination, rec.success, yaw, blocked, clearance, agent_radius)

    def active(self) -> np.ndarray:
        return self.episode < self.total

    def advance(self, env: int) -> int:
        self.episode[env] = self.next
        self.next += 1
        self.wall[env] = 0.0
        return int(self.episode[env])


class Evaluator:
    """Runs agents on a benchmark. ``Evaluator(benchmark, cfg)``; :meth:`run` one agent,
    :meth:`run_many` several over the same episodes; :meth:`close` (or ``with``) releases the
    env it keeps between runs. ``shard=(k, W)`` runs every W-th episode of the evaluation
    order from the k-th (the part of worker k of W, see :mod:`navol.bench.workers`)."""

    def __init__(self, benchmark: Benchmark, cfg: EvalConfig = EvalConfig(), shard: tuple[int, int] = (0, 1)):
        self.bench = benchmark
        self.cfg = cfg
        k, w = (int(v) for v in shard)
        if w < 1 or not 0 <= k < w:
            raise InputError(f"eval: shard {shard!r} must be (k, W) with 0 <= k < W")
        self.shard = (k, w)
        names = list(cfg.scenes) or benchmark.scene_names
        unknown = sorted(set(names) - set(benchmark.scene_names))
        if unknown:
            raise InputError(f"eval: benchmark {benchmark.name!r} has no scenes {unknown}; "
                             f"scenes: {benchmark.scene_names}")
        self.scene_names = [s for s in benchmark.scene_names if s in names]
        self.queue = self._queue()[k::w]
        self._env = None

    def __enter__(self) -> "Evaluator":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Release the kept env (its renderer threads); a later run builds a new one."""
        if self._env is not None:
            self._env.close()
            self._env = None

    def _queue(self) -> list[dict[str, Any]]:
        """Episodes in evaluation order: scene order, then episode id."""
        q = []
        infos = {(e.scene, e.episode_id): e for e in self.bench.manifest.episodes}
        for level, name in enumerate(self.scene_names):
            eps = self.bench.episodes[name]
            k = len(eps) if not self.cfg.episodes_per_scene else min(len(eps), self.cfg.episodes_per_scene)
            for i in range(k):
                q.append({"scene": name, "level": level, "info": infos[(name, i)],
                          "start": (float(eps.start[i, 0]), float(eps.start[i, 1]), float(eps.yaw[i])),
                          "goal": (float(eps.goal[i, 0]), float(eps.goal[i, 1]))})
        return q

    def _make_env(self, num_envs: int, expert_labels: bool):
        """A NavEnv over the selected scenes running the queue; without ``always_label`` it
        takes L from the manifest and tracks no geodesic distance (no goal fields)."""
        from navol.sim.env import FixedEpisode, NavEnv

        scenes = [self.bench.scene(n) for n in self.scene_names]
        for n, s in zip(self.scene_names, scenes):
            if len(s.levels) != 1:
                raise InputError(f"eval: scene {n!r} has {len(s.levels)} levels; benchmark scenes must have one")
        ref = self.cfg.always_label
        fixed = [FixedEpisode(q["level"], q["start"], q["goal"], None if ref else float(q["info"].geodesic_length))
                 for q in self.queue]
        cfg = env_config_for(self.bench, self.cfg, num_envs, expert_labels or ref, track_geodesic=ref)
        return NavEnv.from_scenes(scenes, cfg, episodes=fixed)

    def env_for(self, num_envs: int, privileged: bool):
        """The kept env (built on first use, rebuilt for another N), labels switched for the agent."""
        labels = privileged or self.cfg.always_label
        if self._env is not None and self._env.num_envs != num_envs:
            self.close()
        if self._env is None:
            self._env = self._make_env(num_envs, labels)
        self._env.set_expert_labels(labels)
        return self._env

    def _agent_obs(self, obs: dict, info: dict, privileged: bool) -> dict:
        out = dict(obs)
        out["camera_height"], out["camera_pitch"] = info["camera_height"], info["camera_pitch"]
        if privileged:
            out["expert_waypoints"] = info["expert"]["waypoints"]
            out["expert_valid"] = info["expert"]["valid"]
        return out

    def _check_env_episode(self, env, e: int, q: dict) -> None:
        if not (np.allclose(env.goal[e], q["goal"], atol=1e-9) and np.allclose(env.start[e], q["start"], atol=1e-9)):
            raise InputError(f"eval: env {e} runs episode start {env.start[e].tolist()} goal {env.goal[e].tolist()}, "
                             f"expected {q['scene']}/{q['info'].episode_id}: NavEnv's fixed-episode order changed")

    def _record(self, q: dict, ep: dict, e: int, path: list, wall: float, dt: float):
        info = q["info"]
        reason = str(ep["reason"][e])
        xy = np.asarray(path)
        speed = 0.0 if reason == "arrive" else (float(np.hypot(*(xy[-1] - xy[-2]))) / dt if len(xy) > 1 else 0.0)
        rec = score_episode(q["scene"], info.episode_id, info.difficulty, info.keypoints, q["start"][:2], q["goal"],
                            info.geodesic_length, xy, speed, reason, int(ep["collisions"][e]), int(ep["steps"][e]),
                            float(ep["elapsed"][e]), wall, self.bench.manifest.success_radius,
                            self.bench.manifest.stop_speed, self.cfg.keep_trajectories,
                            travelled_length=float(ep["path_length"][e]))
        if rec.success != bool(ep["success"][e]):
            logger.warning("%s/%d: env success %s but metric success %s (final distance %.3f m)", q["scene"],
                           info.episode_id, bool(ep["success"][e]), rec.success, rec.final_distance)
        return rec

    def run(self, agent: Agent, name: str | None = None, progress: bool = True,
            on_episode: Callable[[], None] | None = None) -> ResultSet:
        """Evaluate ``agent`` on every queued episode; returns its :class:`ResultSet`.
        ``on_episode`` is called once per finished episode (progress reporting)."""
        from tqdm import tqdm

        total = len(self.queue)
        if total == 0:
            raise InputError("eval: no episodes selected")
        n = min(self.cfg.num_envs, total)
        privileged = bool(getattr(agent, "privileged", False))
        label = name or getattr(agent, "name", type(agent).__name__)
        t_start = time.perf_counter()
        env = self.env_for(n, privileged)
        t_loop = time.perf_counter()
        bar = tqdm(total=total, disable=not progress, desc=f"eval {label}")
        records, steps, split = self._loop(env, agent, n, total, privileged, bar, on_episode)
        wall = time.perf_counter() - t_start
        records.sort(key=lambda r: (self.scene_names.index(r.scene), r.episode_id))
        meta = {"eval": to_dict(self.cfg), "num_envs": n, "episodes": total, "env_steps": steps,
                "wall_seconds": wall, "episodes_per_minute": 60.0 * total / wall, "env_steps_per_second": steps / wall,
                "setup_seconds": t_loop - t_start, "agent_seconds": split[0], "env_seconds": split[1],
                "batches": split[2], "idle_env_fraction": 1.0 - steps / max(1, split[2] * n),
                "privileged": privileged, "expert_labels": bool(env.cfg.expert_labels),
                "success_radius": self.bench.manifest.success_radius, "stop_speed": self.bench.manifest.stop_speed,
                "benchmark_version": self.bench.manifest.version}
        settings = getattr(agent, "settings", None)
        if settings is not None:
            meta["agent_settings"] = dict(settings)
        logger.info("%s: %d episodes in %.1f s (%.1f episodes/min, %.0f env-steps/s, N = %d; agent %.1f s, "
                    "env %.1f s)", label, total, wall, meta["episodes_per_minute"], meta["env_steps_per_second"], n,
                    split[0], split[1])
        return ResultSet(label, self.bench.name, records, meta)

    def run_many(self, agents: Sequence[Agent], names: Sequence[str | None] | None = None,
                 progress: bool = True, on_episode: Callable[[int], None] | None = None) -> list[ResultSet]:
        """Evaluate several agents over the same episodes, one after the other on the kept env;
        each result equals a separate :meth:`run` (``names``: labels, None = the agent's;
        ``on_episode(i)``: called per finished episode of agent i)."""
        names = list(names) if names is not None else [None] * len(agents)
        if len(names) != len(agents):
            raise InputError(f"eval: {len(names)} names for {len(agents)} agents")
        labels = [nm or getattr(a, "name", type(a).__name__) for a, nm in zip(agents, names)]
        dup = sorted({x for x in labels if labels.count(x) > 1})
        if dup:
            raise InputError(f"eval: agent labels must be unique, got {dup} more than once (give names)")
        return [self.run(a, nm, progress, None if on_episode is None else (lambda i=i: on_episode(i)))
                for i, (a, nm) in enumerate(zip(agents, labels))]

    @staticmethod
    def _act(agent: Agent, obs: dict, active: np.ndarray) -> np.ndarray:
        """The agent's trajectories; once envs idle (no episode left), an agent with ``act_envs``
        plans for the active envs only and the idle ones stand still."""
        act_envs = getattr(agent, "act_envs", None)
        if act_envs is None or active.all():
            return agent.act(obs)
        ids = np.flatnonzero(active)
        n = active.shape[0]
        rows = {k: v[ids] if isinstance(v, np.ndarray) and v.shape[:1] == (n,) else v for k, v in obs.items()}
        sub = np.asarray(act_envs(rows, ids), np.float32)
        actions = np.zeros((n, *sub.shape[1:]), np.float32)
        actions[ids] = sub
        return actions

    def _loop(self, env, agent: Agent, n: int, total: int, privileged: bool, bar,
              on_episode: Callable[[], None] | None) -> tuple[list, int, tuple]:
        dt = env.cfg.robot.control_dt
        env.render_only(None)
        obs = env.reset(self.cfg.seed)
        info = env.last_info
        slots = _Slots(n, total)
        for e in range(n):
            self._check_env_episode(env, e, self.queue[e])
            slots.start(e, info["pose"][e], _wmap(env, e))
        agent.reset(np.arange(n))
        records, steps, batches = [], 0, 0
        t_agent = t_env = 0.0
        blind = bool(getattr(agent, "blind", False))  # an agent that never looks at images gets none
        while slots.active().any():
            batches += 1
            t0 = time.perf_counter()
            active = slots.active()
            actions = self._act(agent, self._agent_obs(obs, info, privileged), active)
            env.render_only(np.zeros(0, np.int64) if blind else
                            None if active.all() else np.flatnonzero(active))  # idle envs are not rendered
            t1 = time.perf_counter()
            obs, _, term, trunc, info = env.step(actions)
            t_agent, t_env = t_agent + t1 - t0, t_env + time.perf_counter() - t1
            steps += int(active.sum())
            slots.wall[active] += (time.perf_counter() - t0) / max(1, int(active.sum()))
            done = term | trunc
            ep = info["episode"]
            for e in np.flatnonzero(active & ~done):
                slots.step(e, info["pose"][e], info["collided"][e])
            for e in np.flatnonzero(done):
                if active[e]:
                    slots.step(e, ep["final_pose"][e], info["collided"][e])
                    q = self.queue[slots.episode[e]]
                    rec = self._record(q, ep, e, slots.paths[e], float(slots.wall[e]), dt)
                    records.append(dataclasses.replace(
                        rec, failure=slots.failure(e, rec, self.bench.manifest.agent_radius)))
                    bar.update(1)
                    if on_episode is not None:
                        on_episode()
                k = slots.advance(e)
                if k < total:
                    self._check_env_episode(env, e, self.queue[k])
                slots.start(e, info["pose"][e], _wmap(env, e))
            if done.any():
                agent.reset(np.flatnonzero(done))
        bar.close()
        env.render_only(None)
        return records, steps, (t_agent, t_env, batches)


def evaluate(agent: Agent, benchmark: Benchmark, cfg: EvalConfig = EvalConfig(), name: str | None = None,
             progress: bool = False) -> ResultSet:
    """Evaluate ``agent`` on ``benchmark`` (see :class:`Evaluator`)."""
    with Evaluator(benchmark, cfg) as ev:
        return ev.run(agent, name, progress)

