"""Expert data collection for offline pretraining (``navol data collect``).

The expert drives N envs through the training scene pool with the same
per-episode randomisation the online loop uses; every env-step becomes one
sample: the observation (RGB, z-depth, point goal), the expert's label for that
state (waypoints, validity, safety), and ``num_negatives`` perturbed
trajectories with their safety computed on the episode's walkable map (critic
negatives, NavDP-style). Samples go to ``.npz`` shards; ``manifest.json``
records the scenes (seed, style, content hash), camera and robot parameters,
the collection config and the counts.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from navol.config import to_dict
from navol.train.config import CollectConfig
from navol.train.dataset import FieldSpec, ShardWriter
from navol.train.distributed import DistContext
from navol.train.env_setup import env_clearance_rays, env_cost_to_go, env_negative_safety, env_state
from navol.train.execution_noise import ExecutionNoise
from navol.train.negatives import perturb_trajectories
from navol.train.rollout import labels_from_info
from navol.train.scene_rotation import SceneSchedule, SceneSpec

logger = logging.getLogger(__name__)

__all__ = ["collect_fields", "collect_dataset"]


def collect_fields(height: int, width: int, horizon: int, num_negatives: int, num_rays: int = 0,
                   num_bearings: int = 0, depth_dtype: str = "float32") -> dict[str, FieldSpec]:
    """The per-sample fields of a collected dataset.

    rgb (H, W, 3) uint8; depth (H, W) z-depth [m], 0 = invalid, ``depth_dtype`` (float32 or float16); goal (2,)
    float32 point goal, base frame [m]; expert (K, 3) float32 cumulative (x, y, yaw),
    base frame; valid () bool; safety () float32; neg_trajs (S, K, 3) float32 and
    neg_safety (S,) float32 critic negatives; pose (3,) float32 world (x, y, yaw);
    env () int32; episode () int64 (global episode id); step () int32 (step in episode);
    exec_offset () float32 heading offset of the executed trajectory [rad] (DART noise, 0 = clean);
    rays (R,) float32 clearance rays [m] (``CollectConfig.rays``, when it has rays); ctg (B,) float32
    cost-to-go probes in [-1, 1] (``CollectConfig.ctg``, when it has bearings).
    """
    f = {"rgb": FieldSpec((height, width, 3), "uint8"), "depth": FieldSpec((height, width), depth_dtype),
         "goal": FieldSpec((2,), "float32"), "expert": FieldSpec((horizon, 3), "float32"),
         "valid": FieldSpec((), "bool"), "safety": FieldSpec((), "float32"),
         "pose": FieldSpec((3,), "float32"), "env": FieldSpec((), "int32"),
         "episode": FieldSpec((), "int64"), "step": FieldSpec((), "int32"),
         "exec_offset": FieldSpec((), "float32")}
    if num_negatives:
        f["neg_trajs"] = FieldSpec((num_negatives, horizon, 3), "float32")
        f["neg_safety"] = FieldSpec((num_negatives,), "float32")
    if num_rays:
        f["rays"] = FieldSpec((num_rays,), "float32")
    if num_bearings:
        f["ctg"] = FieldSpec((num_bearings,), "float32")
    return f


class _EpisodeIds:
    """Global episode ids and per-episode step counters for N envs."""

    def __init__(self, n: int):
        self.ids = np.arange(n, dtype=np.int64)
        self.step = np.zeros(n, dtype=np.int32)
        self.next = n

    def advance(self, done: np.ndarray) -> None:
        self.step += 1
        k = int(done.sum())
        if k:
            self.ids[done] = np.arange(self.next, self.next + k)
            self.step[done] = 0
            self.next += k


def collect_dataset(cfg: CollectConfig, make_env: Callable[[list, int], Any], out: str | Path,
                    env_info: Callable[[Any], dict], make_scenes: Callable[[list[SceneSpec]], list],
                    progress: bool = True) -> Path:
    """Drive the expert for ``cfg.num_steps`` steps and write the dataset to ``out``.

    make_env(scenes, num_envs) -> env; env_info(env) -> JSON-able camera/robot
    parameters for the manifest; make_scenes(specs) -> scenes. Returns the
    manifest path.
    """
    schedule = SceneSchedule(cfg.scenes, DistContext(), cfg.seed)
    used: dict[str, Any] = {}

    def build(segment: int):
        specs = schedule.specs()
        scenes = make_scenes(specs)
        for sp, sc in zip(specs, scenes):
            used.setdefault(sp.label, (sp, sc.content_hash()))
        env = make_env(scenes, cfg.num_envs)
        out_reset = env.reset(seed=int(np.random.SeedSequence([cfg.seed, segment]).generate_state(1)[0]))
        obs, info = out_reset if isinstance(out_reset, tuple) else (out_reset, env.last_info)
        return env, obs, labels_from_info(info)

    env, obs, lab = build(0)
    h, w = np.asarray(obs["depth"]).shape[1:3]
    k = lab.waypoints.shape[1]
    writer = ShardWriter(out, collect_fields(h, w, k, cfg.num_negatives, cfg.rays.num_rays,
                                              cfg.ctg.num_bearings, cfg.depth_dtype), cfg.shard_size)
    rng = np.random.default_rng([cfg.seed, 0xDA7A])
    epi = _EpisodeIds(cfg.num_envs)
    noise = ExecutionNoise(cfg.noise, cfg.num_envs, np.random.default_rng([cfg.seed, 0xDA27]))
    noise.reset(np.ones(cfg.num_envs, bool))
    stats = {"episodes": 0, "successes": 0.0, "invalid": 0}
    steps = range(cfg.num_steps)
    if progress:
        from tqdm import tqdm
        steps = tqdm(steps, desc="collect", unit="step")
    t0 = time.perf_counter()
    for t in steps:
        seg = t // cfg.segment_steps
        if t and t % cfg.segment_steps == 0 and schedule.advance(seg):  # same rotation as online iterations
            if hasattr(env, "close"):
                env.close()
            env, obs, lab = build(seg)
            epi.advance(np.ones(cfg.num_envs, bool))
            epi.step[:] = 0
        wp, valid = lab.waypoints.numpy(), lab.valid.numpy()
        sample = {"rgb": np.asarray(obs["rgb"]), "depth": np.asarray(obs["depth"]), "goal": np.asarray(obs["goal"]),
                  "expert": wp, "valid": valid, "safety": lab.safety.numpy(), "pose": env_state(env)["poses"],
                  "env": np.arange(cfg.num_envs), "episode": epi.ids.copy(), "step": epi.step.copy()}
        if cfg.rays.num_rays:
            sample["rays"] = env_clearance_rays(env, cfg.rays)
        if cfg.ctg.num_bearings:
            sample["ctg"] = env_cost_to_go(env, cfg.ctg)
        if cfg.num_negatives:
            neg = perturb_trajectories(wp, cfg.num_negatives, cfg.perturb_scale, rng)
            sample["neg_trajs"], sample["neg_safety"] = neg, env_negative_safety(env, neg)
        executed = np.where(valid[:, None, None], noise.apply(wp), 0.0).astype(np.float32)  # no label: stay
        sample["exec_offset"] = noise.theta.astype(np.float32)
        writer.add(sample)
        obs, _r, term, trunc, info = env.step(executed)
        done = np.asarray(term, bool) | np.asarray(trunc, bool)
        stats["episodes"] += int(done.sum())
        stats["successes"] += float(np.asarray(info["episode"]["success"], np.float64)[done].sum())
        stats["invalid"] += int((~valid).sum())
        epi.advance(done)
        noise.reset(done)
        lab = labels_from_info(info)
    dt = time.perf_counter() - t0
    manifest = {"config": to_dict(cfg), "scenes": [{**sp.to_json(), "hash": h} for sp, h in used.values()],
                **env_info(env),
                "counts": {"episodes_finished": stats["episodes"], "env_steps": cfg.num_steps * cfg.num_envs,
                           "invalid_labels": stats["invalid"],
                           "expert_success_rate": stats["successes"] / max(stats["episodes"], 1)},
                "seconds": dt}
    if hasattr(env, "close"):
        env.close()
    path = writer.close(manifest)
    logger.info("collected %d samples in %.1f s (%.0f samples/s), %d finished episodes, expert SR %.3f",
                writer.count, dt, writer.count / max(dt, 1e-9), stats["episodes"],
                manifest["counts"]["expert_success_rate"])
    return path
