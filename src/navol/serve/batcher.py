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

    def __init__(self, plan_many: Callable[[list[Pending]], list[Any]], window_s: float, max_envs: int):
        self.plan_many, self.window_s, self.max_envs = plan_many, float(window_s), int(max_envs)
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
        """Wait for a first request, then for the window; take a batch (one request per session)."""
        with self._cv:
            while not self._queue:
                self._cv.wait()
            deadline = self._queue[0].arrived + self.window_s
            while sum(p.envs for p in self._queue) < self.max_envs:
                left = deadline - time.perf_counter()
                if left <= 0:
                    break
                self._cv.wait(timeout=left)
            batch, seen, envs = [], set(), 0
            for p in list(self._queue):
                if p.session in seen or (batch and envs + p.envs > self.max_envs):
                    continue
                batch.append(p)
                seen.add(p.session)
                envs += p.envs
                self._queue.remove(p)
            return batch

    def _loop(self) -> None:
        while True:
            batch = self._take()
            try:
                results = self.plan_many(batch)
            except BaseException as e:  # noqa: BLE001 - handed to every waiting client, never lost
                results = [e] * len(batch)
            self.batches += 1
            for p, r in zip(batch, results):
                if isinstance(r, BaseException):
                    p.error = r
                else:
                    p.result = r
                p.done.set()
