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
import zlib
from collections import OrderedDict
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import torch

from navol.config import check_choice, check_range
from navol.errors import InputError
from navol.serve.batcher import Pending, PlanBatcher
from navol.serve.navdp_rules import STOP_SCOPES, navdp_select

__all__ = ["ServiceConfig", "PlanInput", "PlanOutput", "PolicyService", "SessionError"]

logger = logging.getLogger(__name__)


class SessionError(InputError):
    """A request does not fit the session's state (not reset, other batch size, bad env id)."""


@dataclass(frozen=True)
class ServiceConfig:
    """Inference defaults of the server; native requests may override sampler, steps and samples."""

    num_samples: int = 0  # trajectories sampled per env, the response's all_trajectory width (NavDP: 16;
                          # 0 = the checkpoint's inference: its num_samples if it ranks them, else 1)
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
    batch_window_ms: float = 5.0  # requests of other sessions arriving within this many ms of the first are
                                  # planned in one batched call (0 = one request at a time, as NavDP's server)
    batch_gather_ms: float = 500.0  # a batch also waits, up to this long after the planner is free
                                    # and while requests keep arriving < 50 ms apart, until every
                                    # session planned in the last 2 s has a request queued
                                    # (closed-loop clients merge into one batch; 0 = the window only)
    max_batch_envs: int = 256  # most envs (all requests of a batch together) in one batched call

    def __post_init__(self) -> None:
        check_range(self, "num_samples", 0, 256)
        check_choice(self, "sampler", ("ddpm", "ddim"))
        check_choice(self, "stop_rule", ("checkpoint", "turn", "stay", "none"))
        check_choice(self, "navdp_stop_scope", STOP_SCOPES)
        check_range(self, "steps", 0, 1000)
        check_range(self, "max_sessions", 1, 10000)
        check_range(self, "max_batch", 1, 4096)
        check_range(self, "torch_threads", 0, 1024)
        check_range(self, "batch_window_ms", 0.0, 1000.0)
        check_range(self, "batch_gather_ms", 0.0, 10000.0)
        check_range(self, "max_batch_envs", 1, 65536)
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
    yaw [rad]) — the settings used, timings_ms {encode, sample, rank, queue} and batch_envs."""

    trajectory: np.ndarray
    candidates: np.ndarray
    values: np.ndarray
    best: np.ndarray
    stopped: np.ndarray
    sampler: str
    steps: int
    num_samples: int
    timings_ms: dict[str, float] = field(default_factory=dict)
    batch_envs: int = 0  # envs planned in the same batched call (all sessions of the batch together)


@dataclass
class _Session:
    batch_size: int
    memory: torch.Tensor | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    generators: dict[int, list[torch.Generator]] = field(default_factory=dict)  # per (env, sample) row, by S


class PolicyService:
    """Serialised, session-aware planning with one :class:`~navol.policy.NavPolicy`."""

    def __init__(self, policy, cfg: ServiceConfig | None = None):
        self.cfg = cfg or ServiceConfig()
        self.policy = policy.eval()
        self.lock = threading.Lock()
        self._sessions: OrderedDict[str, _Session] = OrderedDict()
        self._batcher = (PlanBatcher(self.plan_many, self.cfg.batch_window_ms / 1e3, self.cfg.max_batch_envs,
                                     self.cfg.batch_gather_ms / 1e3) if self.cfg.batch_window_ms > 0 else None)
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
                "image_size": pc.preprocess.image_size, "num_samples": self.cfg.num_samples or self.default_samples,
                "sampler": self.cfg.sampler, "steps": self.default_steps, "max_steps": self.max_steps,
                "samplers": ["ddpm", "ddim"], "stop_threshold": self.cfg.stop_threshold,
                "depth": {"unit": "m", "kind": "z-depth", "invalid": 0.0, "range": [pc.preprocess.depth_min,
                                                                                    pc.preprocess.depth_max]},
                "trajectory": {"frame": "base (x forward, y left, z up)", "units": ["m", "m", "rad"],
                               "cumulative": True}, "sessions": list(self._sessions)}

    @property
    def default_samples(self) -> int:
        """Samples per env when neither the request nor the config says: the checkpoint's inference."""
        inf = self.policy.cfg.inference
        return int(inf.num_samples) if inf.rank else 1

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
        s = int(inp.num_samples or self.cfg.num_samples or self.default_samples)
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
        """Plan for every env of ``inp`` in session ``session_name`` (created if ``create``).

        With ``batch_window_ms > 0``, requests of other sessions that arrive within the window are
        planned in the same batched call (:mod:`navol.serve.batcher`); the result is the one a
        request alone would get (same noise per session, float tolerance).
        """
        b = int(np.shape(inp.rgb)[0]) if np.ndim(inp.rgb) >= 1 else 1
        if self._batcher is not None:
            return self._batcher.submit(session_name, inp, create, b)
        out = self.plan_many([Pending(session_name, inp, create, b)])[0]
        if isinstance(out, BaseException):
            raise out
        return out

    def plan_many(self, requests: list[Pending]) -> list[PlanOutput | BaseException]:
        """Plan several sessions' requests (one per session) in as few batched calls as their
        settings allow; each entry is the request's :class:`PlanOutput` or the error it raised."""
        results: list[Any] = [None] * len(requests)
        with self.lock:
            t0 = time.perf_counter()
            groups: dict[tuple, list] = {}
            for i, r in enumerate(requests):
                try:
                    sess, settings, obs = self._begin(r.session, r.inp, r.create)
                except Exception as e:  # noqa: BLE001 - the request's own error, the others go on
                    results[i] = e
                    continue
                own_seed = i if r.inp.seed is not None else -1  # an explicit seed: planned on its own
                key = (*settings[:3], r.inp.goal_type, own_seed)
                groups.setdefault(key, []).append((i, r, sess, settings, obs))
            for items in groups.values():
                try:
                    outs = self._run_group(items)
                except Exception as e:  # noqa: BLE001
                    outs = [e] * len(items)
                for (i, r, *_), out in zip(items, outs):
                    if isinstance(out, PlanOutput):
                        out.timings_ms["queue"] = (t0 - r.arrived) * 1e3
                        out.batch_envs = int(sum(len(it[4]["rgb"]) for it in items))
                    results[i] = out
        return results

    def _begin(self, session_name: str, inp: PlanInput, create: bool) -> tuple[_Session, tuple, dict[str, Any]]:
        """The request's session (created if ``create``), its settings and its observation dict."""
        b = int(np.shape(inp.rgb)[0]) if np.ndim(inp.rgb) >= 1 else 0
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
        return sess, self._settings(inp, sess), self._obs(inp)

    def _row_generators(self, name: str, sess: _Session, b: int, s: int) -> list[torch.Generator]:
        """The session's sampling generators, one per (env, sample) row: its noise does not depend
        on which other sessions share the batched call."""
        gens = sess.generators.get(s)
        if gens is None or len(gens) != b * s:
            base = np.random.SeedSequence([self.cfg.seed, zlib.crc32(name.encode()), s])
            seeds = base.generate_state(b * s, np.uint64) >> np.uint64(1)
            gens = sess.generators[s] = [torch.Generator().manual_seed(int(x)) for x in seeds]
        return gens

    @torch.no_grad()
    def _run_group(self, items: list) -> list[PlanOutput]:
        """Encode every request with its session's memory in one call (NavPolicy.encode_many), sample
        and rank all of them in one call, select per request."""
        sampler, steps, s, _ = items[0][3]
        pol = self.policy
        t0 = time.perf_counter()
        for _i, r, sess, _settings, _obs in items:  # envs that start a new episode: blank memory rows
            if sess.memory is not None and r.inp.reset is not None and np.any(r.inp.reset):
                pol.memory.buffer = sess.memory
                try:
                    pol.reset(np.flatnonzero(r.inp.reset))
                    sess.memory = pol.memory.buffer
                finally:
                    pol.memory.buffer = None
        tokens, memories = pol.encode_many([it[4] for it in items], [it[2].memory for it in items])
        goals, gens = [], []
        for (_i, r, sess, _settings, obs), tok, mem in zip(items, tokens, memories):
            sess.memory = mem
            goals.append(self._goal_tokens(obs, r.inp, tok.shape[0]))
            gens += self._row_generators(r.session, sess, tok.shape[0], s) if r.inp.seed is None else []
        enc_ms = [(time.perf_counter() - t0) * 1e3] * len(items)  # one call for the group
        seed = items[0][1].inp.seed
        gen = torch.Generator().manual_seed(int(seed)) if seed is not None else gens
        t1 = time.perf_counter()
        tok_all = torch.cat(tokens)
        cand = pol.sample_goal_tokens(tok_all, torch.cat(goals), s, generator=gen, sampler=sampler, steps=steps)
        t2 = time.perf_counter()
        values = pol.critic(tok_all, cand)
        outs, start = [], 0
        for (_i, r, _sess, settings, _obs), tok, ms in zip(items, tokens, enc_ms):
            rows = slice(start, start + tok.shape[0])
            start += tok.shape[0]
            if r.inp.rules == "navdp":  # on NavDP's value scale: the checkpoint's calibration offset added
                shifted = values[rows] + float(pol.cfg.inference.navdp_value_offset)
                sel = navdp_select(cand[rows], shifted, r.inp.goal_type, settings[3], self.cfg.navdp_stop_scope)
            else:
                sel = self._select(cand[rows], values[rows], settings[3])
            traj, c, v, best, stopped = (x.cpu().numpy() for x in sel)
            outs.append(PlanOutput(traj.astype(np.float32), c.astype(np.float32), v.astype(np.float32),
                                   best.astype(np.int64), stopped.astype(bool), sampler, steps, s,
                                   {"encode": ms, "sample": (t2 - t1) * 1e3,
                                    "rank": (time.perf_counter() - t2) * 1e3}))
        return outs

    def _select(self, cand: torch.Tensor, values: torch.Tensor, stop_threshold: float):
        """NavPolicy.plan's selection from critic values: stay rule, argmax, stop rule (turn in place)."""
        pol = self.policy
        rule = pol.cfg.inference.stop_rule if self.cfg.stop_rule == "checkpoint" else self.cfg.stop_rule
        inf = replace(pol.cfg.inference, stop_threshold=stop_threshold, stop_rule=rule)
        n = cand.shape[0]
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
