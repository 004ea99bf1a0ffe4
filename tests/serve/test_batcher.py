"""PlanBatcher's batching rules, with a fake planner (no network)."""

import threading
import time

from navol.serve.batcher import PlanBatcher


def make(window_s=0.001, gather_s=0.0, active_s=2.0, gap_s=1.0):
    batches: list[list[str]] = []

    def plan_many(reqs):
        batches.append(sorted(r.session for r in reqs))
        time.sleep(0.02)
        return [r.inp for r in reqs]
    return PlanBatcher(plan_many, window_s, 64, gather_s, active_s, gap_s), batches


def together(b, sessions, delays=None):
    """Submit one request per session from threads, each after its delay [s]; their results."""
    out = {}
    delays = delays or {}

    def client(s):
        time.sleep(delays.get(s, 0.0))
        out[s] = b.submit(s, f"inp-{s}", True, 1)
    threads = [threading.Thread(target=client, args=(s,)) for s in sessions]
    [t.start() for t in threads]
    [t.join() for t in threads]
    return out


def test_gather_merges_a_session_that_comes_back_late():
    b, batches = make(gather_s=5.0)
    together(b, ["a", "b"], {"b": 0.0})  # the first round: whatever batches it forms
    del batches[:]
    out = together(b, ["a", "b"], {"b": 0.3})  # b sends its next frame 0.3 s after a (> the window)
    assert out == {"a": "inp-a", "b": "inp-b"}
    assert batches == [["a", "b"]]  # a waited for b, the other active session


def test_without_gather_the_late_session_gets_its_own_batch():
    b, batches = make(gather_s=0.0)
    together(b, ["a", "b"])
    del batches[:]
    together(b, ["a", "b"], {"b": 0.3})
    assert batches == [["a"], ["b"]]


def test_the_gather_ends_when_requests_stop_arriving():
    b, batches = make(gather_s=30.0, gap_s=0.05)
    together(b, ["a", "b"])
    del batches[:]
    together(b, ["a", "b"], {"b": 0.5})  # nothing arrives for 0.5 s > gap_s: a goes alone
    assert batches == [["a"], ["b"]]


def test_a_lone_client_does_not_wait_for_the_gather():
    b, batches = make(gather_s=30.0)
    t0 = time.perf_counter()
    for _ in range(3):
        assert b.submit("solo", "x", True, 1) == "x"
    assert time.perf_counter() - t0 < 15.0  # had it waited for the gather once, it would take 30 s
    assert batches == [["solo"]] * 3


def test_a_session_that_stopped_sending_is_forgotten_after_active_s():
    b, batches = make(gather_s=30.0, active_s=0.2)
    together(b, ["a", "gone"])
    time.sleep(0.4)  # "gone" sends nothing more
    t0 = time.perf_counter()
    assert b.submit("a", "y", True, 1) == "y"
    assert time.perf_counter() - t0 < 15.0
