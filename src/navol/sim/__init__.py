"""Camera, ray-cast renderer, diff-drive robot, batched MPC tracker and the batched NavEnv.

Names are imported lazily (``from navol.sim import NavEnv`` loads only what it needs).
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "Intrinsics": "camera", "CameraConfig": "camera", "intrinsics_preset": "camera", "mount_poses": "camera",
    "Renderer": "renderer", "RendererConfig": "renderer",
    "Lighting": "shading", "LightingConfig": "shading",
    "DiffDriveRobot": "robot", "RobotConfig": "robot", "MapCollider": "robot",
    "MPCTracker": "controller", "MPCConfig": "controller",
    "NavEnv": "env", "NavEnvConfig": "env", "FixedEpisode": "env",
    "RandomizationConfig": "randomization", "TerminationConfig": "termination", "RewardConfig": "termination",
    "Agent": "agent", "ExpertAgent": "agent", "StraightLineAgent": "agent",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"navol.sim.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'navol.sim' has no attribute {name!r}")
