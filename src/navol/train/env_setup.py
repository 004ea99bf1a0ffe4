"""The simulator side of a training run: its NavEnv, and what the dataset and critic read from it.

The training loops take an env factory and these readers as arguments; the CLI
(and tests) make them here from a training or collection config.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any, Mapping

import numpy as np

from navol.config import to_dict
from navol.nav.safety import trajectory_safety
from navol.sim.env import NavEnv

__all__ = ["env_config", "env_factory", "render_threads", "env_image_shape", "env_state", "env_negative_safety",
           "env_manifest", "training_pool_env"]


def env_config(cfg: Any):
    """The NavEnvConfig of a training/collection config with ``num_envs`` applied."""
    return dataclasses.replace(cfg.env, num_envs=int(cfg.num_envs))


def render_threads(requested: int, environ: Mapping[str, str] | None = None, cores: int | None = None) -> int:
    """Renderer threads of this process: ``requested``, or for 0 (all cores) under torchrun
    the rank's share of the machine, ``cores // LOCAL_WORLD_SIZE`` (ranks on one machine
    would otherwise each start a thread per core)."""
    if requested > 0:
        return int(requested)
    env = os.environ if environ is None else environ
    local = int(env.get("LOCAL_WORLD_SIZE", "1") or 1)
    return 0 if local <= 1 else max(1, (cores or os.cpu_count() or 1) // local)


def env_factory(cfg: Any):
    """``make_env(scenes, num_envs)`` building a ``navol.sim.NavEnv`` over ``scenes`` (stacked);
    the renderer's threads follow :func:`render_threads`."""
    def make_env(scenes: list, num_envs: int):
        rc = cfg.env.renderer
        renderer = dataclasses.replace(rc, num_threads=render_threads(rc.num_threads))
        return NavEnv.from_scenes(scenes, dataclasses.replace(cfg.env, num_envs=int(num_envs), renderer=renderer))
    return make_env


def env_image_shape(cfg: Any) -> tuple[int, int]:
    """(H, W) of the images the config's env renders."""
    return int(cfg.env.camera.height), int(cfg.env.camera.width)


def env_state(env) -> dict:
    """World poses (N, 3) float32 of a NavEnv's robots, for the dataset."""
    return {"poses": np.asarray(env.robot.poses, dtype=np.float32)}


def env_negative_safety(env, trajs: np.ndarray) -> np.ndarray:
    """Safety (N, S) float32 of base-frame trajectories (N, S, K, 3) on each env's episode map.

    Same score and parameters as the expert's label safety (``env.expert.cfg.safety``).
    """
    return trajectory_safety(list(env.wmaps), env.robot.poses, trajs, env.expert.cfg.safety)


def env_clearance_rays(env, cfg) -> np.ndarray:
    """Clearance rays (N, R) float32 [m] of every env's robot pose on its episode map
    (:func:`navol.nav.clearance_rays.clearance_rays`; ``cfg``: a ClearanceRaysConfig)."""
    from navol.nav.clearance_rays import clearance_rays
    poses = np.asarray(env.robot.poses, np.float64)
    return np.concatenate([clearance_rays(wmap, poses[e:e + 1], cfg) for e, wmap in enumerate(env.wmaps)])


def env_cost_to_go(env, cfg) -> np.ndarray:
    """Cost-to-go probes (N, B) float32 of every env's robot pose in its expert's goal field
    (:func:`navol.nav.cost_to_go.cost_to_go_probes`; ``cfg``: a CostToGoConfig)."""
    from navol.nav.cost_to_go import cost_to_go_probes
    poses = np.asarray(env.robot.poses, np.float64)
    return np.concatenate([cost_to_go_probes(f, poses[e:e + 1], cfg) for e, f in enumerate(env.fields)])


def env_manifest(env) -> dict:
    """Camera, robot and randomisation parameters of a NavEnv, for dataset manifests."""
    k = env.intrinsics
    cam = {"width": int(k.width), "height": int(k.height), "fx": float(k.fx), "fy": float(k.fy),
           "cx": float(k.cx), "cy": float(k.cy), **to_dict(env.cfg.camera)}
    return {"camera": cam, "robot": to_dict(env.cfg.robot), "env": to_dict(env.cfg)}


def training_pool_env(num_envs: int, max_time: float, num_scenes: int = 40, scenes_per_build: int = 8) -> NavEnv:
    """A NavEnv over the first ``scenes_per_build`` scenes of the cpu-small training pool's schedule
    (procedural scene seeds 0..num_scenes-1, below the benchmark's reserved range), with the
    benchmark's robot and camera (no size or camera randomisation) and a ``max_time`` cap [s]:
    where checkpoints are validated (model selection) and calibrated without touching the benchmark."""
    from navol.seeds import check_training_seeds
    from navol.train.config import SceneSetConfig, online_preset
    from navol.train.distributed import DistContext
    from navol.train.scene_rotation import SceneSchedule, generate_scenes

    base = online_preset("cpu-small").env
    pool = SceneSetConfig(num_scenes=num_scenes, scenes_per_build=scenes_per_build, rotate_every=4)
    specs = SceneSchedule(pool, DistContext(), 0).specs()
    check_training_seeds([s.seed for s in specs], "training_pool_env scenes")
    fixed = dataclasses.replace(base.randomize, agent_size=False, camera_height=False, camera_pitch=False)
    cfg = dataclasses.replace(base, num_envs=int(num_envs), randomize=fixed,
                              termination=dataclasses.replace(base.termination, max_time=float(max_time)))
    return NavEnv.from_scenes(generate_scenes(specs), cfg)
