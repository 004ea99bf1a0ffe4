"""``TrainClock``: how long a run has trained, over all its processes — the time its budget counts.

``wall``: wall-clock seconds (perf_counter). ``cpu``: this process's CPU seconds, all its threads
(``time.process_time``): on a shared machine a run only pays for the time it really ran, so two
arms with the same CPU budget get the same compute whatever else the machine was doing. A
checkpoint stores the count (``training_state/state.json → extra.train_seconds``) and a resumed
run continues it (:meth:`TrainClock.restore`).
"""

from __future__ import annotations

import time

__all__ = ["TrainClock", "CLOCKS"]

CLOCKS = ("wall", "cpu")


class TrainClock:
    """Seconds trained so far by a run (this process plus the ones before a resume)."""

    def __init__(self, kind: str = "wall"):
        if kind not in CLOCKS:
            raise ValueError(f"TrainClock: kind must be one of {CLOCKS}, got {kind!r}")
        self.kind = kind
        self._before = 0.0
        self._start = self._now()

    def _now(self) -> float:
        return time.perf_counter() if self.kind == "wall" else time.process_time()

    @property
    def seconds(self) -> float:
        return self._before + self._now() - self._start

    def restore(self, seconds: float) -> None:
        """Continue the count of the run's earlier processes (``seconds`` from its checkpoint)."""
        self._before, self._start = float(seconds), self._now()
