"""HTTP policy server (NavDP-compatible and native), its clients and the trajectory follower.

Public API (imported on first use; the server needs the ``serve`` extra):
:class:`PolicyService` / :class:`ServiceConfig` (model behind a lock, sessions, timings),
:func:`create_app` / :class:`ServerConfig` / :class:`ServerThread` / :func:`serve`,
:class:`NavDPClient` / :class:`NativeClient` / :class:`ServerError`,
:class:`TrajectoryFollower` / :class:`FollowerConfig`. See docs/serving.md.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "PolicyService": "navol.serve.service", "ServiceConfig": "navol.serve.service",
    "PlanInput": "navol.serve.service", "PlanOutput": "navol.serve.service",
    "create_app": "navol.serve.server", "ServerConfig": "navol.serve.server", "ServerThread": "navol.serve.server",
    "serve": "navol.serve.server",
    "NavDPClient": "navol.serve.client", "NativeClient": "navol.serve.client", "ServerError": "navol.serve.client",
    "TrajectoryFollower": "navol.serve.follower", "FollowerConfig": "navol.serve.follower",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'navol.serve' has no attribute {name!r}")
