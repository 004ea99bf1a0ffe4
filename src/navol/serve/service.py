"""``PolicyService``: one NavPolicy behind a lock, per-session RGB memory, staged timings.

The HTTP layer (:mod:`navol.serve.server`) decodes requests into a
:class:`PlanInput` and calls :meth:`PolicyService.plan`. Model calls are
serialised by a lock (one model, one memory), so uvicorn's thread pool may
decode requests in parallel while inference runs one at a time.

Sessions: each client session (NavDP's navigator is the session ``"navdp"``;
native clients name theirs) owns the RGB memory of its ``batch_size`` envs.
The policy's :class:`~navol.policy.memory.FrameMemory` buffer is swapped in for
the duration of a call, so sessions never see each other's frames.

Planning is staged to time each part (``encode`` = preprocessing + RGB/depth
encoders + compressor + goal encoder; ``sample`` = the denoising loop; ``rank``
= critic values, NavDP's stay rule, best pick and stop rule). The stages call
NavPolicy's public ``encode``/``goal_features``/``sample``/``critic`` and give
the same result as ``NavPolicy.plan`` (tested).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import torch

from navol.config import check_choice, check_range
from navol.errors import InputError
from navol.serve.navdp_rules import STOP_SCOPES, navdp_select

__all__ = ["ServiceConfig", "PlanInput", "PlanOutput", "PolicyService", "SessionError"]

logger = logging.getLogger(__name__)


class SessionError(InputError):
    """A request does not fit the session's state (not reset, other batch size, bad env id)."""


@dataclass(frozen=True)
class ServiceConfig:
    """Inference defaults of the server; native requests may override sampler, steps and samples."""

    num_samples: int = 16  # trajectories sampled per env (NavDP: 16; the response's all_trajectory width)
    sampler: str = "ddpm"  # default sampler: "ddpm" (as trained) or "ddim"
    steps: int = 0  # default denoising steps (0 = the checkpoint's inference.steps)
    stop_threshold: float = -3.0  # best critic value below this -> turn in place (NavDP: -3; reset may set it)
    stop_rule: str = "checkpoint"  # native endpoint, below the threshold: checkpoint (the
                                   # policy's inference.stop_rule: cpu-small 'none' — its
                                   # critic is not calibrated to NavDP's -3; paper/imported
                                   # NavDP 'turn'), turn (NavDP's server), stay, or none
    max_sessions: int = 32  # native sessions kept (least recently used dropped beyond this)
    max_batch: int = 64  # largest batch of envs in one request
    seed: int = 0  # seed of the server's sampling generator (requests may pass their own)
    torch_threads: int = 1  # torch intra-op threads, process-wide (1: far faster on a shared CPU; 0 = leave)
    navdp_stop_scope: str = "batch"  # NavDP endpoints: stop when the best value of the batch
                                     # (batch, NavDP) or of each env (env) is below the threshold

    def __post_init__(self) -> None:
        check_range(self, "num_samples", 1, 256)
        check_choice(self, "sampler", ("ddpm", "ddim"))
        check_choice(self, "stop_rule", ("checkpoint", "turn", "stay", "none"))
        check_choice(self, "navdp_stop_scope", STOP_SCOPES)
        check_range(self, "steps", 0, 1000)
        check_range(self, "max_sessions", 1, 10000)
        check_range(self, "max_batch", 1, 4096)
        check_range(self, "torch_threads", 0, 1024)
        if not math.isfinite(self.stop_threshold):
            raise InputError("ServiceConfig.stop_threshold: must be finite")


@dataclass
class PlanInput:
    """One decoded request.

    rgb: (B, H, W, 3) uint8; depth: (B, H, W) float32 z-depth [m], 0 = invalid;
    goal_type: "point" | "none" | "image" | "pixel" | "mix"; goal: (B, 2) float32 base-frame
    (x, y) [m] for point and mixed goals, (B, 2) (u, v) [px] for pixel goals, None otherwise;
    image_goal: (B, H, W, 3) uint8 for image and mixed goals ("mix": NavDP's
    ``navdp_step_ip_mixgoal``, goal slots [image, point, image]); reset: (B,) bool, envs whose
    memory is cleared before this frame; sampler/steps/num_samples/stop_threshold/seed:
    overrides (None = the service's default); rules: "navol" (NavPolicy.plan's stay and
    stop rules) or "navdp" (NavDP's, :mod:`navol.serve.navdp_rules`).
    """

    rgb: np.ndarray
    depth: np.ndarray
    goal_type: str
    goal: np.ndarray | None = None
    image_goal: np.ndarray | None = None
    reset: np.ndarray | None = None
    sampler: str | None = None
    steps: int | None = None
    num_samples: int | None = None
    stop_threshold: float | None = None
    seed: int | None = None
    rules: str = "navol"


@dataclass
class PlanOutput:
    """Result of one plan: trajectory (B, K, 3), candidates (B, S, K, 3), values (B, S),
    best (B,) int, stopped (B,) bool — float32/int64/bool numpy, base frame (x [m], y [m],
    yaw [rad]) — the settings used and timings_ms {encode, sample, rank, queue}."""

    trajectory: np.ndarray
    candidates: np.ndarray
    values: np.ndarray
    best: np.ndarray
    stopped: np.ndarray
    sampler: str
    steps: int
    num_samples: int
    timings_ms: dict[str, float] = field(default_factory=dict)


@dataclass
class _Session:
    batch_size: int
    memory: torch.Tensor | None = None
    extra: dict[str, Any] = field(default_factory=dict)


class PolicyService:
    """Serialised, session-aware planning with one :class:`~navol.policy.NavPolicy`."""

    def __init__(self, policy, cfg: ServiceConfig | None = None):
        self.cfg = cfg or ServiceConfig()
        self.policy = policy.eval()
        self.lock = threading.Lock()
        self._sessions: OrderedDict[str, _Session] = OrderedDict()
        self._generator = torch.Generator().manual_seed(self.cfg.seed)
        if self.cfg.torch_threads:
            torch.set_num_threads(self.cfg.torch_threads)

    # -------------------------------------------------------------- info
    @property
    def goal_types(self) -> tuple[str, ...]:
        """Goal types the checkpoint was built with."""
        return tuple(self.policy.goal_encoders.keys())

    @property
    def max_steps(self) -> int:
        return int(self.policy.schedule.num_train_timesteps)

    def info(self) -> dict[str, Any]:
        """JSON-able description: goal types, horizon, defaults, expected units."""
        pc = self.policy.cfg
        return {"goal_types": list(self.goal_types), "horizon": pc.horizon, "memory_size": pc.memory_size,
                "image_size": pc.preprocess.image_size, "num_samples": self.cfg.num_samples,
                "sampler": self.cfg.sampler, "steps": self.default_steps, "max_steps": self.max_steps,
                "samplers": ["ddpm", "ddim"], "stop_threshold": self.cfg.stop_threshold,
                "depth": {"unit": "m", "kind": "z-depth", "invalid": 0.0, "range": [pc.preprocess.depth_min,
                                                                                    pc.preprocess.depth_max]},
                "trajectory": {"frame": "base (x forward, y left, z up)", "units": ["m", "m", "rad"],
                               "cumulative": True}, "sessions": list(self._sessions)}

    @property
    def default_steps(self) -> int:
        return self.cfg.steps or int(self.policy.cfg.inference.steps)

    # -------------------------------------------------------------- sessions
    def reset_session(self, name: str, batch_size: int | None = None, env_ids=None, **extra: Any) -> None:
        """Start (or clear) session ``name``: all envs (env_ids None) or the listed env ids.

        batch_size None keeps the session's current one. ``extra`` (e.g. intrinsics,
        stop_threshold) is stored with the session.
        """
        with self.lock:
            s = self._sessions.get(name)
            if env_ids is None:
                if batch_size is None:
                    if s is None:
                        raise SessionError(f"session: {name!r} does not exist; reset it with a batch_size first")
                    batch_size = s.batch_size
                if not 1 <= int(batch_size) <= self.cfg.max_batch:
                    raise InputError(f"batch_size: must be in [1, {self.cfg.max_batch}], got {batch_size}")
                self._sessions[name] = _Session(int(batch_size), None, {**(s.extra if s else {}), **extra})
                self._sessions.move_to_end(name)
                self._evict()
                return
            if s is None:
                raise SessionError(f"session: {name!r} does not exist; call the full reset first")
            ids = np.atleast_1d(np.asarray(env_ids, dtype=np.int64))
            if ids.size and (ids.min() < 0 or ids.max() >= s.batch_size):
                raise SessionError(f"env_id: {ids.tolist()} out of range for batch_size {s.batch_size}")
            s.extra.update(extra)
            if s.memory is not None and ids.size:
                self.policy.memory.buffer = s.memory
                try:
                    self.policy.reset(ids)
                    s.memory = self.policy.memory.buffer
                finally:
                    self.policy.memory.buffer = None

    def session(self, name: str) -> _Session | None:
        return self._sessions.get(name)

    def _evict(self) -> None:
        while len(self._sessions) > self.cfg.max_sessions:
            old, _ = self._sessions.popitem(last=False)
            logger.info("dropped least recently used session %r", old)

    # -------------------------------------------------------------- planning
    def _settings(self, inp: PlanInput, session: _Session) -> tuple[str, int, int, float]:
        sampler = inp.sampler or self.cfg.sampler
        if sampler not in ("ddpm", "ddim"):
            raise InputError(f"sampler: must be 'ddpm' or 'ddim', got {sampler!r}")
        steps = int(inp.steps or self.default_steps)
        if not 1 <= steps <= self.max_steps:
            raise InputError(f"steps: must be in [1, {self.max_steps}] (the checkpoint's training steps), got {steps}")
        s = int(inp.num_samples or self.cfg.num_samples)
        if not 1 <= s <= 256:
            raise InputError(f"num_samples: must be in [1, 256], got {s}")
        thr = inp.stop_threshold
        thr = float(session.extra.get("stop_threshold", self.cfg.stop_threshold) if thr is None else thr)
        return sampler, steps, s, thr

    def _obs(self, inp: PlanInput) -> dict[str, Any]:
        needs = ("point", "image") if inp.goal_type == "mix" else (inp.goal_type,)
        if not all(g in self.goal_types for g in needs):
            raise InputError(f"goal.type: {inp.goal_type!r} is not served by this checkpoint "
                             f"(it has {list(self.goal_types)})")
        slots = self.policy.cfg.denoiser.goal_slots
        if inp.goal_type == "mix" and slots != 3:
            raise InputError(f"goal.type: a mixed point + image goal needs NavDP's 3 goal slots "
                             f"(image, point, image); this checkpoint has {slots}")
        obs: dict[str, Any] = {"rgb": inp.rgb, "depth": inp.depth}
        if inp.goal_type in ("point", "mix"):
            obs["goal"] = inp.goal
        if inp.goal_type == "pixel":
            obs["pixel_goal"] = inp.goal
        if inp.goal_type in ("image", "mix"):
            obs["image_goal"] = inp.image_goal
        return obs

    def _goal_tokens(self, obs: dict[str, Any], inp: PlanInput, n: int) -> torch.Tensor:
        """(B, d) goal token, or (B, 3, d) for a mixed goal: slots [image, point, image] as NavDP."""
        pol = self.policy
        if inp.goal_type != "mix":
            return pol.goal_token(pol.goal_features(obs, inp.goal_type), n, inp.goal_type)
        point = pol.goal_token(pol.goal_features(obs, "point"), n, "point")
        image = pol.goal_token(pol.goal_features(obs, "image"), n, "image")
        return torch.stack([image, point, image], dim=1)

    def plan(self, session_name: str, inp: PlanInput, create: bool = False) -> PlanOutput:
        """Plan for every env of ``inp`` in session ``session_name`` (created if ``create``)."""
        b = int(np.shape(inp.rgb)[0]) if np.ndim(inp.rgb) >= 1 else 0
        t_wait = time.perf_counter()
        with self.lock:
            t0 = time.perf_counter()
            sess = self._sessions.get(session_name)
            fresh = inp.reset is not None and bool(np.all(inp.reset))
            if create and (sess is None or (sess.batch_size != b and fresh)):
                if not 1 <= b <= self.cfg.max_batch:
                    raise InputError(f"rgb.shape: batch of {b} envs outside [1, {self.cfg.max_batch}]")
                extra = sess.extra if sess is not None else {}
                sess = self._sessions[session_name] = _Session(b, None, dict(extra))
                self._evict()
            if sess is None:
                raise SessionError(f"session: {session_name!r} is not initialised; reset it first")
            self._sessions.move_to_end(session_name)
            if sess.batch_size != b:
                raise SessionError(f"rgb: batch of {b} envs but session {session_name!r} has batch_size "
                                   f"{sess.batch_size}; reset the session (or set reset for every env) "
                                   "to change it")
            settings = self._settings(inp, sess)
            obs = self._obs(inp)
            out = self._run(sess, inp, obs, settings)
            out.timings_ms["queue"] = (t0 - t_wait) * 1e3
            return out

    def _run(self, sess: _Session, inp: PlanInput, obs: dict[str, Any], settings) -> PlanOutput:
        sampler, steps, s, thr = settings
        pol = self.policy
        gen = torch.Generator().manual_seed(int(inp.seed)) if inp.seed is not None else self._generator
        pol.memory.buffer = sess.memory
        if sess.memory is not None and inp.reset is not None and np.any(inp.reset):
            pol.reset(np.flatnonzero(inp.reset))
        try:
            t0 = time.perf_counter()
            tokens = pol.encode(obs)
            goal = self._goal_tokens(obs, inp, tokens.shape[0])
            t1 = time.perf_counter()
            cand = pol.sample_goal_tokens(tokens, goal, s, generator=gen, sampler=sampler, steps=steps)
            t2 = time.perf_counter()
            if inp.rules == "navdp":
                out = navdp_select(cand, pol.critic(tokens, cand), inp.goal_type, thr, self.cfg.navdp_stop_scope)
            else:
                out = self._rank(tokens, cand, thr)
            t3 = time.perf_counter()
            sess.memory = pol.memory.buffer
        finally:
            pol.memory.buffer = None
        traj, cand, values, best, stopped = (x.cpu().numpy() for x in out)
        return PlanOutput(traj.astype(np.float32), cand.astype(np.float32), values.astype(np.float32),
                          best.astype(np.int64), stopped.astype(bool), sampler, steps, s,
                          {"encode": (t1 - t0) * 1e3, "sample": (t2 - t1) * 1e3, "rank": (t3 - t2) * 1e3})

    @torch.no_grad()
    def _rank(self, tokens: torch.Tensor, cand: torch.Tensor, stop_threshold: float):
        """NavPolicy.plan's selection: critic values, stay rule, argmax, stop rule (turn in place)."""
        pol = self.policy
        rule = pol.cfg.inference.stop_rule if self.cfg.stop_rule == "checkpoint" else self.cfg.stop_rule
        inf = replace(pol.cfg.inference, stop_threshold=stop_threshold, stop_rule=rule)
        n = cand.shape[0]
        values = pol.critic(tokens, cand)
        best = values.argmax(dim=1)
        if inf.stay_radius > 0:
            near = cand[:, :, -1, :2].norm(dim=-1) < inf.stay_radius
            cand = torch.where(near[..., None, None], cand * cand.new_tensor([0.0, 0.0, 1.0]), cand)
        traj = cand[torch.arange(n), best]
        stopped = torch.zeros(n, dtype=torch.bool)
        if inf.stop_rule != "none":
            stopped = values.max(dim=1).values < inf.stop_threshold
            stop_traj = pol._stop_trajectory(traj) if inf.stop_rule == "turn" else torch.zeros_like(traj)
            traj = torch.where(stopped[:, None, None], stop_traj, traj)
        return traj, cand, values, best, stopped
