"""``NavDPWireAgent``: a benchmark Agent that plans through a NavDP-protocol server, as NavDP's robots do.

Every step sends the simulator's frames the way NavDP's client does (``/pointgoal_step``: the
envs' RGB stacked vertically as one JPEG, depth x 10000 as one 16-bit PNG, the point goals as
JSON) and executes the ``trajectory`` the server returns; the navigator is reset with NavDP's
default stop threshold (-3, ``eval_pointgoal_wheeled.py``) on the first step and per env when an
episode starts (``/navigator_reset_env``). The only differences from evaluating the checkpoint in
process are those of the wire: JPEG RGB and depth quantised to 0.1 mm (and clipped at 6.5535 m).

``client`` is anything with NavDP's client calls: :class:`navol.serve.client.NavDPClient`, or
:class:`NavDPModuleClient` around NavDP's own ``client_utils`` module (loaded from a NavDP checkout).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from navol.errors import InputError

__all__ = ["NavDPWireAgent", "NavDPModuleClient", "load_navdp_client_module"]

#: NavDP's stop threshold in its point-goal evaluation (eval_pointgoal_wheeled.py)
NAVDP_STOP_THRESHOLD = -3.0


class NavDPModuleClient:
    """NavDP's own client functions (``utils_tasks/client_utils.py``: ``navigator_reset``,
    ``pointgoal_step``), called as NavDP's evaluation calls them, on ``port`` of localhost."""

    def __init__(self, module: Any, port: int):
        self.m, self.port = module, int(port)

    def reset(self, intrinsic: np.ndarray, batch_size: int, stop_threshold: float) -> Any:
        return self.m.navigator_reset(np.asarray(intrinsic), stop_threshold=stop_threshold, batch_size=batch_size,
                                      port=self.port)

    def reset_env(self, env_id: int) -> Any:
        return self.m.navigator_reset(env_id=int(env_id), port=self.port)

    def pointgoal_step(self, goals: np.ndarray, rgb: np.ndarray, depth: np.ndarray) -> np.ndarray:
        traj, _all, _values = self.m.pointgoal_step(goals, rgb, depth[..., None], port=self.port)
        return traj


def load_navdp_client_module(path: str | Path):
    """Import NavDP's ``client_utils.py`` from a NavDP checkout (it is not shipped with NavOL)."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such file (give NavDP's utils_tasks/client_utils.py)")
    spec = importlib.util.spec_from_file_location("navdp_client_utils", p)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    for name in ("navigator_reset", "pointgoal_step"):
        if not hasattr(mod, name):
            raise InputError(f"{p}: not NavDP's client module (no {name})")
    return mod


class NavDPWireAgent:
    """Agent protocol (``reset(env_ids)``, ``act(obs) -> (N, K, 3)``) over a NavDP-protocol server.

    intrinsic: (3, 3) pinhole matrix of the benchmark camera [px]; stop_threshold: sent with
    ``/navigator_reset`` (NavDP's default -3).
    """

    privileged = False

    def __init__(self, client: Any, intrinsic: np.ndarray, stop_threshold: float = NAVDP_STOP_THRESHOLD):
        self.client, self.intrinsic, self.stop_threshold = client, np.asarray(intrinsic, float), float(stop_threshold)
        self.batch: int | None = None
        self.steps = 0

    def reset(self, env_ids: np.ndarray) -> None:
        if self.batch is None:
            return  # the first act resets the whole navigator
        for i in np.atleast_1d(np.asarray(env_ids, dtype=np.int64)):
            self.client.reset_env(int(i))

    def act(self, obs: Mapping[str, Any]) -> np.ndarray:
        rgb, depth = np.asarray(obs["rgb"]), np.asarray(obs["depth"], np.float32)
        if self.batch != rgb.shape[0]:
            self.client.reset(self.intrinsic, rgb.shape[0], self.stop_threshold)
            self.batch = rgb.shape[0]
        traj = self.client.pointgoal_step(np.asarray(obs["goal"], np.float32), rgb, depth)
        self.steps += 1
        traj = np.asarray(getattr(traj, "trajectory", traj), np.float32)
        if traj.shape != (rgb.shape[0], traj.shape[1], 3):
            raise InputError(f"trajectory: the server returned shape {traj.shape} for {rgb.shape[0]} envs")
        return traj
