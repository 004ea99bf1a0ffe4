"""Configurations of the training workflows: online imitation, offline pretraining, collection.

Three frozen dataclasses, each with CPU-runnable defaults (the ``cpu-small``
preset) and a ``paper`` preset built with :func:`dataclasses.replace` from the
NavOL paper's hyperparameters and those of its code (LogosRoboticsGroup/NavOL). The training scene pool is
described by :class:`SceneSetConfig`, shared by the three workflows so that
offline data is collected with the same scenes and randomisation the online
loop trains in.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from navol.config import check, check_choice, check_range
from navol.errors import ConfigError
from navol.nav.clearance_rays import ClearanceRaysConfig
from navol.nav.cost_to_go import CostToGoConfig
from navol.seeds import check_training_seeds
from navol.sim.env import NavEnvConfig
from navol.train.dataset import DEPTH_DTYPES
from navol.train.diagnostics import DiagnosticsConfig
from navol.train.execution_noise import ExecutionNoiseConfig
from navol.train.learner import OFFLINE_OPTIMIZER, ONLINE_OPTIMIZER, LearnerConfig
from navol.train.lr_schedule import LR_SCHEDULES
from navol.train.scene_files import scene_file_paths

__all__ = [
    "SceneSetConfig",
    "OnlineConfig",
    "OfflineConfig",
    "CollectConfig",
    "ONLINE_PRESETS",
    "OFFLINE_PRESETS",
    "COLLECT_PRESETS",
    "online_preset",
    "offline_preset",
    "collect_preset",
]

SCENE_STYLES = ("mixed", "home", "office", "cluttered")


@dataclass(frozen=True)
class SceneSetConfig:
    """The pool of procedural training scenes and how envs are spread over it.

    Scene ``i`` of the pool is generated from seed ``seed + i`` in a style taken
    round-robin from ``style`` (``mixed`` cycles home/office/cluttered). The
    pool is split into disjoint shares per distributed rank; each rank's env
    holds ``scenes_per_env_build`` scenes at a time (one compound asset) and
    draws a new subset from its share every ``rotate_every`` iterations.

    Scene files (``files``: imported real interiors, ``.npz`` from ``navol scenes import`` or any
    format it reads) join the pool beside the procedural scenes: ``file_share`` of every build's
    scenes come from the files, the rest from the procedural scenes (``num_scenes = 0``: files
    only). A file that is a benchmark scene (same content or geometry hash, see
    :mod:`navol.scenes.held_out`) is refused, as reserved seeds are.
    """

    num_scenes: int = 10  # procedural scenes in the training pool (the paper's 1 / 10 / many ablation;
                          # 0 = scene files only)
    style: str = "mixed"  # procedural style of the pool, one of ('mixed', 'home', 'office', 'cluttered')
    seed: int = 0  # seed of pool scene 0 (scene i uses seed + i); must stay below the benchmark's reserved range
    scenes_per_build: int = 4  # scenes loaded into one rank's env at a time (one compound asset)
    rotate_every: int = 0  # draw a new subset of the rank's share every this many iterations (0 = never)
    size: float = 1.0  # procedural size knob passed to the generator (1.0 = default)
    clutter: float = 1.0  # procedural furniture/clutter density passed to the generator (0 = bare rooms, 1 = default)
    files: tuple[str, ...] = ()  # scene files in the pool (.npz or any `navol scenes import` format; comma-separated),
                                 # or a .txt file listing one path per line (relative to the .txt)
    file_share: float = 0.5  # share of every build's scenes drawn from `files` when the pool has both kinds

    def __post_init__(self) -> None:
        check_range(self, "num_scenes", 0)
        check_range(self, "file_share", 0.0, 1.0)
        paths = scene_file_paths(self.files)  # every named file exists (ConfigError naming `files`)
        if self.num_scenes == 0 and not paths:
            raise ConfigError("SceneSetConfig.num_scenes: 0 procedural scenes needs scene files in `files`")
        if paths and self.num_scenes and self.file_share == 0:
            raise ConfigError("SceneSetConfig.file_share: must be > 0 when `files` are given (0 never uses them)")
        check_choice(self, "style", SCENE_STYLES)
        check_range(self, "seed", 0)
        check_range(self, "scenes_per_build", 1)
        check_range(self, "rotate_every", 0)
        check_range(self, "size", 0.0, lo_open=True)
        check_range(self, "clutter", 0.0, 5.0)
        # fail closed: the guard is a plain import below train and bench (navol.seeds)
        check_training_seeds(range(self.seed, self.seed + self.num_scenes),
                             f"{type(self).__name__}.seed (scenes {self.seed}..{self.seed + self.num_scenes - 1})")


@dataclass(frozen=True)
class OnlineConfig:
    """The NavOL online imitation loop: T-step rollouts over N envs, then E epochs of updates.

    Defaults are the ``cpu-small`` preset (one iteration in well under a minute
    on 2 CPU cores); ``paper`` is NavOL's 128 x 256, rho 0.8, 10 epochs,
    batch 2048, lr 1e-5, max grad norm 0.01, lambda 0.1.
    """

    preset: str = "cpu-small"  # preset the other flags modify: 'cpu-small' or 'paper' (recorded in the run name)
    init: str = "scratch"  # 'scratch' or a policy checkpoint directory to start from (e.g. an offline run's)
    seed: int = 0  # master seed: scenes schedule, episodes, rho draws, minibatch order, diffusion noise
    iterations: int = 20  # number of rollout + update iterations
    time_limit_min: float = 0.0  # also stop (with a checkpoint) after the iteration that passes this many
                                 # minutes of the run's training time, resumes included (0 = none)
    time_limit_clock: str = "wall"  # what time_limit_min counts: 'wall' time, or this process's 'cpu' time
                                    # (all threads; the same compute on a shared machine)
    num_envs: int = 16  # parallel envs N per process (rank)
    num_steps: int = 32  # rollout steps T per iteration
    rho: float = 0.8  # probability the policy's trajectory is executed (else the expert's)
    rho_mode: str = "episode"  # draw the policy/expert choice per 'episode' (NavOL code) or per 'step' (paper text)
    rollout_samples: int = 1  # trajectories sampled per env-step in rollout (1 = one sample; >1 = ranked by the critic)
    rollout_sampler: str = "ddpm"  # sampler of rollout actions: 'ddpm' (as trained, NavOL) or 'ddim'
    rollout_steps: int = 0  # denoising steps of rollout actions (0 = the policy's inference default)
    epochs: int = 2  # epochs E over the rollout buffer per update
    batch_size: int = 128  # global minibatch size (split evenly over ranks)
    lr: float = ONLINE_OPTIMIZER.lr  # Adam learning rate
    max_grad_norm: float = ONLINE_OPTIMIZER.max_grad_norm  # gradient-norm clip (0 = no clipping)
    critic_weight: float = ONLINE_OPTIMIZER.critic_weight  # lambda: total loss = actor + lambda * critic
                                                           # (cpu-small 0.01, see navol.train.learner; paper 0.1)
    critic_on_policy: float = 0.5  # fraction of entries whose critic target is the policy's own sampled
                                   # trajectory (safety from the map) instead of the expert's (NavOL: 0)
    keep_rollouts: int = 0  # also train on this many past rollouts (0 = latest rollout only, as NavOL)
    replay_data: str = ""  # offline dataset(s) (`navol data collect`, comma-separated) mixed into every
                           # update, as DAgger aggregates data ('' = off, NavOL: off); frozen encoder only
    replay_fraction: float = 0.5  # fraction of every update minibatch drawn from replay_data
    finetune_encoder: bool = False  # train the visual encoder too (stores observations, re-encodes in the update)
    memory_limit_gb: float = 2.0  # refuse to start if the rollout buffer would exceed this many GB
    checkpoint_every: int = 5  # write a checkpoint every this many iterations (and at the end)
    keep_checkpoints: int = 2  # number of most recent checkpoints kept in the run directory
    policy_preset: str = "cpu-small"  # navol.policy preset of a policy built from scratch
    image_size: int = 0  # override the input size of a policy built from scratch in pixels (0 = preset's)
    device: str = "cpu"  # 'cpu', 'cuda' or 'auto' (cuda when available; under torchrun: cuda:LOCAL_RANK)
    torch_threads: int = 1  # torch intra-op threads per process (0 = torch's default; with the env's
                            # renderer threads on 2 cores, 1 was 5-10x faster than 2 in benchmarks/train.py)
    run_root: str = "runs"  # directory under which run directories are created
    scenes: SceneSetConfig = field(default_factory=SceneSetConfig)  # training scene pool
    # the NavEnv of each rank (camera, robot, MPC, expert, randomisation, terminations); num_envs replaces its num_envs
    env: NavEnvConfig = field(default_factory=NavEnvConfig)
    diag: DiagnosticsConfig = DiagnosticsConfig()  # held-out diagnostics diag/* (open-loop error, goal
                                                   # sensitivity, critic Spearman) and closed-loop validation val/*
                                                   # (SR, SPL, collisions, stuck, critic Spearman on own samples)

    def __post_init__(self) -> None:
        check_range(self, "seed", 0)
        check_range(self, "iterations", 1)
        check_range(self, "time_limit_min", 0.0)
        check_choice(self, "time_limit_clock", ("wall", "cpu"))
        check_range(self, "num_envs", 1)
        check_range(self, "num_steps", 1)
        check_range(self, "rho", 0.0, 1.0)
        check_choice(self, "rho_mode", ("episode", "step"))
        check_range(self, "rollout_samples", 1)
        check_choice(self, "rollout_sampler", ("ddpm", "ddim"))
        check_range(self, "rollout_steps", 0)
        check_range(self, "epochs", 1)
        check_range(self, "batch_size", 1)
        check_range(self, "lr", 0.0, lo_open=True)
        check_range(self, "max_grad_norm", 0.0)
        check_range(self, "critic_weight", 0.0)
        check_range(self, "critic_on_policy", 0.0, 1.0)
        check_range(self, "keep_rollouts", 0)
        check_range(self, "replay_fraction", 0.0, 0.95)
        check(not (self.replay_data and self.finetune_encoder), "OnlineConfig", "replay_data",
              "needs the frozen encoder (replayed samples use tokens cached once); set finetune_encoder false")
        check_range(self, "memory_limit_gb", 0.0, lo_open=True)
        check_range(self, "checkpoint_every", 1)
        check_range(self, "keep_checkpoints", 1)
        check_range(self, "image_size", 0)
        check_range(self, "torch_threads", 0)
        check_choice(self, "device", ("cpu", "cuda", "auto"))

    def learner_config(self) -> LearnerConfig:
        """The online learner's optimiser settings: Adam with this config's lr, clip and lambda."""
        return dataclasses.replace(ONLINE_OPTIMIZER, lr=self.lr, max_grad_norm=self.max_grad_norm,
                                   critic_weight=self.critic_weight)

    @property
    def buffer_entries(self) -> int:
        """Entries the rollout buffer holds per rank: (keep_rollouts + 1) x T x N."""
        return (self.keep_rollouts + 1) * self.num_steps * self.num_envs


@dataclass(frozen=True)
class CollectConfig:
    """Expert data collection for offline pretraining (``navol data collect``)."""

    preset: str = "cpu-small"  # preset the other flags modify: 'cpu-small' or 'paper'
    seed: int = 0  # seed of the episodes and randomisation
    num_envs: int = 16  # parallel envs N
    num_steps: int = 500  # env steps; total samples = num_steps x num_envs
    shard_size: int = 2048  # samples per shard file
    depth_dtype: str = "float32"  # dtype the depth images are stored in: 'float32', or 'float16' (half their
                                  # bytes, a quarter of a sample's; depths under 10 m rounded by at most 3.9 mm)
    segment_steps: int = 32  # steps per segment; scenes.rotate_every counts segments (like online iterations)
    num_negatives: int = 4  # perturbed trajectories per sample, with map-computed safety, for the critic
    perturb_scale: float = 0.6  # strength of the perturbation (1: heading offsets to +-60 deg, drift to +-180 deg)
    torch_threads: int = 1  # torch intra-op threads per process (0 = torch's default; with the env's
                            # renderer threads on 2 cores, 1 was 5-10x faster than 2 in benchmarks/train.py)
    noise: ExecutionNoiseConfig = ExecutionNoiseConfig()  # DART-style heading noise on the executed expert
                                                          # trajectory; labels stay the clean expert's
    scenes: SceneSetConfig = field(default_factory=SceneSetConfig)  # training scene pool
    # the NavEnv (same fields as online training: keep them equal); num_envs replaces its num_envs
    env: NavEnvConfig = field(default_factory=NavEnvConfig)
    rays: ClearanceRaysConfig = ClearanceRaysConfig()  # clearance rays stored with every sample, an auxiliary
                                                       # target (navol train offline --aux-rays); 0 rays = none
    ctg: CostToGoConfig = CostToGoConfig()  # the expert's cost-to-go probes stored with every sample, an auxiliary
                                            # target (navol train offline --aux-ctg); 0 bearings = none

    def __post_init__(self) -> None:
        check_range(self, "seed", 0)
        check_range(self, "num_envs", 1)
        check_range(self, "num_steps", 1)
        check_range(self, "shard_size", 1)
        check_choice(self, "depth_dtype", DEPTH_DTYPES)
        check_range(self, "segment_steps", 1)
        check_range(self, "num_negatives", 0)
        check_range(self, "perturb_scale", 0.0)
        check_range(self, "torch_threads", 0)


@dataclass(frozen=True)
class OfflineConfig:
    """NavDP-style offline pretraining on a collected dataset (``navol train offline``).

    Actor: DDPM noise MSE on the expert trajectory. Critic: safety regression on
    the expert trajectory and on the perturbed negatives the collector stored
    with their map-computed safety (``CollectConfig.num_negatives``), so it
    learns to tell safe from unsafe trajectories.
    """

    preset: str = "cpu-small"  # preset the other flags modify: 'cpu-small' or 'paper'
    data: str = ""  # dataset directory written by `navol data collect` (several: comma-separated)
    init: str = "scratch"  # 'scratch' or a policy checkpoint directory to start from
    seed: int = 0  # seed of initialisation, sampling order and diffusion noise
    steps: int = 2000  # optimizer steps
    time_limit_min: float = 0.0  # also stop (with a checkpoint) after the step that passes this many minutes
                                 # of the run's training time, resumes included (0 = none)
    time_limit_clock: str = "wall"  # what time_limit_min counts: 'wall' time, or this process's 'cpu' time
                                    # (all threads; the same compute on a shared machine)
    batch_size: int = 64  # global minibatch size (split evenly over ranks)
    lr: float = OFFLINE_OPTIMIZER.lr  # AdamW learning rate
    lr_schedule: str = "constant"  # the rate over the run: 'constant', or 'cosine' (annealed to 0 at `steps`
                                   # on a half cosine, diffusion_policy's schedule, without warm-up)
    weight_decay: float = OFFLINE_OPTIMIZER.weight_decay  # AdamW weight decay
    max_grad_norm: float = OFFLINE_OPTIMIZER.max_grad_norm  # gradient-norm clip (0 = no clipping)
    critic_weight: float = OFFLINE_OPTIMIZER.critic_weight  # lambda: total loss = actor + lambda * critic
                                                           # (cpu-small 0.01, see navol.train.learner; paper 0.1)
    critic_every: int = 1  # train the critic on every k-th step only, its loss weighted k times (the same
                           # expected gradient); the other steps skip its forward and backward passes
    checkpoint_every: int = 500  # write a checkpoint every this many steps (and at the end)
    keep_checkpoints: int = 2  # number of most recent checkpoints kept
    log_every: int = 50  # log metrics every this many steps
    policy_preset: str = "cpu-small"  # navol.policy preset of a policy built from scratch
    image_size: int = 0  # override the input size of a policy built from scratch in pixels (0 = preset's)
    memory_size: int = 0  # RGB frames in the memory of a policy built from scratch, current included (0 = preset's)
    memory_stride: int = 0  # control steps between those frames (0 = preset's; 7 at 0.15 s: about 1 s)
    patch: int = 0  # pixels per token side of the RGB and depth encoders of a policy built from scratch:
                    # 2, 4, 8 or 16 (0 = preset's; cpu-small: 16, 4 x 4 tokens of a 64 px image)
    finetune_encoder: bool = True  # train the visual encoder (True for pretraining from scratch)
    data_depth_dtype: str = "float32"  # dtype the dataset's depth images are held in memory as: 'float32', or
                                       # 'float16' (half their memory, a quarter of a sample's; depths under
                                       # 10 m rounded by at most 3.9 mm); the shards are unchanged
    data_mmap: bool = False  # read the dataset's RGB and depth images from its shards on demand, memory-mapped
                             # (nothing loaded up front; runs on one machine share them in the page cache)
    near_weight: float = 1.0  # draw near-obstacle samples (the median depth of their image's central half
                              # under near_depth) this many times as often as the others (1 = uniform)
    near_depth: float = 0.5  # [m] the central depth under which a sample counts as near an obstacle
    ema_power: float = 0.0  # save the exponential moving average of the weights, decay 1 - (1 + step)^-power
                            # up to 0.9999 (diffusion_policy's EMAModel; 0.75 there), not the last step's (0 = off)
    aux_rays: bool = False  # a policy built from scratch also predicts the dataset's clearance rays from its
                            # visual tokens (navol data collect --rays.num-rays R), an auxiliary loss
    aux_ctg: bool = False  # a policy built from scratch also predicts the dataset's cost-to-go probes from its
                           # visual and goal tokens (navol data collect --ctg.num-bearings B), an auxiliary loss
    aux_weight: float = 1.0  # weight of each auxiliary loss in the total (rays: in units of max_range^2;
                             # cost-to-go probes: of their [-1, 1] range)
    device: str = "cpu"  # 'cpu', 'cuda' or 'auto'
    torch_threads: int = 0  # torch intra-op threads per process (0 = torch's default; with the env's
                            # renderer threads on 2 cores, 1 was 5-10x faster than 2 in benchmarks/train.py)
    run_root: str = "runs"  # directory under which run directories are created
    diag: DiagnosticsConfig = DiagnosticsConfig()  # held-out diagnostics diag/* (open-loop error, goal
                                                   # sensitivity, critic Spearman); the val_* fields
                                                   # are used by `navol train online` only

    def __post_init__(self) -> None:
        check_range(self, "seed", 0)
        check_range(self, "steps", 1)
        check_range(self, "time_limit_min", 0.0)
        check_choice(self, "time_limit_clock", ("wall", "cpu"))
        check_range(self, "batch_size", 1)
        check_range(self, "lr", 0.0, lo_open=True)
        check_choice(self, "lr_schedule", LR_SCHEDULES)
        check_range(self, "weight_decay", 0.0)
        check_range(self, "max_grad_norm", 0.0)
        check_range(self, "critic_weight", 0.0)
        check_range(self, "critic_every", 1)
        check_range(self, "checkpoint_every", 1)
        check_range(self, "keep_checkpoints", 1)
        check_range(self, "log_every", 1)
        check_range(self, "image_size", 0)
        check_range(self, "memory_size", 0, 64)
        check_range(self, "memory_stride", 0, 64)
        check(self.patch in (0, 2, 4, 8, 16), "OfflineConfig", "patch", f"must be 0, 2, 4, 8 or 16, got {self.patch}")
        check_range(self, "aux_weight", 0.0)
        check_range(self, "ema_power", 0.0)
        check_range(self, "near_weight", 0.0, lo_open=True)
        check_range(self, "near_depth", 0.0, lo_open=True)
        check_choice(self, "data_depth_dtype", DEPTH_DTYPES)
        check_range(self, "torch_threads", 0)
        check_choice(self, "device", ("cpu", "cuda", "auto"))

    def learner_config(self) -> LearnerConfig:
        """The offline learner's optimiser settings: AdamW with this config's lr, decay, clip and lambdas."""
        return dataclasses.replace(OFFLINE_OPTIMIZER, lr=self.lr, weight_decay=self.weight_decay,
                                   max_grad_norm=self.max_grad_norm, critic_weight=self.critic_weight,
                                   aux_weight=self.aux_weight)


_PAPER_SCENES = SceneSetConfig(num_scenes=50, scenes_per_build=50)

ONLINE_PRESETS: dict[str, OnlineConfig] = {
    "cpu-small": OnlineConfig(),
    "paper": dataclasses.replace(
        OnlineConfig(), preset="paper", num_envs=256, num_steps=128, rho=0.8, rho_mode="episode",
        epochs=10, batch_size=2048, lr=1e-5, max_grad_norm=0.01, critic_weight=0.1, critic_on_policy=0.0,
        memory_limit_gb=24.0, iterations=1000, checkpoint_every=10, policy_preset="paper",
        env=NavEnvConfig.preset("paper"), device="auto", torch_threads=0, scenes=_PAPER_SCENES),
}

COLLECT_PRESETS: dict[str, CollectConfig] = {
    "cpu-small": CollectConfig(),
    "paper": dataclasses.replace(CollectConfig(), preset="paper", num_envs=256, num_steps=2000,
                                 env=NavEnvConfig.preset("paper"), torch_threads=0, scenes=_PAPER_SCENES),
}

OFFLINE_PRESETS: dict[str, OfflineConfig] = {
    "cpu-small": OfflineConfig(),
    "paper": dataclasses.replace(OfflineConfig(), preset="paper", steps=200_000, batch_size=256,
                                 lr=1e-4, critic_weight=0.1, policy_preset="paper", device="auto",
                                 checkpoint_every=5000),
}


def _get(presets: dict, name: str, kind: str):
    if name not in presets:
        raise ConfigError(f"{kind}.preset: unknown preset {name!r}, choose one of {sorted(presets)}")
    return presets[name]


def online_preset(name: str = "cpu-small") -> OnlineConfig:
    """The :class:`OnlineConfig` preset ``name`` (``cpu-small`` or ``paper``)."""
    return _get(ONLINE_PRESETS, name, "OnlineConfig")


def offline_preset(name: str = "cpu-small") -> OfflineConfig:
    """The :class:`OfflineConfig` preset ``name`` (``cpu-small`` or ``paper``)."""
    return _get(OFFLINE_PRESETS, name, "OfflineConfig")


def collect_preset(name: str = "cpu-small") -> CollectConfig:
    """The :class:`CollectConfig` preset ``name`` (``cpu-small`` or ``paper``)."""
    return _get(COLLECT_PRESETS, name, "CollectConfig")
