"""``NavEnv``: N point-goal navigation envs over the levels of one (compound) scene.

Batched, gymnasium ``VectorEnv``-style (docs/sim.md):

* ``reset(seed) -> obs`` starts every env (``last_info`` holds the info);
* ``step(actions) -> obs, reward, terminated, truncated, info`` with actions either
  trajectories (N, K, 3) in each base frame (tracked by the batched MPC) or
  commands (N, 2) (v [m/s], w [rad/s]);
* finished envs are reset in the same call (``reset_idx``): the returned obs of
  such an env is the first of its new episode, and ``info["episode"]`` holds the
  statistics of the episode that just ended (valid where terminated | truncated).

Observations: ``rgb`` (N, H, W, 3) uint8, ``depth`` (N, H, W) float32 z-depth [m]
(0 = invalid), ``goal`` (N, 2) float32 point goal (x, y) [m] in the base frame,
optionally ``image_goal`` (N, H, W, 3) uint8 rendered at the goal and
``pixel_goal`` (N, 2) float32 (u, v) [px] of the goal's floor point (clipped to
the image; ``info["pixel_goal_visible"]`` says whether it is in view).

``info``: ``expert`` {waypoints (N, 24, 3) float32 base frame, valid (N,), safety
(N,)} — labels for the state of the returned obs (only with ``expert_labels`` on: an
agent that does not use them need not pay for them); ``geodesic_distance`` (N,) [m]
(NaN with ``track_geodesic`` off);
``distance_to_goal`` (N,) planar [m]; ``path_length`` (N,) travelled this
episode [m]; ``collisions`` (N,) int; ``collided`` (N,) bool this step;
``elapsed`` (N,) [s]; ``steps`` (N,); ``reason`` (N,) str ('' / arrive / stuck /
timeout, of this step); ``success`` (N,) bool; ``episode`` {success, spl,
geodesic_length (L), path_length (P), collisions, steps, elapsed, reason};
``pose`` (N, 3) world; ``goal_world`` (N, 2); ``level`` (N,); ``velocity`` (N, 2)
(v, w); ``wheel_speeds`` (N, 2) (left, right) [rad/s]; the episode's
randomised ``camera_height``, ``camera_pitch``, ``agent_radius``, ``agent_height``.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from navol.config import check, check_range
from navol.errors import InputError
from navol.geometry import world_to_base, wrap_angle
from navol.nav.expert import Expert, ExpertConfig
from navol.nav.goal_field import GoalField
from navol.nav.sampler import EpisodeSampler, EpisodeSamplerConfig
from navol.nav.walkable import WalkableMap, WalkableMapConfig
from navol.sim.camera import CameraConfig, mount_poses
from navol.sim.controller import MPCConfig, MPCTracker
from navol.sim.randomization import RandomizationConfig, sample_params
from navol.sim.renderer import Renderer, RendererConfig
from navol.sim.robot import DiffDriveRobot, MapCollider, RobotConfig, wheel_speeds
from navol.sim.shading import Lighting
from navol.sim.termination import (RewardConfig, TerminationConfig, arrived, reward, spl, stuck,
                                   timed_out)

__all__ = ["NavEnvConfig", "NavEnv", "FixedEpisode"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class NavEnvConfig:
    """Everything a NavEnv is made of; CPU-small defaults (64 x 64 images, 4 envs)."""

    num_envs: int = 4  # number of parallel envs N
    levels: tuple[int, ...] = ()  # scene levels the envs use, assigned round-robin (empty = all)
    camera: CameraConfig = CameraConfig(width=64, height=64)
    renderer: RendererConfig = RendererConfig()
    robot: RobotConfig = RobotConfig()
    mpc: MPCConfig = MPCConfig()
    expert: ExpertConfig = field(default_factory=ExpertConfig)
    sampler: EpisodeSamplerConfig = EpisodeSamplerConfig()
    walkable: WalkableMapConfig = WalkableMapConfig()
    randomize: RandomizationConfig = RandomizationConfig()
    termination: TerminationConfig = TerminationConfig()
    reward: RewardConfig = RewardConfig()
    expert_labels: bool = True  # compute the expert's labels for every returned observation (info['expert']);
                                # off: the expert's goal fields are only built when something asks for them
    track_geodesic: bool = True  # look the geodesic distance to the goal up every step (info['geodesic_distance'], the
                                 # reward's progress term); off: NaN and no progress reward, and fixed episodes that
                                 # carry their geodesic length need no goal field at all (fast evaluation)
    render: bool = True  # render rgb/depth (off: obs has only the goals; for expert-only evaluations)
    image_goal: bool = False  # add obs['image_goal']: the view rendered at the goal
    pixel_goal: bool = False  # add obs['pixel_goal']: the goal's floor point projected into the image
    stack_spacing: float = 10.0  # least floor-to-floor spacing [m] when several scenes are stacked (from_scenes);
                                 # grows to fit taller scenes (navol.scenes.compound.fit_spacing)

    def __post_init__(self) -> None:
        check_range(self, "num_envs", 1, 100000)
        check(all(int(lv) >= 0 for lv in self.levels), "NavEnvConfig", "levels", "must be >= 0")
        check_range(self, "stack_spacing", 0.0, lo_open=True)

    @classmethod
    def preset(cls, name: str) -> "NavEnvConfig":
        """``cpu-small`` (the default: 4 envs, 64 x 64) or ``paper`` (256 envs, the anchors'
        640 x 360 camera; meant for the warp/CUDA renderer: ``--renderer.backend warp``)."""
        if name == "cpu-small":
            return cls()
        if name == "paper":
            return cls(num_envs=256, camera=CameraConfig.preset("anchor"))
        raise InputError(f"unknown NavEnv preset {name!r}; choose 'cpu-small' or 'paper'")


@dataclass(frozen=True)
class FixedEpisode:
    """A given episode (used when ``randomize.start_goal`` is off): level index, start
    (x, y, yaw) world [m, rad], goal (x, y) world [m] and optionally the shortest-path
    length L [m] (e.g. a benchmark's; None: the env measures it on the geodesic field)."""

    level: int
    start: tuple[float, float, float]
    goal: tuple[float, float]
    geodesic_length: float | None = None


class NavEnv:
    """Batched navigation envs; see the module doc. Parts may be passed in (renderer, expert)."""

    def __init__(self, scene, cfg: NavEnvConfig | None = None, renderer: Renderer | None = None,
                 expert: Expert | None = None, episodes: Sequence[FixedEpisode] | None = None):
        self.cfg = cfg = cfg or NavEnvConfig()
        self.scene = scene
        self.num_envs = n = cfg.num_envs
        levels = list(cfg.levels) or list(range(len(scene.levels)))
        for lv in levels:
            scene.level_index(int(lv))
        self.intrinsics = cfg.camera.intrinsics
        self.renderer = renderer or Renderer(scene, cfg.renderer)
        self.expert = expert or Expert(cfg.expert)
        r = cfg.randomize
        # start yaws are set by the env (along the expert's own path, see _orient_starts)
        self.sampler = EpisodeSampler(dataclasses.replace(cfg.sampler, yaw_offset=0.0), cfg.expert.goal_field)
        self._fixed = list(episodes or [])
        if not r.start_goal and not self._fixed:
            raise InputError("NavEnv: randomize.start_goal is off, so fixed episodes must be given")
        self._next_fixed = 0
        self.level = np.array([levels[i % len(levels)] for i in range(n)], np.int64)
        self.floor_z = np.array([scene.levels[lv].floor_z for lv in self.level])
        self._base_maps = {int(lv): WalkableMap.build(scene, int(lv), r.agent_radius, r.agent_height, cfg.walkable)
                           for lv in sorted(set(self.level.tolist()))}
        self._maps: dict[tuple, WalkableMap] = {}
        self.robot = DiffDriveRobot(n, cfg.robot, MapCollider([None] * n))
        self.tracker = MPCTracker(n, cfg.mpc)
        self._ready = False
        self._render_ids: np.ndarray | None = None  # envs rendered (None: all), see render_only
        self.last_info: dict = {}
        self.last_obs: dict = {}
        self._alloc()

    @classmethod
    def from_scenes(cls, scenes: Sequence, cfg: NavEnvConfig | None = None, **kw) -> "NavEnv":
        """Envs over several scenes stacked into one compound asset (one level per scene)."""
        from navol.scenes.compound import stack_scenes

        cfg = cfg or NavEnvConfig()
        scenes = list(scenes)
        scene = scenes[0] if len(scenes) == 1 else stack_scenes(scenes, cfg.stack_spacing)
        return cls(scene, cfg, **kw)

    def _alloc(self) -> None:
        n, w = self.num_envs, self.cfg.termination.stuck_steps
        self.goal = np.zeros((n, 2))
        self.start = np.zeros((n, 3))
        self.contact_start = np.zeros(n, bool)  # the episode starts against an obstacle, facing it (sampler)
        self.wmaps: list = [None] * n
        self._fields: list = [None] * n  # expert goal fields (built lazily when labels are off)
        self._geo: list = [None] * n  # geodesic goal fields (None when not needed)
        self._geo_bank = None  # GridBank of the geodesic fields (vectorised per-step lookups)
        self._geo_batch = None  # GridBatch view of it; None after any reset
        self.shortest = np.zeros(n)
        self.geodesic = np.zeros(n)
        self.path_length = np.zeros(n)
        self.collisions = np.zeros(n, np.int64)
        self.steps = np.zeros(n, np.int64)
        self.history = np.zeros((n, w + 1, 2))
        self.cam_height = np.zeros(n)
        self.cam_pitch = np.zeros(n)
        self.agent_radius = np.zeros(n)
        self.agent_height = np.zeros(n)
        self.light = Lighting.default(n)
        self.tint = np.ones((n, len(self.scene.materials), 3), np.float32)
        self.image_goal = np.zeros((n, self.intrinsics.height, self.intrinsics.width, 3), np.uint8)

    # ------------------------------------------------------------------ resets
    def reset(self, seed: int | None = None) -> dict:
        """Start new episodes in every env; returns obs (info in ``last_info``)."""
        self._rng = np.random.default_rng(seed)
        self._shake_rng = np.random.default_rng([0 if seed is None else int(seed), 1])
        self._next_fixed = 0
        self._ready = True
        self.reset_idx(np.arange(self.num_envs))
        return self._observe(np.zeros(self.num_envs, bool), np.full(self.num_envs, "", dtype="<U7"),
                             self._empty_episode())

    def _map_for(self, level: int, radius: float, height: float) -> WalkableMap:
        key = (level, round(float(radius), 3), round(float(height), 2))
        m = self._maps.get(key)
        if m is None:
            if len(self._maps) > 512:
                self._maps.clear()
            m = self._maps[key] = self._base_maps[level].with_agent(float(radius), float(height))
        return m

    def reset_idx(self, env_ids: np.ndarray) -> None:
        """Start new episodes in envs ``env_ids`` (M,): randomise, sample start-goal pairs,
        plan the goal fields, place the robots. Observations follow on the next step/observe."""
        if not self._ready:
            raise InputError("NavEnv.reset_idx() called before reset(seed)")
        ids = np.asarray(env_ids, np.int64).reshape(-1)
        if ids.size == 0:
            return
        cfg = self.cfg
        p = sample_params(cfg.randomize, self._rng, ids.size, len(self.scene.materials),
                          cfg.camera.mount_height, cfg.camera.pitch_deg)
        self.cam_height[ids], self.cam_pitch[ids] = p.camera_height, p.camera_pitch
        self.agent_radius[ids], self.agent_height[ids] = p.agent_radius, p.agent_height
        self.light.direction[ids] = p.lighting.direction
        self.light.intensity[ids] = p.lighting.intensity
        self.light.ambient[ids] = p.lighting.ambient
        self.tint[ids] = p.tint
        for k, e in enumerate(ids):
            self._new_episode(int(e), float(p.agent_radius[k]), float(p.agent_height[k]))
        if cfg.randomize.start_goal:
            self._orient_starts(ids[~self.contact_start[ids]])  # contact starts keep facing the obstacle
        self.robot.reset(ids, self.start[ids])
        self.tracker.reset(ids)
        self.path_length[ids] = 0.0
        self.collisions[ids] = 0
        self.steps[ids] = 0
        self.history[ids] = self.start[ids, None, :2]
        if cfg.image_goal and cfg.render:
            self._render_image_goals(ids)

    def _sample_episode(self, wmap: WalkableMap, tries: int = 3):
        """One start-goal pair on ``wmap``; a numerical failure inside the sampler (e.g. a
        fast-marching error on a degenerate goal) is logged and retried with new draws."""
        for k in range(tries):
            try:
                return self.sampler.sample(wmap, self._rng, 1)[0]
            except (ValueError, FloatingPointError) as err:
                if k == tries - 1:
                    raise
                logger.warning("%s: episode sampler failed (%s: %s); retrying", wmap.name,
                               type(err).__name__, err)

    def _orient_starts(self, ids: np.ndarray) -> None:
        """Start yaw = heading of the expert's own path at the start (towards its waypoint
        ~0.5 m ahead) + U(-yaw_offset, +yaw_offset). The sampler's yaw follows the pure
        geodesic path, which for the clearance cost may leave the other way round an
        obstacle: the base would first turn ~180 deg in place, longer than the stuck window."""
        if ids.size == 0:
            return
        wp = self.expert.query(self.start[ids], self.goal[ids], self._expert_fields(ids),
                               [self.wmaps[e] for e in ids])
        k = min(1, wp.waypoints.shape[1] - 1)
        head = self.start[ids, 2] + np.arctan2(wp.waypoints[:, k, 1], wp.waypoints[:, k, 0])
        off = self.cfg.randomize.yaw_offset_rad
        jitter = self._rng.uniform(-off, off, ids.size) if off > 0 else np.zeros(ids.size)
        self.start[ids, 2] = np.where(wp.valid, wrap_angle(head + jitter), self.start[ids, 2])

    def _new_episode(self, e: int, radius: float, height: float) -> None:
        if self.cfg.randomize.start_goal:
            lv = int(self.level[e])
            wmap = self._map_for(lv, radius, height)
            ep = self._sample_episode(wmap)
            start, goal = np.asarray(ep.start, np.float64), np.asarray(ep.goal, np.float64)
            length = None
            self.contact_start[e] = ep.contact
        else:
            fe = self._fixed[self._next_fixed % len(self._fixed)]
            self._next_fixed += 1
            lv = int(fe.level)
            self.level[e] = lv
            self.floor_z[e] = self.scene.levels[lv].floor_z
            if lv not in self._base_maps:
                r = self.cfg.randomize
                self._base_maps[lv] = WalkableMap.build(self.scene, lv, r.agent_radius, r.agent_height,
                                                        self.cfg.walkable)
            wmap = self._map_for(lv, radius, height)
            start, goal = np.asarray(fe.start, np.float64), np.asarray(fe.goal, np.float64)
            length = fe.geodesic_length
            self.contact_start[e] = False
        self.wmaps[e] = wmap
        self.robot.collider.set(e, wmap)
        self.start[e], self.goal[e] = start, goal
        self._fields[e] = self.expert.field(wmap, goal) if self.cfg.expert_labels else None
        self._geo[e] = None
        self._geo_batch = None
        track = self.cfg.track_geodesic
        d0 = float(self._geodesic_fields([e])[0].distance_at(start[None, :2])[0]) if track or length is None \
            else np.nan
        self.geodesic[e] = d0 if track else np.nan
        self.shortest[e] = d0 if length is None else float(length)

    # ----------------------------------------------------------- goal fields
    @property
    def fields(self) -> list:
        """Per-env expert goal fields (cost ``expert.cost``) of the current episodes (N,); with
        ``expert_labels`` off they are built here, on first use."""
        self._expert_fields(range(self.num_envs))
        return self._fields

    @property
    def geo_fields(self) -> list:
        """Per-env geodesic goal fields of the current episodes (N,), built on first use."""
        self._geodesic_fields(range(self.num_envs))
        return self._geo

    def _expert_fields(self, ids) -> list:
        """The expert fields of envs ``ids``, building missing ones (a geodesic field is shared)."""
        for e in ids:
            if self._fields[e] is None and self.wmaps[e] is not None:
                geo = self._geo[e] if self.expert.cfg.cost == "geodesic" else None
                self._fields[e] = geo if geo is not None else self.expert.field(self.wmaps[e], self.goal[e])
        return [self._fields[e] for e in ids]

    def _geodesic_fields(self, ids) -> list:
        """The geodesic fields of envs ``ids``, building missing ones (the expert's is shared)."""
        for e in ids:
            if self._geo[e] is None and self.wmaps[e] is not None:
                f = self._fields[e] if self.expert.cfg.cost == "geodesic" else None
                self._geo[e] = f if f is not None else GoalField.compute(self.wmaps[e], self.goal[e], "geodesic",
                                                                         self.expert.cfg.goal_field)
        return [self._geo[e] for e in ids]

    def render_only(self, env_ids: np.ndarray | None) -> None:
        """Render only envs ``env_ids`` ((M,) int) from the next observation on; the others
        get black images and zero depth (an evaluator's envs with no episode left). None:
        every env (the default). Each rendered env's images are those of a full render."""
        self._render_ids = None if env_ids is None else np.asarray(env_ids, np.int64).reshape(-1)

    def _render(self, cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ids = self._render_ids
        if ids is None:
            return self.renderer.render(cam, self.intrinsics, self.level, self.light, self.tint)
        h, w = self.intrinsics.height, self.intrinsics.width
        rgb = np.zeros((self.num_envs, h, w, 3), np.uint8)
        depth = np.zeros((self.num_envs, h, w), np.float32)
        if ids.size:
            rgb[ids], depth[ids] = self.renderer.render(cam[ids], self.intrinsics, self.level[ids],
                                                        self.light.take(ids), self.tint[ids])
        return rgb, depth

    def set_expert_labels(self, on: bool) -> None:
        """Switch ``cfg.expert_labels`` (e.g. between evaluated agents); applies from the next
        observation. Nothing else changes: episodes and outcomes are the same either way."""
        self.cfg = dataclasses.replace(self.cfg, expert_labels=bool(on))

    # -------------------------------------------------------------------- step
    def step(self, actions: np.ndarray):
        """Advance every env by one control step; see the module doc for the returns."""
        if not self._ready:
            raise InputError("NavEnv.step() called before reset(seed)")
        cmds = self._commands(actions)
        cfg = self.cfg
        prev_geo = self.geodesic.copy()
        res = self.robot.step(cmds)
        self.path_length += res.distance
        self.collisions += res.collided
        self.steps += 1
        xy = self.robot.poses[:, :2]
        self.history[:, :-1] = self.history[:, 1:]
        self.history[:, -1] = xy
        self.geodesic = self._geodesic_now(xy)
        dist = np.hypot(*(xy - self.goal).T)
        tc = cfg.termination
        arrive = arrived(dist, self.robot.vel[:, 0], tc)
        stk = stuck(self.history, self.steps, tc) & ~arrive
        elapsed = self.steps * cfg.robot.control_dt
        tout = timed_out(elapsed, tc) & ~arrive & ~stk
        terminated, truncated = arrive | stk, tout
        rew = reward(prev_geo, self.geodesic, arrive, res.collided, cfg.reward)
        reason = np.full(self.num_envs, "", dtype="<U7")
        reason[arrive], reason[stk], reason[tout] = "arrive", "stuck", "timeout"
        episode = {"success": arrive.copy(), "spl": spl(arrive, self.shortest, self.path_length),
                   "geodesic_length": self.shortest.copy(), "path_length": self.path_length.copy(),
                   "collisions": self.collisions.copy(), "steps": self.steps.copy(),
                   "elapsed": elapsed.astype(np.float64), "reason": reason.copy(),
                   "final_pose": self.robot.poses.copy()}
        done = np.flatnonzero(terminated | truncated)
        if done.size:
            self.reset_idx(done)
        obs = self._observe(res.collided, reason, episode, arrive)
        return obs, rew, terminated, truncated, self.last_info

    def _commands(self, actions: np.ndarray) -> np.ndarray:
        a = np.asarray(actions, np.float64)
        n = self.num_envs
        if a.shape == (n, 2):
            if not np.isfinite(a).all():
                raise InputError("NavEnv.step: commands (N, 2) must be finite")
            return a
        if a.ndim == 3 and a.shape[0] == n and a.shape[2] == 3:
            return self.tracker.track(a)
        raise InputError(f"NavEnv.step: actions must be trajectories ({n}, K, 3) in the base frame or "
                         f"commands ({n}, 2) (v, w), got shape {a.shape}")

    def _geodesic_now(self, xy: np.ndarray) -> np.ndarray:
        """(N,) geodesic distance [m] of world xy (N, 2) to each env's goal: one vectorised
        bilinear lookup over all envs' fields (NaN with ``track_geodesic`` off)."""
        if not self.cfg.track_geodesic:
            return np.full(self.num_envs, np.nan)
        if self._geo_batch is None:
            self._geo_batch = self._pack_geodesic()
        return self._geo_batch.field_at(np.asarray(xy, np.float64))

    def _pack_geodesic(self):
        from navol.nav.grid_batch import GridBank, GridBatch

        if self._geo_bank is None:
            self._geo_bank = GridBank(np.inf)
        fields = self.geo_fields
        n = self.num_envs
        off = self._geo_bank.offsets([f.values for f in fields])
        shape = np.array([f.values.shape for f in fields], np.int64).reshape(n, 2)
        res = np.array([f.wmap.resolution for f in fields], np.float64)
        origin = np.stack([np.asarray(f.wmap.origin, np.float64) for f in fields])
        return GridBatch(shape[:, 0], shape[:, 1], res, origin, self._geo_bank.flat, off,
                         np.zeros(0, np.float32), np.zeros(n, np.int64), np.zeros(n))

    # ------------------------------------------------------------ observation
    def camera_poses(self, shake: bool = True) -> np.ndarray:
        """(N, 4, 4) optical-to-world camera transforms of the current base poses (with shake)."""
        poses = self.robot.poses.copy()
        h, p = self.cam_height.copy(), self.cam_pitch.copy()
        if shake:
            s = self.robot.camera_shake(self._shake_rng)
            h, p, poses[:, 2] = h + s[:, 0], p + s[:, 1], poses[:, 2] + s[:, 2]
        return mount_poses(poses, self.floor_z, h, p)

    def _render_image_goals(self, ids: np.ndarray) -> None:
        d = self.goal[ids] - self.start[ids, :2]
        poses = np.concatenate([self.goal[ids], np.arctan2(d[:, 1], d[:, 0])[:, None]], 1)
        cp = mount_poses(poses, self.floor_z[ids], self.cam_height[ids], self.cam_pitch[ids])
        rgb, _ = self.renderer.render(cp, self.intrinsics, self.level[ids], self.light.take(ids), self.tint[ids])
        self.image_goal[ids] = rgb

    def _pixel_goal(self, cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = self.intrinsics
        pw = np.concatenate([self.goal, self.floor_z[:, None]], 1)
        pc = np.einsum("nji,nj->ni", cam[:, :3, :3], pw - cam[:, :3, 3])
        z = np.maximum(pc[:, 2], 1e-6)
        uv = np.stack([k.fx * pc[:, 0] / z + k.cx, k.fy * pc[:, 1] / z + k.cy], 1)
        visible = (pc[:, 2] > 1e-6) & (uv[:, 0] >= 0) & (uv[:, 0] < k.width) & (uv[:, 1] >= 0) & (uv[:, 1] < k.height)
        uv = np.clip(uv, 0, [k.width - 1, k.height - 1]).astype(np.float32)
        return uv, visible

    def _observe(self, collided, reason, episode, success=None) -> dict:
        cfg = self.cfg
        cam = self.camera_poses()
        poses = self.robot.poses
        obs = {"goal": world_to_base(self.goal[:, None, :], poses)[:, 0].astype(np.float32)}
        if cfg.render:
            obs["rgb"], obs["depth"] = self._render(cam)
        info: dict = {}
        if cfg.image_goal:
            obs["image_goal"] = self.image_goal.copy()
        if cfg.pixel_goal:
            obs["pixel_goal"], info["pixel_goal_visible"] = self._pixel_goal(cam)
        if cfg.expert_labels:
            lab = self.expert.query(poses, self.goal, self.fields, self.wmaps)
            info["expert"] = {"waypoints": lab.waypoints, "valid": lab.valid, "safety": lab.safety}
        info.update({
            "geodesic_distance": self.geodesic.copy(), "distance_to_goal": np.hypot(*(poses[:, :2] - self.goal).T),
            "path_length": self.path_length.copy(), "collisions": self.collisions.copy(),
            "collided": np.asarray(collided, bool), "elapsed": self.steps * cfg.robot.control_dt,
            "steps": self.steps.copy(), "reason": reason,
            "success": np.zeros(self.num_envs, bool) if success is None else success,
            "episode": episode, "pose": poses.copy(), "goal_world": self.goal.copy(), "level": self.level.copy(),
            "velocity": self.robot.vel.copy(),
            "wheel_speeds": wheel_speeds(self.robot.vel[:, 0], self.robot.vel[:, 1], cfg.robot),
            "camera_height": self.cam_height.copy(), "camera_pitch": self.cam_pitch.copy(),
            "agent_radius": self.agent_radius.copy(), "agent_height": self.agent_height.copy()})
        self.last_obs, self.last_info = obs, info
        return obs

    def _empty_episode(self) -> dict:
        n = self.num_envs
        z = np.zeros(n)
        return {"success": np.zeros(n, bool), "spl": z.copy(), "geodesic_length": z.copy(),
                "path_length": z.copy(), "collisions": np.zeros(n, np.int64), "steps": np.zeros(n, np.int64),
                "elapsed": z.copy(), "reason": np.full(n, "", dtype="<U7"), "final_pose": np.zeros((n, 3))}

    def close(self) -> None:
        """Release the renderer's threads."""
        self.renderer.close()
