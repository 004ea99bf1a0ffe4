"""Agents by name, for ``navol bench eval --agent NAME``.

Names: ``oracle`` (privileged expert, upper bound; ``oracle@max_bearing_deg=100``: its labels
limited as ``ExpertConfig.max_bearing_deg`` does), ``straight`` (straight to
the goal), ``reactive`` (depth cost map + arc search), ``random`` (seeded
arcs), ``policy:CHECKPOINT_DIR`` (a NavOL / imported NavDP policy checkpoint,
evaluated with a seeded sampler; ``policy:DIR@num_samples=1,rank=false`` overrides
fields of the checkpoint's ``InferenceConfig`` — num_samples, sampler, steps, rank,
stop_rule, stop_threshold, stay_radius, max_bearing_deg, noise, consistency — for this evaluation). Baselines are configured from the
benchmark manifest (agent radius and height, camera) so they see what the
benchmark's robot sees.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping

import numpy as np

from navol.bench.baselines import OracleAgent, RandomAgent, RandomAgentConfig, StraightToGoalAgent
from navol.bench.manifest import BenchmarkManifest
from navol.bench.reactive import ReactiveDepthAgent, ReactiveDepthConfig
from navol.errors import InputError

__all__ = ["AGENT_NAMES", "make_agent", "PolicyAgent", "inference_overrides"]

#: Built-in agent names (plus ``policy:DIR``).
AGENT_NAMES = ("oracle", "straight", "reactive", "random")


_OVERRIDABLE = {"num_samples": int, "sampler": str, "steps": int, "rank": None, "stop_rule": str,
                "stop_threshold": float, "stay_radius": float, "max_bearing_deg": float,
                "noise": str, "consistency": float}


class PolicyAgent:
    """A NavPolicy (or anything with ``plan(obs, generator=...)`` and ``reset``) as an Agent.

    Sampling noise comes from a ``torch.Generator`` seeded with ``seed`` so a
    run is repeatable on CPU. ``reset(env_ids)`` clears the policy's
    per-env frame memory. ``overrides``: ``InferenceConfig`` fields (those of
    ``policy:DIR@...``) passed to every ``plan`` call; :attr:`settings` is what
    is used, recorded in the evaluation's result files.
    """

    def __init__(self, policy, seed: int = 0, name: str = "policy", **overrides: Any):
        import torch

        bad = sorted(set(overrides) - set(_OVERRIDABLE))
        if bad:
            raise InputError(f"PolicyAgent: unknown sampler settings {bad}; known: {sorted(_OVERRIDABLE)}")
        self.policy = policy
        self.name = name
        self.seed = int(seed)
        self.generator = torch.Generator().manual_seed(self.seed)
        self._overrides = dict(overrides)
        self._inference()  # checks the overrides against the policy's InferenceConfig

    def _inference(self):
        inf = getattr(getattr(self.policy, "cfg", None), "inference", None)
        return None if inf is None else dataclasses.replace(inf, **self._overrides)

    @property
    def settings(self) -> dict[str, Any]:
        """The sampler settings in use: samples (S actually drawn), sampler, steps, rank,
        stop_rule and the seed (only the overrides and the seed for policies without a
        ``cfg.inference``)."""
        inf = self._inference()
        if inf is None:
            return {**self._overrides, "seed": self.seed}
        samples = int(self._overrides.get("num_samples") or inf.draws)  # plan's rule
        out = {"samples": samples, "sampler": inf.sampler, "steps": int(inf.steps), "rank": bool(inf.rank),
               "stop_rule": inf.stop_rule, "seed": self.seed}
        if inf.max_bearing_deg < 180.0:  # recorded only when plans are limited (earlier records stay equal)
            out["max_bearing_deg"] = float(inf.max_bearing_deg)
        if inf.noise != "fresh":  # likewise: recorded only when plans keep their episode's noise
            out["noise"] = inf.noise
        if inf.consistency > 0:
            out["consistency"] = float(inf.consistency)
        return out

    def reset(self, env_ids: np.ndarray) -> None:
        """Clear the memory of envs ``env_ids``."""
        if hasattr(self.policy, "reset"):
            self.policy.reset(np.asarray(env_ids, dtype=np.int64))

    def act(self, obs: Mapping[str, Any]) -> np.ndarray:
        """(N, K, 3) float32 base-frame trajectories from the policy."""
        import torch

        with torch.no_grad():
            out = self.policy.plan(obs, generator=self.generator, **self._overrides)
        return out.trajectory.cpu().numpy().astype(np.float32)

    def act_envs(self, obs: Mapping[str, Any], env_ids: np.ndarray) -> np.ndarray:
        """(M, K, 3) trajectories for the M envs ``env_ids`` only (``obs`` holds their rows);
        the evaluator calls this once some envs have no episode left to run."""
        import torch

        with torch.no_grad():
            out = self.policy.plan(obs, generator=self.generator, env_ids=np.asarray(env_ids, np.int64),
                                   **self._overrides)
        return out.trajectory.cpu().numpy().astype(np.float32)


def inference_overrides(inf, opts: str):
    """``InferenceConfig`` ``inf`` with ``key=value,...`` from a ``policy:DIR@...`` spec applied."""
    from navol.errors import ConfigError
    changes: dict[str, Any] = {}
    for item in opts.split(","):
        key, eq, val = item.partition("=")
        key = key.strip()
        if not eq or key not in _OVERRIDABLE:
            raise InputError(f"policy agent option {item!r}: expected KEY=VALUE with KEY one of "
                             f"{sorted(_OVERRIDABLE)}")
        if _OVERRIDABLE[key] is None:
            if val.lower() not in ("true", "false", "1", "0"):
                raise InputError(f"policy agent option {key}: expected true/false, got {val!r}")
            changes[key] = val.lower() in ("true", "1")
        else:
            try:
                changes[key] = _OVERRIDABLE[key](val)
            except ValueError:
                raise InputError(f"policy agent option {key}: bad value {val!r}") from None
    try:
        return dataclasses.replace(inf, **changes)
    except ConfigError as e:
        raise InputError(f"policy agent options {opts!r}: {e}") from None


def make_agent(spec: str, manifest: BenchmarkManifest, seed: int = 0):
    """The agent named ``spec`` configured for ``manifest`` (see the module docstring)."""
    cam = manifest.camera
    if spec == "oracle":
        return OracleAgent()
    if spec.startswith("oracle@"):
        key, eq, val = spec.split("@", 1)[1].partition("=")
        if key.strip() != "max_bearing_deg" or not eq:
            raise InputError(f"oracle agent option {spec.split('@', 1)[1]!r}: expected max_bearing_deg=DEG")
        try:
            deg = float(val)
        except ValueError:
            raise InputError(f"oracle agent option max_bearing_deg: bad value {val!r}") from None
        return OracleAgent(deg)
    if spec == "straight":
        return StraightToGoalAgent()
    if spec == "random":
        return RandomAgent(RandomAgentConfig(seed=seed))
    if spec == "reactive":
        return ReactiveDepthAgent(ReactiveDepthConfig(
            hfov_deg=float(cam.get("hfov_deg", 67.78)), camera_height=float(cam.get("mount_height", 0.3)),
            camera_pitch_deg=float(cam.get("pitch_deg", 0.0)), agent_radius=manifest.agent_radius,
            agent_height=manifest.agent_height))
    if spec.startswith("policy:"):
        from navol.policy.checkpoint import load_checkpoint

        path, _, opts = spec.split(":", 1)[1].partition("@")
        policy, _ = load_checkpoint(path)
        if opts:
            policy.cfg = dataclasses.replace(policy.cfg, inference=inference_overrides(policy.cfg.inference, opts))
        policy.eval()
        suffix = f"@{opts}" if opts else ""
        return PolicyAgent(policy, seed, name=f"policy:{path.rstrip('/').split('/')[-1]}{suffix}")
    raise InputError(f"unknown agent {spec!r}; choose one of {AGENT_NAMES} or policy:CHECKPOINT_DIR")

