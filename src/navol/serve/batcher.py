"""``PlanBatcher``: requests that arrive together are planned in one batched call.

Clients call :meth:`PlanBatcher.submit` from the server's worker threads and block until their
result is ready. One planning thread takes the first waiting request, keeps collecting for
``window_s`` seconds (or until ``max_envs`` envs are waiting) and hands the whole batch to
``plan_many(requests) -> results`` (:meth:`navol.serve.service.PolicyService.plan_many`). While
a batch is being planned, new requests queue up and form the next batch, so under load the
window costs nothing and the batch grows with the number of clients. A session appears at most
once per batch (its second request waits for the next one: the first one's memory update comes
first). NavDP's Flask server plans one request at a time; ``window_s = 0`` in the service does
the same here.

Closed-loop clients (a robot sends its next frame when its plan arrives) need one more rule:
under load the window alone lets them settle into groups that take turns (while one group is
planned the other is on the wire, and each batch pays the model's fixed cost), so every request
also waits for the other group's batch. With ``gather_s > 0`` a batch also waits until every
session planned in the last ``active_s`` seconds has a request queued, as long as requests keep
arriving (less than ``gap_s`` apart) and for at most ``gather_s`` after the planner became free:
the groups merge into one batch. A single client, or clients that are all queued already, do
not wait at all; clients that send at their own pace cost a batch at most ``gap_s``.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

__all__ = ["PlanBatcher", "Pending"]

logger = logging.getLogger(__name__)


@dataclass
class Pending:
    """One waiting request: ``(session, inp, create)`` for ``plan_many``; its result or error."""

    session: str
    inp: Any
    create: bool
    envs: int
    arrived: float = field(default_factory=time.perf_counter)
    done: threading.Event = field(default_factory=threading.Event)
    result: Any = None
    error: BaseException | None = None


class PlanBatcher:
    """Collects concurrent requests into batches for ``plan_many`` (see the module docstring)."""

    def __init__(self, plan_many: Callable[[list[Pending]], list[Any]], window_s: float, max_envs: int,
                 gather_s: float = 0.0, active_s: float = 2.0, gap_s: float = 0.05):
        self.plan_many, self.window_s, self.max_envs = plan_many, float(window_s), int(max_envs)
        self.gather_s, self.active_s, self.gap_s = float(gather_s), float(active_s), float(gap_s)
        self._active: dict[str, float] = {}  # session -> when its last batch was planned
        self._free_at = time.perf_counter()  # when the planner finished its last batch
        self._queue: list[Pending] = []
        self._cv = threading.Condition()
        self._thread: threading.Thread | None = None
        self.batches = 0  # batches planned so far (for logs and tests)

    def submit(self, session: str, inp: Any, create: bool, envs: int) -> Any:
        """Plan one request with whatever arrives with it; returns its result or raises its error."""
        p = Pending(session, inp, create, max(1, int(envs)))
        with self._cv:
            self._queue.append(p)
            if self._thread is None:
                self._thread = threading.Thread(target=self._loop, name="navol-plan-batcher", daemon=True)
                self._thread.start()
            self._cv.notify_all()
        p.done.wait()
        if p.error is not None:
            raise p.error
        return p.result

    def _take(self) -> list[Pending]:
        """Wait for a first request, then for the window and the active sessions; take a batch
        (one request per session)."""
        with self._cv:
            while not self._queue:
                self._cv.wait()
            self._wait_until(lambda: self._queue[0].arrived + self.window_s, lambda: False)
            now = time.perf_counter()
            expected = {s for s, t in self._active.items() if now - t <= self.active_s}
            self._active = {s: self._active[s] for s in expected}
            if self.gather_s > 0 and expected:
                cap = max(self._free_at, self._queue[0].arrived) + self.gather_s
                self._wait_until(lambda: min(cap, self._queue[-1].arrived + self.gap_s),
                                 lambda: expected <= {p.session for p in self._queue})
            batch, seen, envs = [], set(), 0
            for p in list(self._queue):
                if p.session in seen or (batch and envs + p.envs > self.max_envs):
                    continue
                batch.append(p)
                seen.add(p.session)
                envs += p.envs
                self._queue.remove(p)
            return batch

    def _wait_until(self, deadline: Callable[[], float], enough: Callable[[], bool]) -> None:
        """Wait (holding the condition) until ``deadline()`` (read again after every arrival), a
        full batch, or ``enough()``."""
        while sum(p.envs for p in self._queue) < self.max_envs and not enough():
            left = deadline() - time.perf_counter()
            if left <= 0:
                return
            self._cv.wait(timeout=left)

    def _loop(self) -> None:
        while True:
            batch = self._take()
            try:
                results = self.plan_many(batch)
            except BaseException as e:  # noqa: BLE001 - handed to every waiting client, never lost
                results = [e] * len(batch)
            self.batches += 1
            with self._cv:
                self._free_at = time.perf_counter()
                for p in batch:
                    self._active[p.session] = self._free_at
            for p, r in zip(batch, results):
                if isinstance(r, BaseException):
                    p.error = r
                else:
                    p.result = r
                p.done.set()
