"""The NavDP-style diffusion policy with critic: parts, presets, sampling, checkpoints.

Public API: :class:`NavPolicy`, :class:`NavPolicyConfig`, :func:`policy_config`
(presets ``cpu-small``, ``paper``, ``paper-16``), :func:`save_checkpoint`,
:func:`load_checkpoint`, :class:`TrainingState`, :func:`trajectory_to_target`,
:func:`target_to_trajectory`. Heavy submodules are imported on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "NavPolicy": "navol.policy.policy", "NavPolicyConfig": "navol.policy.policy",
    "InferenceConfig": "navol.policy.policy", "LossConfig": "navol.policy.policy",
    "PlanResult": "navol.policy.policy",
    "policy_config": "navol.policy.presets", "PRESETS": "navol.policy.presets",
    "save_checkpoint": "navol.policy.checkpoint", "load_checkpoint": "navol.policy.checkpoint",
    "TrainingState": "navol.policy.checkpoint",
    "trajectory_to_target": "navol.policy.trajectory", "target_to_trajectory": "navol.policy.trajectory",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'navol.policy' has no attribute {name!r}")
