"""Record one policy episode in a NavEnv and write its pictures and video.

:func:`record_episode` runs a single-env :class:`~navol.sim.env.NavEnv` with a
:class:`~navol.policy.NavPolicy` (sample, rank, NavDP's rules) and keeps, per
step, the ego RGB, every sampled candidate with its critic value, the executed
index, the pose and collisions. :func:`write_episode` turns that into

* ``topdown.png``: walkable map, expert path, executed path, start, goal, collisions;
* ``camera_first.png`` / ``camera_mid.png`` / ``camera_last.png``: ego images with
  the candidates projected in and coloured by critic value (red low, green high;
  the executed one outlined);
* ``episode.mp4``: per step, the camera overlay beside the top-down map;
* ``episode.json``: the result (success, SPL, reason, lengths, collisions) and settings.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from navol.errors import InputError
from navol.geometry import base_to_world
from navol.viz.overlay import overlay_trajectories
from navol.viz.topdown import TopdownLayers, topdown_image
from navol.viz.video import VideoWriter, side_by_side

__all__ = ["EpisodeRecord", "record_episode", "write_episode", "expert_path"]

logger = logging.getLogger(__name__)


@dataclass
class EpisodeRecord:
    """One episode, T steps. poses: (T+1, 3) world (x, y, yaw) before each step and at the end;
    rgb: (T, H, W, 3) uint8; depth: (T, H, W) float32 [m]; candidates: (T, S, K, 3) base frame;
    values: (T, S); best: (T,); stopped: (T,) bool; collided: (T,) bool; start: (3,); goal: (2,) world; camera_height [m],
    camera_pitch [rad]; intrinsics; expert_path: (P, 2) world; result: the env's episode stats."""

    poses: np.ndarray
    rgb: np.ndarray
    depth: np.ndarray
    candidates: np.ndarray
    values: np.ndarray
    best: np.ndarray
    stopped: np.ndarray
    collided: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    camera_height: float
    camera_pitch: float
    intrinsics: Any
    expert_path: np.ndarray
    result: dict = field(default_factory=dict)

    @property
    def num_steps(self) -> int:
        return int(len(self.rgb))


def expert_path(wmap, goal_field, start_xy: np.ndarray, max_length: float) -> np.ndarray:
    """(P, 2) world path the expert plans from ``start_xy`` to the field's goal."""
    from navol.nav.path import raw_paths

    lines, _ = raw_paths(wmap, goal_field, np.asarray(start_xy, float).reshape(1, 2), max_length)
    return lines.points[0, :int(lines.count[0])].copy()


def record_episode(env, policy, seed: int = 0, max_steps: int = 400, num_samples: int | None = None,
                   generator=None, **plan_overrides: Any) -> EpisodeRecord:
    """Run one episode of ``env`` (num_envs must be 1) driven by ``policy.plan``.

    Stops at the episode's end (terminated or truncated) or after ``max_steps``.
    plan_overrides: NavPolicy.plan inference overrides (sampler, steps, ...).
    """
    import torch

    if env.num_envs != 1:
        raise InputError(f"record_episode: the env must have num_envs=1, got {env.num_envs}")
    obs = env.reset(seed)
    policy.reset()
    start, goal = env.start[0].copy(), env.goal[0].copy()
    geo = float(env.shortest[0])
    path = expert_path(env.wmaps[0], env.fields[0], start[:2], 3.0 * geo + 5.0) if np.isfinite(geo) else \
        np.zeros((0, 2))
    keep: dict[str, list] = {k: [] for k in ("poses", "rgb", "depth", "cand", "values", "best", "stopped", "collided")}
    gen = generator if generator is not None else torch.Generator().manual_seed(int(seed))
    result: dict = {}
    for _ in range(int(max_steps)):
        keep["poses"].append(env.robot.poses[0].copy())
        res = policy.plan(obs, num_samples=num_samples, generator=gen, **plan_overrides)
        keep["rgb"].append(obs["rgb"][0].copy())
        keep["depth"].append(obs["depth"][0].copy())
        keep["cand"].append(res.candidates[0].cpu().numpy())
        keep["values"].append(res.values[0].cpu().numpy())
        keep["best"].append(int(res.best[0]))
        keep["stopped"].append(bool(res.stopped[0]))
        obs, _, term, trunc, info = env.step(res.trajectory.cpu().numpy())
        keep["collided"].append(bool(info["collided"][0]))
        if term[0] or trunc[0]:
            ep = info["episode"]
            result = {k: (v[0].item() if hasattr(v[0], "item") else v[0]) for k, v in ep.items() if k != "final_pose"}
            keep["poses"].append(np.asarray(ep["final_pose"][0]).copy())
            break
    else:
        keep["poses"].append(env.robot.poses[0].copy())
        result = {"success": False, "reason": "max_steps", "steps": int(max_steps),
                  "path_length": float(env.path_length[0]), "geodesic_length": geo,
                  "collisions": int(env.collisions[0]), "spl": 0.0}
    result = {k: (str(v) if isinstance(v, np.str_) else v) for k, v in result.items()}
    arr = {k: np.array(v) for k, v in keep.items()}
    return EpisodeRecord(arr["poses"], arr["rgb"], arr["depth"], arr["cand"], arr["values"], arr["best"],
                         arr["stopped"], arr["collided"], start, goal, float(env.cam_height[0]),
                         float(env.cam_pitch[0]), env.intrinsics, path, result)


def _overlay(rec: EpisodeRecord, t: int, scale: int) -> np.ndarray:
    v = rec.values[t]
    label = f"t={t} best {np.nanmax(v):.2f}" if np.isfinite(v).any() else f"t={t}"
    return overlay_trajectories(rec.rgb[t], rec.candidates[t], v, rec.intrinsics, rec.camera_height,
                                rec.camera_pitch, best=int(rec.best[t]), scale=scale, label=label, depth=rec.depth[t])


def _layers(rec: EpisodeRecord, upto: int | None = None, title: str = "") -> TopdownLayers:
    n = len(rec.poses) if upto is None else upto + 1
    hits = np.flatnonzero(rec.collided[:max(0, n - 1)])
    layers = TopdownLayers(expert_path=rec.expert_path, executed=rec.poses[:n, :2], start=rec.start,
                           goal=rec.goal, collisions=rec.poses[hits + 1, :2], title=title)
    if upto is not None:
        layers.pose = rec.poses[upto]
        if upto < rec.num_steps:
            plan = rec.candidates[upto, rec.best[upto], :, :2]
            layers.plan = base_to_world(np.concatenate([np.zeros((1, 2)), plan])[None], rec.poses[upto][None])[0]
    return layers


def write_episode(rec: EpisodeRecord, wmap, out_dir: str | os.PathLike, fps: float = 1 / 0.15, scale: int = 4,
                  video: bool = True, map_px: int = 360, meta: dict | None = None) -> dict[str, Path]:
    """Write the pictures, video and JSON of ``rec`` into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if rec.num_steps == 0:
        raise InputError("write_episode: the episode has no steps")
    r = rec.result
    title = (f"{'success' if r.get('success') else 'failure'} ({r.get('reason', '')}), SPL {r.get('spl', 0):.2f}, "
             f"{r.get('steps', rec.num_steps)} steps, {int(np.sum(rec.collided))} collisions")
    from PIL import Image

    files: dict[str, Path] = {"topdown": out / "topdown.png"}
    Image.fromarray(topdown_image(wmap, _layers(rec, title=title), size_px=max(480, map_px))).save(files["topdown"])
    for name, t in (("first", 0), ("mid", rec.num_steps // 2), ("last", rec.num_steps - 1)):
        files[f"camera_{name}"] = out / f"camera_{name}.png"
        Image.fromarray(_overlay(rec, t, scale)).save(files[f"camera_{name}"])
    if video:
        files["video"] = out / "episode.mp4"
        with VideoWriter(files["video"], fps) as vw:
            for t in range(rec.num_steps):
                cam = _overlay(rec, t, scale)
                top = topdown_image(wmap, _layers(rec, t, f"step {t}"), size_px=map_px)
                vw.append(side_by_side(cam, top))
    files["summary"] = out / "episode.json"
    summary = {"result": r, "steps": rec.num_steps, "start": rec.start.tolist(), "goal": rec.goal.tolist(),
               "camera_height": rec.camera_height, "camera_pitch": rec.camera_pitch,
               "num_samples": int(rec.candidates.shape[1]), "files": {k: v.name for k, v in files.items()},
               **(meta or {})}
    files["summary"].write_text(json.dumps(summary, indent=2, default=str))
    logger.info("episode pictures written to %s", out)
    return files
