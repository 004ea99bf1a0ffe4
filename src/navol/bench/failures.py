"""Why a failed episode failed: its last seconds, classified (pure functions).

An episode ends ``stuck`` when the robot moved less than the stuck distance over the stuck
window (NavDP's and NavOL's evaluation rule, :mod:`navol.sim.termination`). Standing still can
mean four different things, which call for different fixes:

* ``pressed`` — against an obstacle: a share of the window's moves were blocked, or the robot
  ended within a few centimetres of contact (its footprint touching the walkable map's
  boundary);
* ``oscillating`` — turning back and forth: the heading changed by a large total angle but
  mostly cancelled out (more than half of it reversed);
* ``turning`` — turning in place one way: a large, mostly one-signed heading change that never
  became motion;
* ``stopped`` — standing in free space: neither blocked nor turning (a plan that stops short,
  or the stop rule firing away from the goal).

``timeout`` failures keep their own label; successes get ``""``. :func:`classify_failure`
works on the arrays of the final window that :class:`FailureWindow` keeps during an
evaluation. Angles: radians internally, degrees in the config.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from navol.config import check_range
from navol.errors import InputError

__all__ = ["FAILURE_MODES", "FAILURE_CAUSES", "FailureConfig", "FailureWindow", "classify_failure", "count_failures",
           "collision_cells", "failure_cells", "window_stats"]

#: Failure labels of stuck episodes, in the order they are tested.
FAILURE_MODES = ("pressed", "oscillating", "turning", "stopped")
#: Every cause a failed episode can carry, in the order tables list them.
FAILURE_CAUSES = FAILURE_MODES + ("timeout",)


@dataclass(frozen=True)
class FailureConfig:
    """Thresholds of :func:`classify_failure`."""

    window: int = 30  # steps before the end that are classified (the benchmark's stuck window)
    pressed_blocked: float = 0.2  # pressed: at least this share of the window's moves were blocked, ...
    pressed_margin: float = 0.03  # ... or the final clearance is within this of the agent radius [m]
    turn_deg: float = 45.0  # turning / oscillating: the window's total heading change reaches this [deg]
    reversal_share: float = 0.5  # oscillating: more than this share of the total turn cancelled out

    def __post_init__(self) -> None:
        check_range(self, "window", 2)
        check_range(self, "pressed_blocked", 0.0, 1.0, lo_open=True)
        check_range(self, "pressed_margin", 0.0)
        check_range(self, "turn_deg", 0.0, lo_open=True)
        check_range(self, "reversal_share", 0.0, 1.0, lo_open=True, hi_open=True)


def window_stats(yaw: np.ndarray, blocked: np.ndarray) -> dict[str, float]:
    """Heading and contact statistics of a final window.

    yaw: (W,) float heading [rad] at each step of the window (world frame); blocked: (W - 1,)
    bool, whether the move into step i + 1 was blocked. Returns ``total_turn`` (sum of |dyaw|)
    and ``net_turn`` (|sum of dyaw|) [rad], and ``blocked_share`` in [0, 1].
    """
    yaw = np.asarray(yaw, np.float64)
    d = np.angle(np.exp(1j * np.diff(yaw))) if len(yaw) > 1 else np.zeros(0)
    b = np.asarray(blocked, bool)
    return {"total_turn": float(np.abs(d).sum()), "net_turn": float(abs(d.sum())),
            "blocked_share": float(b.mean()) if b.size else 0.0}


def classify_failure(termination: str, success: bool, yaw: np.ndarray, blocked: np.ndarray,
                     clearance: float, agent_radius: float, cfg: FailureConfig = FailureConfig()) -> str:
    """The failure label of one episode (see the module docstring).

    termination: the episode's end (``arrive``, ``stuck``, ``timeout``); success: whether it
    succeeded; yaw, blocked: its final window (:func:`window_stats`); clearance: distance [m]
    from the final position to the nearest non-walkable cell (the walkable map's clearance);
    agent_radius: the robot's radius [m]. Returns ``""`` for a success, ``"timeout"`` for a
    timeout, else one of :data:`FAILURE_MODES`.
    """
    if success:
        return ""
    if termination == "timeout":
        return "timeout"
    s = window_stats(yaw, blocked)
    if s["blocked_share"] >= cfg.pressed_blocked or clearance <= agent_radius + cfg.pressed_margin:
        return "pressed"
    if s["total_turn"] >= np.deg2rad(cfg.turn_deg):
        reversed_share = 1.0 - s["net_turn"] / s["total_turn"]
        return "oscillating" if reversed_share > cfg.reversal_share else "turning"
    return "stopped"


def count_failures(labels) -> dict[str, int]:
    """Failures by cause: ``labels`` are the ``failure`` labels of episodes; ``""`` (a success, or a
    failure in records written before failures were classified) is not counted. Returns
    ``{cause: count}`` for every cause of :data:`FAILURE_CAUSES`, in that order."""
    labels = [x for x in labels if x]
    unknown = sorted(set(labels) - set(FAILURE_CAUSES))
    if unknown:
        raise InputError(f"unknown failure labels {unknown}; expected {FAILURE_CAUSES}")
    return {c: labels.count(c) for c in FAILURE_CAUSES}


def failure_cells(records) -> list[str] | None:
    """The cells of one row of a failure table: the number of failures of ``records`` (objects with
    ``success`` and ``failure``, e.g. :class:`navol.bench.records.EpisodeRecord`), then the count of each
    cause of :data:`FAILURE_CAUSES` with its share of the failures (``"12 (40 %)"``). None where the
    failures carry no labels (records written before failures were classified)."""
    fails = [x.failure for x in records if not x.success]
    if fails and all(f == "" for f in fails):
        return None
    counts = count_failures(fails)
    return [str(len(fails))] + [f"{c} ({100 * c / len(fails):.0f} %)" if fails else "0" for c in counts.values()]


def collision_cells(records) -> list[str]:
    """The cells of one row of a "where the colliding steps are" table for ``records`` (objects with
    ``success``, ``failure`` and ``collisions``, the episode's colliding steps): colliding steps per
    episode over all episodes, over the successes and over the failures; the failures' share of all
    colliding steps; colliding steps per pressed failure (``"–"`` where the failures carry no labels or
    none is pressed). Means to 2 decimals, the share in %; ``"–"`` for an empty group."""
    def mean(xs):
        return f"{np.mean(xs):.2f}" if xs else "–"
    coll = [float(x.collisions) for x in records]
    wins = [float(x.collisions) for x in records if x.success]
    fails = [float(x.collisions) for x in records if not x.success]
    pressed = [float(x.collisions) for x in records if not x.success and x.failure == "pressed"]
    share = f"{100 * sum(fails) / sum(coll):.0f} %" if sum(coll) > 0 else "–"
    return [mean(coll), mean(wins), mean(fails), share, mean(pressed)]


class FailureWindow:
    """The last ``window`` headings and blocked flags of each of N envs, during an evaluation.

    ``start(e, yaw)`` at an episode's first state; ``push(e, yaw, blocked)`` after every step
    (``blocked``: the step's move was blocked); :meth:`arrays` gives the window of env ``e``.
    """

    def __init__(self, num_envs: int, cfg: FailureConfig = FailureConfig()):
        self.cfg = cfg
        self._yaw = [deque(maxlen=cfg.window) for _ in range(num_envs)]
        self._blocked = [deque(maxlen=cfg.window - 1) for _ in range(num_envs)]

    def start(self, env: int, yaw: float) -> None:
        self._yaw[env].clear()
        self._blocked[env].clear()
        self._yaw[env].append(float(yaw))

    def push(self, env: int, yaw: float, blocked: bool) -> None:
        self._yaw[env].append(float(yaw))
        self._blocked[env].append(bool(blocked))

    def arrays(self, env: int) -> tuple[np.ndarray, np.ndarray]:
        """(W,) float64 headings [rad] and (W - 1,) bool blocked flags of env ``env``'s window."""
        return np.array(self._yaw[env], np.float64), np.array(self._blocked[env], bool)
