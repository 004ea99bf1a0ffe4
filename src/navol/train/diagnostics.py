"""Training diagnostics on a fixed held-out set: what the policy does, not just its loss.

Logged by ``navol train offline`` and ``navol train online`` every
``DiagnosticsConfig.every`` steps / iterations (namespaced ``diag/*``), computed on
a held-out dataset collected from *training* seeds (``navol data collect`` with
another seed: the benchmark's scenes are never touched):

* ``diag/ade_near`` [m]: mean xy error, one sample vs the expert label, over the
  waypoints within ``near_distance`` of arc length — the part the tracker executes
  (it follows ~0.9 m of the plan); ``diag/ade_all`` [m]: over all K waypoints;
* ``diag/heading_err_near`` [rad]: |heading of the first metre, policy − expert|;
* ``diag/goal_sensitivity`` [rad]: |change of the first-metre heading| when only
  the goal is mirrored (y → −y), over states whose goal is > 0.3 rad off the
  heading: 0 means the executed part ignores the goal;
* ``diag/critic_spearman``: per-state Spearman correlation between critic value
  and true safety of the expert label and the stored perturbed candidates
  (their safety computed on the episode's map at collection), averaged over states.

Closed-loop validation (:func:`closed_loop_validation`) drives the policy in a
NavEnv for one episode per env and reports ``val/success``, ``val/spl``,
``val/collisions``, ``val/stuck`` and ``val/critic_spearman`` (critic vs the
true safety of the policy's *own sampled* candidates, scored on the env's map).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import torch
from scipy.stats import spearmanr

from navol.config import check_range
from navol.errors import InputError
from navol.train.dataset import ExpertDataset
from navol.train.dataset_batcher import DatasetBatcher

__all__ = ["DiagnosticsConfig", "OpenLoopProbe", "first_metre_heading", "near_mask", "mean_spearman",
           "closed_loop_validation"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class DiagnosticsConfig:
    """Held-out diagnostics and closed-loop validation during training."""

    data: str = ""  # held-out dataset (`navol data collect` on training seeds, another --seed) for diag/* ('' = off)
    every: int = 0  # compute diag/* every this many steps (offline) or iterations (online) (0 = only at the end)
    num_states: int = 256  # held-out states used (evenly spaced over the dataset's valid samples)
    near_distance: float = 1.0  # arc length of the executed window for diag/ade_near and the first-metre heading [m]
    val_every: int = 0  # closed-loop validation val/* every this many steps/iterations (0 = off)
    val_envs: int = 16  # validation episodes (one per env, fixed: same seed every time)
    val_seed: int = 424242  # seed of the validation episodes (training scene pool)
    val_max_time: float = 60.0  # time cap of a validation episode [s]
    val_samples: int = 8  # candidates sampled per step in validation (critic ranks them; val/critic_spearman)

    def __post_init__(self) -> None:
        check_range(self, "every", 0)
        check_range(self, "num_states", 1)
        check_range(self, "near_distance", 0.0, lo_open=True)
        check_range(self, "val_every", 0)
        check_range(self, "val_envs", 1)
        check_range(self, "val_max_time", 0.0, lo_open=True)
        check_range(self, "val_samples", 1)


def _arc_length(traj: torch.Tensor) -> torch.Tensor:
    """(..., K, 3) -> (..., K) cumulative xy arc length from the origin [m]."""
    xy = torch.cat([torch.zeros_like(traj[..., :1, :2]), traj[..., :2]], dim=-2)
    return torch.cumsum(torch.diff(xy, dim=-2).norm(dim=-1), dim=-1)


def near_mask(expert: torch.Tensor, distance: float) -> torch.Tensor:
    """(N, K) bool: waypoints of ``expert`` (N, K, 3) within ``distance`` of arc length
    (the first waypoint always counts)."""
    m = _arc_length(expert) <= distance + 1e-6
    m[..., 0] = True
    return m


def first_metre_heading(traj: torch.Tensor, distance: float = 1.0) -> torch.Tensor:
    """(..., K, 3) base-frame trajectories -> (...) heading [rad] of the first waypoint at
    arc length >= ``distance`` (the last waypoint if the trajectory is shorter)."""
    arc = _arc_length(traj)
    idx = torch.clamp((arc < distance).sum(dim=-1), max=traj.shape[-2] - 1)
    p = torch.gather(traj[..., :2], -2, idx[..., None, None].expand(*idx.shape, 1, 2))[..., 0, :]
    return torch.atan2(p[..., 1], p[..., 0])


def _wrap(a: torch.Tensor) -> torch.Tensor:
    return torch.remainder(a + math.pi, 2 * math.pi) - math.pi


def mean_spearman(values: np.ndarray, truth: np.ndarray) -> float:
    """Mean over rows of the Spearman correlation of ``values`` and ``truth`` (both (N, S));
    rows where either is constant are skipped; NaN when none is left."""
    rs = []
    for v, t in zip(np.asarray(values, float), np.asarray(truth, float)):
        if np.ptp(v) > 0 and np.ptp(t) > 0:
            rs.append(spearmanr(v, t).statistic)
    return float(np.mean(rs)) if rs else float("nan")


class OpenLoopProbe:
    """The held-out states of a dataset and the ``diag/*`` metrics of a policy on them."""

    def __init__(self, data: Any, cfg: DiagnosticsConfig, memory_size: int, memory_stride: int = 1):
        self.cfg = cfg
        valid = np.nonzero(data.arrays["valid"])[0]
        if len(valid) == 0:
            raise InputError(f"{data.path}: no valid labels for diagnostics")
        idx = valid[np.linspace(0, len(valid) - 1, min(cfg.num_states, len(valid))).round().astype(int)]
        b = DatasetBatcher(data, memory_size, memory_stride=memory_stride)
        a = data.arrays
        self.frames = torch.as_tensor(b.frames(idx))
        self.depth = torch.as_tensor(np.ascontiguousarray(a["depth"][idx]), dtype=torch.float32)
        self.goal = torch.as_tensor(a["goal"][idx], dtype=torch.float32)
        self.expert = torch.as_tensor(a["expert"][idx], dtype=torch.float32)
        self.cand = self.safety = None
        if "neg_trajs" in a:
            self.cand = torch.cat([self.expert[:, None], torch.as_tensor(a["neg_trajs"][idx])], dim=1)
            self.safety = np.concatenate([a["safety"][idx][:, None], a["neg_safety"][idx]], axis=1)

    @torch.no_grad()
    def evaluate(self, policy: Any, seed: int = 0, critic: bool = True) -> dict[str, float]:
        """``diag/*`` scalars of ``policy`` (eval mode; its RGB memory is not touched);
        ``critic = False`` skips ``diag/critic_spearman`` (policies without a critic)."""
        was = policy.training
        policy.eval()
        tok = torch.cat([policy.encode_sequence(self.frames[i:i + 128], self.depth[i:i + 128])
                         for i in range(0, len(self.goal), 128)])
        d = self.cfg.near_distance

        def sample(goal):
            return policy.sample(tok, goal, 1, generator=torch.Generator().manual_seed(seed))[:, 0]
        pred = sample(self.goal)
        err = (pred[..., :2] - self.expert[..., :2]).norm(dim=-1)
        near = near_mask(self.expert, d)
        h_pred, h_exp = first_metre_heading(pred, d), first_metre_heading(self.expert, d)
        out = {"diag/ade_near": float(err[near].mean()), "diag/ade_all": float(err.mean()),
               "diag/heading_err_near": float(_wrap(h_pred - h_exp).abs().mean())}
        side = torch.atan2(self.goal[:, 1], self.goal[:, 0]).abs() > 0.3
        if side.any():
            mirrored = sample(self.goal * self.goal.new_tensor([1.0, -1.0]))
            change = _wrap(first_metre_heading(mirrored, d) - h_pred).abs()
            out["diag/goal_sensitivity"] = float(change[side].mean())
        if critic and self.cand is not None:
            values = policy.critic(tok, self.cand).numpy()
            out["diag/critic_spearman"] = mean_spearman(values, self.safety)
        policy.train(was)
        return out


@torch.no_grad()
def closed_loop_validation(policy: Any, make_env: Callable[[int], Any], cfg: DiagnosticsConfig,
                           safety_fn: Callable[[Any, np.ndarray], np.ndarray]) -> dict[str, float]:
    """Drive ``policy`` for one episode in each of ``cfg.val_envs`` envs (same episodes every
    call: the env is reset with ``cfg.val_seed``); returns ``val/*`` scalars.

    make_env(num_envs) -> NavEnv (training scene pool, time cap ``cfg.val_max_time``);
    safety_fn(env, trajs (N, S, K, 3)) -> (N, S) true safety on the env's maps. The policy's
    RGB memory is saved and restored, so a rollout in progress is not disturbed.
    """
    n = cfg.val_envs
    env = make_env(n)
    saved = policy.memory.buffer
    was = policy.training
    policy.eval()
    policy.memory.buffer = None
    out_reset = env.reset(seed=cfg.val_seed)
    obs = out_reset[0] if isinstance(out_reset, tuple) else out_reset
    done = np.zeros(n, bool)
    stats = {"success": np.zeros(n), "spl": np.zeros(n), "collisions": np.zeros(n), "stuck": np.zeros(n)}
    rho, gen = [], torch.Generator().manual_seed(cfg.val_seed)
    while not done.all():
        plan = policy.plan(obs, num_samples=cfg.val_samples, generator=gen)
        if cfg.val_samples > 1 and not torch.isnan(plan.values).all():
            live = ~done
            truth = safety_fn(env, plan.candidates.cpu().numpy())
            rho.append(mean_spearman(plan.values.cpu().numpy()[live], truth[live]))
        obs, _r, term, trunc, info = env.step(plan.trajectory.cpu().numpy().astype(np.float32))
        fin = (np.asarray(term, bool) | np.asarray(trunc, bool)) & ~done
        ep = info["episode"]
        for k in ("success", "spl", "collisions"):
            stats[k][fin] = np.asarray(ep[k], float)[fin]
        stats["stuck"][fin] = np.asarray(ep["reason"])[fin] == "stuck"
        done |= fin
        policy.reset(np.nonzero(fin)[0])
    if hasattr(env, "close"):
        env.close()
    policy.memory.buffer = saved
    policy.train(was)
    res = {f"val/{k}": float(v.mean()) for k, v in stats.items()}
    rho = [r for r in rho if not math.isnan(r)]
    if rho:
        res["val/critic_spearman"] = float(np.mean(rho))
    return res


class TrainingDiagnostics:
    """When and what to diagnose in a training run; ``__call__`` returns the scalars due now.

    probe: an :class:`OpenLoopProbe` (None: no ``diag/*``); make_val_env(num_envs) -> NavEnv
    for closed-loop validation (None: no ``val/*``); safety_fn as in
    :func:`closed_loop_validation`.
    """

    def __init__(self, cfg: DiagnosticsConfig, probe: OpenLoopProbe | None = None,
                 make_val_env: Callable[[int], Any] | None = None,
                 safety_fn: Callable[[Any, np.ndarray], np.ndarray] | None = None):
        self.cfg, self.probe, self.make_val_env, self.safety_fn = cfg, probe, make_val_env, safety_fn

    @classmethod
    def from_config(cls, cfg: DiagnosticsConfig, memory_size: int, make_val_env=None, safety_fn=None,
                    memory_stride: int = 1):
        """Open ``cfg.data`` (if set) as the held-out set (frames as a policy with this memory sees them);
        validation needs ``make_val_env``."""
        probe = None
        if cfg.data:
            probe = OpenLoopProbe(ExpertDataset.open(cfg.data), cfg, memory_size, memory_stride)
        return cls(cfg, probe, make_val_env if cfg.val_every else None, safety_fn)

    def __call__(self, policy: Any, step: int, final: bool = False) -> dict[str, float]:
        out: dict[str, float] = {}
        c = self.cfg
        if self.probe is not None and (final or (c.every and step % c.every == 0)):
            out.update(self.probe.evaluate(policy))
        if self.make_val_env is not None and (final or step % c.val_every == 0):
            out.update(closed_loop_validation(policy, self.make_val_env, c, self.safety_fn))
        if out:
            logger.info("step %d: %s", step, ", ".join(f"{k}={v:.3f}" for k, v in sorted(out.items())))
        return out
