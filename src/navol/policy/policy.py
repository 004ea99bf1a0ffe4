"""The NavPolicy: NavDP-style diffusion policy with a goal-agnostic critic.

Data flow (shapes for N envs, K = 24 waypoints, S samples, T fused tokens, d width)::

    obs {rgb (N,H,W,3) uint8, depth (N,H,W) float32 [m], goal (N,2) [m], ...}
      └─ encode(obs) ─► tokens (N, T, d)       (RGB memory of M frames + depth, compressed)
    tokens, goal ─► sample(...) ─► (N, S, K, 3) trajectories (base frame, cumulative x, y, yaw)
    tokens, trajs ─► critic(...) ─► (N, S) values (higher = safer)
    obs ─► act(obs) ─► (N, K, 3): sample S, rank by the critic, NavDP's stay/stop rules

``loss(tokens, goal, expert, safety, valid)`` is the DDPM ε-MSE on the expert
trajectory plus ``critic_weight`` × the critic's MSE to the safety score.
The encoder (RGB/depth backbones and compressor) is frozen by default, so the
training loop can store the tokens of each rollout step and reuse them.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace
from typing import Any, Mapping, Sequence

import numpy as np
import torch
from torch import nn

from navol.config import check, check_choice, check_range
from navol.errors import ConfigError, InputError
from navol.geometry import NUM_WAYPOINTS
from navol.nav.bearing_limit import limit_bearing
from navol.nav.clearance_rays import ClearanceRaysConfig
from navol.nav.cost_to_go import CostToGoConfig
from navol.policy.compressor import Compressor, CompressorConfig
from navol.policy.cost_to_go_head import CostToGoHead
from navol.policy.denoiser import ConditionCache, Denoiser, DenoiserConfig
from navol.policy.encoder import EncoderConfig, build_encoder
from navol.policy.goal import GOAL_TYPES, ImageGoalEncoder, NoGoalEncoder, PointGoalConfig, PointGoalEncoder
from navol.policy.memory import FrameMemory
from navol.policy.episode_state import EpisodeState, plan_distance
from navol.policy.noise_schedule import SAMPLERS, NoiseSchedule, NoiseScheduleConfig
from navol.policy.preprocess import ObsPreprocessor, PreprocessConfig, as_tensor
from navol.policy.trajectory import NAVOL_TARGET, TargetConfig, target_to_trajectory, trajectory_to_target

__all__ = ["NavPolicy", "NavPolicyConfig", "InferenceConfig", "LossConfig", "PlanResult"]

logger = logging.getLogger(__name__)


#: Sampling-noise modes of :class:`InferenceConfig` (``noise``).
NOISE_MODES = ("fresh", "episode")


@dataclass(frozen=True)
class InferenceConfig:
    """Defaults of sample/act; every call may override sampler, steps and samples."""

    num_samples: int = 8  # trajectories sampled per observation in act (NavDP: 16)
    sampler: str = "ddpm"  # "ddpm" (as trained) or "ddim"
    steps: int = 10  # denoising steps (<= schedule.num_train_timesteps)
    rank: bool = True  # rank samples by the critic (False: take the first sample, no critic)
    stay_radius: float = 0.5  # candidates ending within this of the robot stay in place [m] (NavDP: 0.5)
    stop_threshold: float = -3.0  # best critic value below this -> stop rule (NavDP: -3)
    # cpu-small: "none" — NavDP's -3 threshold assumes its critic's
    # calibration; a briefly trained cpu-small critic predicted ~-12.8 everywhere, so "turn" fired at
    # every step and the robot never moved (paper preset: "turn", as NavDP).
    stop_rule: str = "none"  # "turn" in place, "stay", or "none" (default; paper preset: "turn")
    turn_yaw_step: float = 0.1  # yaw per waypoint of the turn-in-place trajectory [rad]
    navdp_value_offset: float = 0.0  # added to critic values on the NavDP-compatible routes, so that NavDP's
                                     # stop threshold (-3) means what it means for NavDP (navol policy calibrate)
    noise: str = "fresh"  # "fresh": new sampling noise at every plan; "episode": each env keeps one noise draw
                          # for its episode (reset() draws anew), so consecutive plans differ only through
                          # what the robot sees, not through the sampler's dice
    consistency: float = 0.0  # > 0: prefer the sample near the env's previous plan: the chosen one maximises
                              # critic value (0 without rank) - consistency x mean waypoint distance [1/m]
    max_bearing_deg: float = 180.0  # an executed plan that starts further off the heading is rotated about the
                                    # base to this bearing [deg] (navol.nav.bearing_limit: the MPC tracker does
                                    # not turn a standing robot toward a plan behind it); 180 = as sampled

    def __post_init__(self) -> None:
        check_range(self, "num_samples", 1, 1024)
        check_range(self, "max_bearing_deg", 0.0, 180.0, lo_open=True)
        check(math.isfinite(self.navdp_value_offset), "InferenceConfig", "navdp_value_offset", "must be finite")
        check_choice(self, "sampler", SAMPLERS)
        check_range(self, "steps", 1, 1000)
        check_range(self, "stay_radius", 0.0)
        check_choice(self, "stop_rule", ("turn", "stay", "none"))
        check_choice(self, "noise", NOISE_MODES)
        check_range(self, "consistency", 0.0)
        check_range(self, "turn_yaw_step", 0.0, 0.25)

    @property
    def draws(self) -> int:
        """Samples a plan draws when the call does not say: ``num_samples`` when they are chosen among (critic
        ranking or consistency), else 1."""
        return int(self.num_samples) if self.rank or self.consistency > 0 else 1


@dataclass(frozen=True)
class LossConfig:
    """Weights of the training loss."""

    critic_weight: float = 0.1  # λ: loss = actor + λ · critic (NavOL: 0.1)
    near_waypoints: int = 6  # the first this many waypoints (the part the tracker executes) get near_weight
    near_weight: float = 4.0  # ε-MSE weight of the near waypoints relative to the rest (NavDP: 1, uniform)

    def __post_init__(self) -> None:
        check_range(self, "critic_weight", 0.0)
        check_range(self, "near_waypoints", 0)
        check_range(self, "near_weight", 0.0, lo_open=True)

    def waypoint_weights(self, horizon: int) -> torch.Tensor:
        """(K,) float32 ε-MSE weights per waypoint, mean 1."""
        w = torch.ones(horizon)
        w[: min(self.near_waypoints, horizon)] = self.near_weight
        return w * (horizon / w.sum())


@dataclass(frozen=True)
class NavPolicyConfig:
    """The whole policy; the default is the ``cpu-small`` preset (see navol.policy.presets)."""

    name: str = "cpu-small"  # name of the preset this config came from (informational)
    d_model: int = 128  # width of goal/visual tokens and of the denoiser (NavDP: 384)
    horizon: int = NUM_WAYPOINTS  # waypoints K per trajectory
    memory_size: int = 1  # RGB frames in the memory, current included (NavDP: 8; 4 frames span only 0.45 s here)
    memory_stride: int = 1  # control steps between memory frames (4 frames at stride 7 span 3.15 s; NavDP: 1)
    goal_types: tuple[str, ...] = ("point", "none")  # goal encoders built; the first is the default
    freeze_encoder: bool = True  # RGB/depth backbones and compressor get no gradients
    preprocess: PreprocessConfig = field(default_factory=PreprocessConfig)  # observation checks and preprocessing
    rgb_encoder: EncoderConfig = EncoderConfig(patch=16)  # RGB backbone (cpu-small: 4 × 4 tokens of 64 px)
    depth_encoder: EncoderConfig = EncoderConfig(patch=16)  # depth backbone
    goal_encoder: EncoderConfig = field(default_factory=EncoderConfig)  # image/pixel goal backbones
    compressor: CompressorConfig = CompressorConfig(kind="grid")  # patch tokens -> visual tokens (cpu-small: grid)
    denoiser: DenoiserConfig = field(default_factory=DenoiserConfig)  # denoiser/critic transformer
    point_goal: PointGoalConfig = field(default_factory=PointGoalConfig)  # point-goal clipping and input
    target: TargetConfig = NAVOL_TARGET  # trajectory <-> network target encoding (paper preset: NavDP's)
    schedule: NoiseScheduleConfig = field(default_factory=NoiseScheduleConfig)  # DDPM training schedule
    inference: InferenceConfig = field(default_factory=InferenceConfig)  # sampling/ranking defaults
    loss: LossConfig = field(default_factory=LossConfig)  # loss weights
    aux_rays: ClearanceRaysConfig = ClearanceRaysConfig()  # clearance rays predicted from the visual tokens as an
                                                           # auxiliary training target (num_rays 0 = no such head)
    aux_ctg: CostToGoConfig = CostToGoConfig()  # the expert's cost-to-go probes predicted from the visual and goal
                                                # tokens, an auxiliary training target (0 bearings = no such head)

    def __post_init__(self) -> None:
        check_range(self, "d_model", 8)
        check_range(self, "horizon", 1)
        check_range(self, "memory_size", 1, 64)
        check_range(self, "memory_stride", 1, 64)
        check(len(self.goal_types) > 0 and all(g in GOAL_TYPES for g in self.goal_types),
              "NavPolicyConfig", "goal_types", f"must be a non-empty subset of {GOAL_TYPES}, got {self.goal_types}")
        check(self.horizon % self.denoiser.waypoints_per_token == 0, "NavPolicyConfig", "horizon",
              f"must be divisible by denoiser.waypoints_per_token {self.denoiser.waypoints_per_token}")
        check(self.rgb_encoder.width == self.depth_encoder.width, "NavPolicyConfig", "depth_encoder",
              "width must equal rgb_encoder.width (the compressor reads both)")
        check(self.inference.steps <= self.schedule.num_train_timesteps, "NavPolicyConfig", "inference",
              f"steps {self.inference.steps} exceed schedule.num_train_timesteps {self.schedule.num_train_timesteps}")
        for name in ("rgb_encoder", "depth_encoder", "goal_encoder"):
            enc = getattr(self, name)
            check(self.preprocess.image_size % enc.patch == 0, "NavPolicyConfig", name,
                  f"patch {enc.patch} must divide preprocess.image_size {self.preprocess.image_size}")

    @property
    def num_patches(self) -> int:
        """Patch tokens per frame."""
        return (self.preprocess.image_size // self.rgb_encoder.patch) ** 2

    @property
    def num_tokens(self) -> int:
        """Fused visual tokens T the compressor emits."""
        if self.compressor.kind == "grid":
            return (self.memory_size + 1) * self.num_patches
        return self.compressor.num_queries


@dataclass
class PlanResult:
    """Everything ``act`` decided, for servers and debug views.

    trajectory: (N, K, 3) float32 executed trajectory (base frame);
    candidates: (N, S, K, 3) float32 sampled trajectories after the stay rule;
    values: (N, S) float32 critic values (NaN when not ranked); best: (N,) int64
    index of the chosen candidate; stopped: (N,) bool, stop rule applied.
    """

    trajectory: torch.Tensor
    candidates: torch.Tensor
    values: torch.Tensor
    best: torch.Tensor
    stopped: torch.Tensor


class NavPolicy(nn.Module):
    """Diffusion policy + critic over RGB-D observations and a goal.

    Parts are built from ``cfg``; submodule names mirror NavDP's
    (``rgbd_encoder.rgb_model`` / ``depth_model`` / ``compressor``,
    ``goal_encoders.<type>``, ``denoiser``) so weight import is a table of
    renames (see :mod:`navol.policy.navdp_import`).
    """

    def __init__(self, cfg: NavPolicyConfig | None = None):
        super().__init__()
        cfg = cfg or NavPolicyConfig()
        self.cfg = cfg
        self.preprocess = ObsPreprocessor(cfg.preprocess)
        vit_depth = cfg.depth_encoder.kind == "dinov2"
        self.rgbd_encoder = nn.Module()
        self.rgbd_encoder.rgb_model = build_encoder(3, cfg.rgb_encoder)
        self.rgbd_encoder.depth_model = build_encoder(3 if vit_depth else 1, cfg.depth_encoder)
        self.rgbd_encoder.compressor = Compressor(cfg.rgb_encoder.width, cfg.d_model, cfg.num_patches,
                                                  cfg.memory_size, cfg.compressor)
        self.goal_encoders = nn.ModuleDict()
        for g in cfg.goal_types:
            if g == "point":
                self.goal_encoders[g] = PointGoalEncoder(cfg.d_model, cfg.point_goal)
            elif g == "none":
                self.goal_encoders[g] = NoGoalEncoder(cfg.d_model)
            else:
                self.goal_encoders[g] = ImageGoalEncoder(6 if g == "image" else 4, cfg.d_model, cfg.goal_encoder)
        d = cfg.denoiser
        self.denoiser = Denoiser(cfg.d_model, d.num_layers, d.num_heads, d.dim_ff, cfg.num_tokens,
                                 d.goal_slots, cfg.horizon, d.waypoints_per_token, d.dropout)
        self.schedule = NoiseSchedule(cfg.schedule)
        self.memory = FrameMemory(cfg.memory_size, cfg.memory_stride)
        self.episode = EpisodeState()  # per-env noise seeds and last plans (noise="episode", consistency)
        if cfg.aux_rays.num_rays:  # a linear read-out of every visual token (their grid keeps where things are)
            self.aux_head = nn.Linear(cfg.num_tokens * cfg.d_model, cfg.aux_rays.num_rays)
        if cfg.aux_ctg.num_bearings:
            self.ctg_head = CostToGoHead(cfg.num_tokens, cfg.d_model, cfg.aux_ctg.num_bearings)
        if cfg.freeze_encoder:
            self.rgbd_encoder.requires_grad_(False)

    # -- parameters ---------------------------------------------------------------------------
    @property
    def device(self) -> torch.device:
        return self.preprocess.rgb_mean.device

    def parameter_counts(self) -> dict[str, int]:
        """Parameters per part: rgb/depth encoders, compressor, each goal encoder, denoiser, total."""
        def n(m: nn.Module) -> int:
            return sum(p.numel() for p in m.parameters())
        counts = {"rgb_encoder": n(self.rgbd_encoder.rgb_model), "depth_encoder": n(self.rgbd_encoder.depth_model),
                  "compressor": n(self.rgbd_encoder.compressor)}
        counts.update({f"goal_{k}": n(m) for k, m in self.goal_encoders.items()})
        counts["denoiser_critic"] = n(self.denoiser)
        counts["total"] = n(self)
        return counts

    def trainable_parameters(self) -> list[nn.Parameter]:
        """Parameters that receive gradients (frozen encoders excluded)."""
        return [p for p in self.parameters() if p.requires_grad]

    # -- encoding -----------------------------------------------------------------------------
    def _depth_input(self, depth: torch.Tensor) -> torch.Tensor:
        return depth.expand(-1, 3, -1, -1) if self.cfg.depth_encoder.kind == "dinov2" else depth

    def _blank_tokens(self) -> torch.Tensor:
        """Patch tokens of a black frame (NavDP pads missing memory frames with zeros)."""
        s = self.cfg.preprocess.image_size
        black = (torch.zeros(1, 3, s, s, device=self.device) - self.preprocess.rgb_mean) / self.preprocess.rgb_std
        with torch.no_grad():
            return self.rgbd_encoder.rgb_model(black)[0]

    def _grad_ctx(self):
        return torch.no_grad() if self.cfg.freeze_encoder or not torch.is_grad_enabled() else torch.enable_grad()

    def encode(self, obs: Mapping[str, Any], env_ids: Any = None) -> torch.Tensor:
        """Visual tokens of the current observation; updates the per-env RGB memory.

        obs: rgb (N, H, W, 3) uint8, depth (N, H, W) float32 z-depth [m] (0 = invalid);
        env_ids: (N,) int, the observations are those of these envs of the memory (the
        others keep theirs; None: all envs). Returns tokens (N, T, d) float32. Call
        :meth:`reset` for finished envs.
        """
        rgb = self.preprocess.rgb(obs)
        depth = self.preprocess.depth(obs, rgb.shape[0])
        with self._grad_ctx():
            frame = self.rgbd_encoder.rgb_model(rgb)
            blank = self._blank_tokens() if self.memory.buffer is None and env_ids is None else None
            mem = self.memory.push(frame, blank, env_ids)
            return self.rgbd_encoder.compressor(mem, self.rgbd_encoder.depth_model(self._depth_input(depth)))

    def encode_many(self, observations: Sequence[Mapping[str, Any]],
                    memories: Sequence[torch.Tensor | None]) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """Encode several independent batches (one per client session, say) in one network call.

        observations[i]: as for :meth:`encode` (N_i envs, any image size); memories[i]: that
        batch's RGB memory (N_i, (M − 1)·memory_stride + 1, P, C) as :attr:`memory` holds it, or None
        for a fresh one.
        Returns the tokens (N_i, T, d) of each batch and each batch's new memory; equal to
        :meth:`encode` on each batch alone with its memory, within float tolerance. The
        policy's own :attr:`memory` is not touched.
        """
        if len(observations) != len(memories):
            raise InputError(f"encode_many: {len(observations)} observations but {len(memories)} memories")
        rgbs = [self.preprocess.rgb(o) for o in observations]
        depths = [self.preprocess.depth(o, r.shape[0]) for o, r in zip(observations, rgbs)]
        sizes = [r.shape[0] for r in rgbs]
        with self._grad_ctx():
            frames = self.rgbd_encoder.rgb_model(torch.cat(rgbs)).split(sizes)
            blank = self._blank_tokens() if any(m is None for m in memories) else None
            mems, new = [], []
            for frame, buf in zip(frames, memories):
                ring = FrameMemory(self.memory.size, self.memory.stride)
                ring.buffer = buf
                mems.append(ring.push(frame, blank))
                new.append(ring.buffer)
            depth = self.rgbd_encoder.depth_model(self._depth_input(torch.cat(depths)))
            tokens = self.rgbd_encoder.compressor(torch.cat(mems), depth)
        return list(tokens.split(sizes)), new

    def encode_sequence(self, rgb_frames: Any, depth: Any) -> torch.Tensor:
        """Stateless encoding of an explicit history (offline training).

        rgb_frames: (N, M, H, W, 3) uint8, oldest first, current last (M = memory_size;
        pad with black frames); depth: (N, H, W) float32 [m]. Returns (N, T, d).
        Gradients flow unless ``freeze_encoder``.
        """
        frames = as_tensor(rgb_frames, "rgb_frames")
        if frames.ndim != 5 or frames.shape[1] != self.cfg.memory_size:
            raise InputError(f"rgb_frames: expected (N, {self.cfg.memory_size}, H, W, 3), got {tuple(frames.shape)}")
        n, m = frames.shape[:2]
        rgb = self.preprocess.rgb({"rgb_frames": frames.reshape(n * m, *frames.shape[2:])}, "rgb_frames")
        d = self.preprocess.depth({"depth": depth}, n)
        with self._grad_ctx():
            tok = self.rgbd_encoder.rgb_model(rgb)
            tok = tok.reshape(n, m, *tok.shape[1:])
            return self.rgbd_encoder.compressor(tok, self.rgbd_encoder.depth_model(self._depth_input(d)))

    def reset(self, env_ids: Any = None) -> None:
        """Clear the RGB memory of the listed envs (indices or bool mask); None = all."""
        self.memory.reset(env_ids, self._blank_tokens() if env_ids is not None else None)
        self.episode.reset(env_ids)

    def _goal_type(self, goal_type: str | None) -> str:
        g = goal_type or self.cfg.goal_types[0]
        if g not in self.goal_encoders:
            raise ConfigError(f"goal_type: {g!r} not built; this policy has {tuple(self.goal_encoders)}")
        return g

    def goal_features(self, obs: Mapping[str, Any], goal_type: str | None = None) -> torch.Tensor:
        """The goal input that ``loss``/``sample`` take, from an observation.

        point: obs["goal"] (N, 2) [m]; image: obs["image_goal"] (N, H, W, 3) uint8;
        pixel: obs["pixel_goal"] (N, 2) [px]; none: nothing. Returns (N, F) float32.
        """
        g = self._goal_type(goal_type)
        enc = self.goal_encoders[g]
        n = as_tensor(obs["rgb"], "rgb").shape[0] if "rgb" in obs else None
        if g == "point":
            return enc.features(self.preprocess.point_goal(obs, n))
        if g == "none":
            return enc.features(n or 0, self.device)
        current = self.preprocess.rgb(obs, normalise=False)
        if g == "image":
            target = self.preprocess.rgb(obs, "image_goal", normalise=False)
            if target.shape[0] != current.shape[0]:
                raise InputError(f"image_goal: batch size {target.shape[0]} does not match rgb's {current.shape[0]}")
        else:
            h, w = as_tensor(obs["rgb"], "rgb").shape[1:3]
            target = self.preprocess.pixel_goal(obs, current.shape[0], h, w)
        return enc.features(torch.cat([target, current], dim=1))

    def goal_token(self, goal: torch.Tensor | None, n: int, goal_type: str | None = None) -> torch.Tensor:
        """Embed goal features (N, F) of ``goal_type`` -> (N, d) token."""
        g = self._goal_type(goal_type)
        if g == "none" or goal is None:
            if g != "none":
                raise InputError(f"goal: required for goal type {g!r}")
            return torch.zeros(n, self.cfg.d_model, device=self.device)
        goal = as_tensor(goal, "goal").to(self.device).float()
        if goal.ndim != 2 or goal.shape[0] != n:
            raise InputError(f"goal: expected ({n}, F) features, got {tuple(goal.shape)}")
        return self.goal_encoders[g].embed(goal)

    # -- training -----------------------------------------------------------------------------
    def predict_rays(self, tokens: torch.Tensor) -> torch.Tensor:
        """Clearance rays (:mod:`navol.nav.clearance_rays`) read out of tokens (N, T, d): (N, R) [m]
        (a policy built with ``aux_rays.num_rays`` > 0)."""
        if not hasattr(self, "aux_head"):
            raise ConfigError("NavPolicyConfig.aux_rays: this policy has no clearance-ray head (num_rays 0)")
        return self.aux_head(tokens.flatten(1)) * self.cfg.aux_rays.max_range

    def predict_ctg(self, tokens: torch.Tensor, goal_token: torch.Tensor) -> torch.Tensor:
        """Cost-to-go probes (:mod:`navol.nav.cost_to_go`) read out of tokens (N, T, d) and the goal token
        (N, d): (N, B) in [−1, 1] (a policy built with ``aux_ctg.num_bearings`` > 0)."""
        if not hasattr(self, "ctg_head"):
            raise ConfigError("NavPolicyConfig.aux_ctg: this policy has no cost-to-go head (num_bearings 0)")
        return self.ctg_head(tokens, goal_token)

    def _target(self, value: Any, name: str, n: int, width: int, what: str) -> torch.Tensor:
        """Auxiliary target ``value`` as an (n, width) float tensor on the policy's device; InputError naming
        ``name`` and ``what`` it should be otherwise."""
        target = as_tensor(value, name).to(self.device).float()
        if target.shape != (n, width):
            raise InputError(f"{name}: expected {(n, width)} {what}, got {tuple(target.shape)}")
        return target

    def _ctg_loss(self, tokens: torch.Tensor, goal_token: torch.Tensor, ctg: Any, mask: torch.Tensor) -> torch.Tensor:
        """MSE of the predicted cost-to-go probes to ``ctg`` (N, B) over the rows of ``mask`` (N,) float."""
        ctg = self._target(ctg, "ctg", tokens.shape[0], self.cfg.aux_ctg.num_bearings,
                           "cost-to-go probes (aux_ctg.num_bearings)")
        err = ((self.predict_ctg(tokens, goal_token) - ctg) ** 2).mean(dim=1)
        return (err * mask).sum() / mask.sum().clamp(min=1.0)

    def _aux_loss(self, tokens: torch.Tensor, rays: Any) -> torch.Tensor:
        """MSE of the predicted clearance rays to ``rays`` (N, R) [m], both divided by max_range."""
        rays = self._target(rays, "rays", tokens.shape[0], self.cfg.aux_rays.num_rays,
                            "clearance rays (aux_rays.num_rays)")
        scale = self.cfg.aux_rays.max_range
        return ((self.predict_rays(tokens) - rays) ** 2).mean() / scale ** 2

    def loss(self, tokens: torch.Tensor, goal: torch.Tensor | None, expert: torch.Tensor, safety: torch.Tensor,
             valid: torch.Tensor, goal_type: str | None = None, critic_trajs: torch.Tensor | None = None,
             generator: torch.Generator | None = None, rays: torch.Tensor | None = None,
             ctg: torch.Tensor | None = None, with_critic: bool = True) -> dict[str, torch.Tensor]:
        """DDPM actor loss on the expert trajectory + λ · critic MSE to the safety score.

        tokens: (N, T, d) from :meth:`encode`; goal: (N, F) goal features (point: (N, 2) [m]);
        expert: (N, K, 3) float32 expert waypoints (base frame); safety: (N,) float32 critic
        target of ``critic_trajs`` (default: of ``expert``); valid: (N,) bool, rows without a
        label are masked out. Returns {"loss", "actor", "critic"} scalars (the mean over valid rows);
        with ``rays`` (N, R) float32 [m] clearance rays and a ray head (``aux_rays``), also "aux":
        their MSE over all rows, in units of max_range² (the caller weights it into its total); with
        ``ctg`` (N, B) float32 cost-to-go probes and a cost-to-go head (``aux_ctg``), also "aux_ctg": their
        MSE over the valid rows. ``with_critic=False`` skips the critic's forward pass: "critic" is then a
        constant 0 (no gradient) and the random draws are the same as with it.
        """
        n = tokens.shape[0]
        expert = as_tensor(expert, "expert").to(self.device).float()
        if expert.shape != (n, self.cfg.horizon, 3):
            raise InputError(f"expert: expected ({n}, {self.cfg.horizon}, 3), got {tuple(expert.shape)}")
        safety = as_tensor(safety, "safety").to(self.device).float().reshape(-1)
        mask = as_tensor(valid, "valid").to(self.device).reshape(-1).float()
        if safety.shape[0] != n or mask.shape[0] != n:
            raise InputError(f"safety/valid: expected ({n},), got {tuple(safety.shape)} / {tuple(mask.shape)}")
        target = trajectory_to_target(expert, self.cfg.target)
        t = torch.randint(0, self.schedule.num_train_timesteps, (n,), generator=generator).to(self.device)
        noise = torch.randn(target.shape, generator=generator).to(self.device)
        noisy = self.schedule.add_noise(target, noise, t)
        goal_tok = self.goal_token(goal, n, goal_type)
        cache = self.denoiser.condition(tokens, goal_tok, t)
        eps = self.denoiser.predict_noise(noisy, cache)
        denom = mask.sum().clamp(min=1.0)
        w = self.cfg.loss.waypoint_weights(self.cfg.horizon).to(self.device)
        actor = ((((eps - noise) ** 2).mean(dim=2) * w).mean(dim=1) * mask).sum() / denom
        if with_critic:
            trajs = expert if critic_trajs is None else as_tensor(critic_trajs, "critic_trajs").to(self.device).float()
            value = self.denoiser.predict_value(trajectory_to_target(trajs, self.cfg.target), cache)
            critic = (((value - safety) ** 2) * mask).sum() / denom
        else:
            critic = torch.zeros((), device=self.device)
        out = {"loss": actor + self.cfg.loss.critic_weight * critic, "actor": actor, "critic": critic}
        if rays is not None and hasattr(self, "aux_head"):
            out["aux"] = self._aux_loss(tokens, rays)
        if ctg is not None and hasattr(self, "ctg_head"):
            out["aux_ctg"] = self._ctg_loss(tokens, goal_tok, ctg, mask)
        return out

    # -- sampling -----------------------------------------------------------------------------
    def _sample_targets(self, cache: ConditionCache, num_samples: int, sampler: str, steps: int,
                        generator: torch.Generator | None) -> torch.Tensor:
        n = cache.num_envs
        sched = self.schedule.sampler(sampler, steps)
        if isinstance(generator, (list, tuple)):  # one generator per (env, sample) row, env-major
            if len(generator) != n * num_samples:
                raise InputError(f"generator: {len(generator)} row generators for {n} envs x {num_samples} samples")
            x = torch.cat([torch.randn((1, self.cfg.horizon, 3), generator=g) for g in generator]).to(self.device)
        else:
            x = torch.randn((n * num_samples, self.cfg.horizon, 3), generator=generator).to(self.device)
        for t in sched.timesteps:
            self.denoiser.set_time(cache, int(t))
            eps = self.denoiser.predict_noise(x, cache)
            x = self.schedule.step(sched, eps, int(t), x, generator)
        return x

    @torch.no_grad()
    def sample(self, tokens: torch.Tensor, goal: torch.Tensor | None, num_samples: int,
               generator: torch.Generator | None = None, goal_type: str | None = None,
               sampler: str | None = None, steps: int | None = None) -> torch.Tensor:
        """Sample trajectories: tokens (N, T, d), goal features (N, F) -> (N, S, K, 3) float32.

        Waypoints are cumulative (x [m], y [m], yaw [rad]) in the base frame; every
        step respects the clip (|Δ| <= 0.25). sampler/steps default to ``cfg.inference``.
        """
        inf = self.cfg.inference
        n = tokens.shape[0]
        cache = self.denoiser.condition(tokens, self.goal_token(goal, n, goal_type))
        x = self._sample_targets(cache, int(num_samples), sampler or inf.sampler, steps or inf.steps, generator)
        return target_to_trajectory(x, self.cfg.target).reshape(n, int(num_samples), self.cfg.horizon, 3)

    @torch.no_grad()
    def sample_goal_tokens(self, tokens: torch.Tensor, goal_tokens: torch.Tensor, num_samples: int,
                           generator: torch.Generator | None = None, sampler: str | None = None,
                           steps: int | None = None) -> torch.Tensor:
        """:meth:`sample` from goal tokens already embedded (:meth:`goal_token`): (N, d), or
        (N, G, d) one per goal slot (NavDP's mixed point + image goal) -> (N, S, K, 3) float32."""
        inf = self.cfg.inference
        n = tokens.shape[0]
        cache = self.denoiser.condition(tokens, goal_tokens)
        x = self._sample_targets(cache, int(num_samples), sampler or inf.sampler, steps or inf.steps, generator)
        return target_to_trajectory(x, self.cfg.target).reshape(n, int(num_samples), self.cfg.horizon, 3)

    @torch.no_grad()
    def critic(self, tokens: torch.Tensor, trajs: torch.Tensor) -> torch.Tensor:
        """Critic values: tokens (N, T, d), trajs (N, S, K, 3) base frame -> (N, S) float32.

        The critic does not see the goal (its goal and time slots are masked).
        """
        n = tokens.shape[0]
        trajs = as_tensor(trajs, "trajs").to(self.device).float()
        if trajs.ndim != 4 or trajs.shape[0] != n or trajs.shape[2:] != (self.cfg.horizon, 3):
            raise InputError(f"trajs: expected ({n}, S, {self.cfg.horizon}, 3), got {tuple(trajs.shape)}")
        cache = self.denoiser.condition(tokens, tokens.new_zeros(n, self.cfg.d_model))
        s = trajs.shape[1]
        v = self.denoiser.predict_value(trajectory_to_target(trajs.reshape(n * s, -1, 3), self.cfg.target), cache)
        return v.reshape(n, s)

    # -- acting -------------------------------------------------------------------------------
    def _stop_trajectory(self, best: torch.Tensor) -> torch.Tensor:
        """Turn in place towards the side the best candidate leans to: (N, K, 3)."""
        inf = self.cfg.inference
        k = torch.arange(1, self.cfg.horizon + 1, device=best.device, dtype=best.dtype)
        side = torch.where(best[:, :, 1].mean(dim=1) < 0, -1.0, 1.0)
        yaw = torch.clamp(k * inf.turn_yaw_step, max=math.pi)[None] * side[:, None]
        out = torch.zeros_like(best)
        out[:, :, 2] = yaw
        return out

    @torch.no_grad()
    def plan(self, obs: Mapping[str, Any], num_samples: int | None = None, goal_type: str | None = None,
             generator: torch.Generator | None = None, env_ids: Any = None, score: bool = False,
             **overrides: Any) -> PlanResult:
        """Encode ``obs``, sample, rank and apply NavDP's stay and stop rules.

        env_ids: the envs of the memory the observation rows belong to (see :meth:`encode`);
        score: compute the critic values even without ranking (the plan is the same);
        overrides: any InferenceConfig field (sampler, steps, rank, stop_threshold, ...).
        """
        inf = replace(self.cfg.inference, **overrides) if overrides else self.cfg.inference
        if inf.steps > self.schedule.num_train_timesteps:
            raise ConfigError(f"steps: {inf.steps} exceed the {self.schedule.num_train_timesteps} training steps")
        s = int(num_samples or inf.draws)
        tokens = self.encode(obs, env_ids)
        n = tokens.shape[0]
        goal = self.goal_features(obs, goal_type)
        cache = self.denoiser.condition(tokens, self.goal_token(goal, n, goal_type))
        stateful = inf.noise == "episode" or inf.consistency > 0
        rows = self.episode.rows(n, env_ids, self.cfg.horizon) if stateful else None
        if inf.noise == "episode":
            generator = self.episode.generators(rows, s, generator)
        x = self._sample_targets(cache, s, inf.sampler, inf.steps, generator)
        cand = target_to_trajectory(x, self.cfg.target).reshape(n, s, self.cfg.horizon, 3)
        if inf.rank or score:
            values = self.denoiser.predict_value(x.clamp(-1.0, 1.0), cache).reshape(n, s)
        else:
            values = torch.full((n, s), float("nan"), device=cand.device)
        if inf.stay_radius > 0:
            near = cand[:, :, -1, :2].norm(dim=-1) < inf.stay_radius
            cand = torch.where(near[..., None, None], cand * cand.new_tensor([0.0, 0.0, 1.0]), cand)
        choice = values if inf.rank else torch.zeros((n, s), device=cand.device)
        if inf.consistency > 0:
            choice = choice - inf.consistency * plan_distance(cand, self.episode.previous(rows).to(cand))
        best = choice.argmax(dim=1)
        traj = cand[torch.arange(n, device=cand.device), best]
        stopped = torch.zeros(n, dtype=torch.bool, device=cand.device)
        if inf.rank and inf.stop_rule != "none":
            stopped = values.max(dim=1).values < inf.stop_threshold
            stop_traj = self._stop_trajectory(traj) if inf.stop_rule == "turn" else torch.zeros_like(traj)
            traj = torch.where(stopped[:, None, None], stop_traj, traj)
        if inf.max_bearing_deg < 180.0:
            limited = limit_bearing(traj.cpu().numpy(), math.radians(inf.max_bearing_deg))
            traj = torch.as_tensor(limited, dtype=traj.dtype, device=traj.device)
        if inf.consistency > 0:
            self.episode.remember(rows, traj)
        return PlanResult(traj, cand, values, best, stopped)

    def act(self, obs: Mapping[str, Any]) -> np.ndarray:
        """Agent interface: obs -> (N, K, 3) float32 numpy trajectories (base frame)."""
        return self.plan(obs).trajectory.cpu().numpy().astype(np.float32)
