"""Policy-server latency and throughput on loopback with a freshly initialised cpu-small checkpoint.

Measures, over a bounded time per case: latency p50/p95 per request and requests/s
for 1, 8 and 32 concurrent native clients (each its own session), with requests of
different clients planned in one batched call (the default, ``batch_window_ms`` 5) and
one at a time (``batch_window_ms`` 0, as NavDP's server), in the same run; 1 NavDP-protocol
client (JPEG + 16-bit PNG); the error count, the per-stage split the native endpoint
reports (decode / queue / encode / sample / rank), the mean batch, and the in-process
baseline (the same plan without HTTP) for the HTTP overhead ratio.

The native cases run ``navol serve`` in its own process (``--server process``, as deployed; its
clients are this process's threads) or in a thread of this process (``--server thread``).

Run: ``.venv/bin/python benchmarks/serve.py [--duration 12] [--size 96] [--samples 16]
[--clients 1 8 32] [--navdp-clients 1 8] [--gather-ms 500] [--server process]``.
The CPU may be shared with other work: absolute numbers are noisy; compare figures
from one run.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import replace

import numpy as np
import torch

from navol.policy import NavPolicy, load_checkpoint, policy_config, save_checkpoint
from navol.serve.client import NativeClient, NavDPClient, ServerError
from navol.serve.server import ServerConfig, ServerThread, create_app
from navol.serve.service import PlanInput, PolicyService, ServiceConfig
from navol.sim.camera import Intrinsics


def pct(xs, q):
    return float(np.percentile(xs, q)) if xs else float("nan")


def run_clients(n_clients: int, duration: float, make_call) -> dict:
    """Call ``make_call(i)()`` from n threads until the deadline; latencies [ms], errors, stage timings."""
    lat, errors, stages = [], [], []
    lock = threading.Lock()
    start = time.perf_counter()
    deadline = start + duration

    def worker(i):
        call = make_call(i)
        while time.perf_counter() < deadline:
            t0 = time.perf_counter()
            try:
                extra = call()
            except (ServerError, OSError) as e:
                with lock:
                    errors.append(repr(e))
                continue
            dt = (time.perf_counter() - t0) * 1e3
            with lock:
                lat.append(dt)
                if extra:
                    stages.append(extra)

    threads = [threading.Thread(target=worker, args=(i,)) for i in range(n_clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - start
    return {"n": len(lat), "rps": len(lat) / wall, "p50": pct(lat, 50), "p95": pct(lat, 95), "errors": errors,
            "stages": {k: statistics.median(s[k] for s in stages) for k in (stages[0] if stages else {})}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=12.0, help="seconds per case [12]")
    ap.add_argument("--size", type=int, default=96, help="square image side [px] (cpu-96 camera) [96]")
    ap.add_argument("--samples", type=int, default=16, help="trajectories sampled per request [16]")
    ap.add_argument("--clients", type=int, nargs="+", default=[1, 8, 32],
                    help="concurrent native clients [1 8 32]")
    ap.add_argument("--window-ms", type=float, default=5.0, help="batching window of the batched server [5]")
    ap.add_argument("--gather-ms", type=float, default=500.0,
                    help="batched server: longest wait for the other active sessions (batch_gather_ms) [500]")
    ap.add_argument("--navdp-clients", type=int, nargs="+", default=[1],
                    help="concurrent NavDP-protocol clients (sharing NavDP's one navigator) [1]")
    ap.add_argument("--torch-threads", type=int, default=1, help="torch intra-op threads (0 = torch's default) [1]")
    ap.add_argument("--server", choices=("process", "thread"), default="process",
                    help="native cases: `navol serve` in its own process, as deployed (process), or a server "
                         "thread sharing this process and its GIL with the clients (thread) [process]")
    args = ap.parse_args()

    torch.manual_seed(0)
    with tempfile.TemporaryDirectory() as tmp:
        save_checkpoint(f"{tmp}/ckpt", NavPolicy(replace(policy_config("cpu-small"), goal_types=("point", "none"))))
        policy, _ = load_checkpoint(f"{tmp}/ckpt")
        _run(args, policy, f"{tmp}/ckpt")


def _run(args, policy, ckpt: str) -> None:
    service = PolicyService(policy, ServiceConfig(num_samples=args.samples, torch_threads=args.torch_threads,
                                                  batch_window_ms=0.0))
    intr = Intrinsics.from_hfov(args.size, args.size)
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (1, args.size, args.size, 3), dtype=np.uint8)
    depth = rng.uniform(0.3, 4.5, (1, args.size, args.size)).astype(np.float32)
    goal = np.array([[3.0, 1.0]], np.float32)
    print(f"cpu-small ({sum(p.numel() for p in policy.parameters()) / 1e6:.2f} M params), {args.size}x{args.size} "
          f"RGB-D, batch 1, {args.samples} samples, DDPM {service.default_steps} steps, torch threads "
          f"{torch.get_num_threads()}, {args.duration:.0f} s per case, native server in a {args.server}; CPU shared "
          "with other jobs (noisy)")

    # in-process baseline: the same plan without HTTP
    service.reset_session("inproc", 1)
    for _ in range(3):  # warm-up (first calls allocate and pick kernels)
        service.plan("inproc", PlanInput(rgb, depth, "point", goal))
    base = []
    t_end = time.perf_counter() + min(args.duration, 6.0)
    while time.perf_counter() < t_end:
        t0 = time.perf_counter()
        service.plan("inproc", PlanInput(rgb, depth, "point", goal))
        base.append((time.perf_counter() - t0) * 1e3)
    print(f"in-process plan: p50 {pct(base, 50):.1f} ms, p95 {pct(base, 95):.1f} ms ({len(base)} calls)")

    rps: dict[tuple[str, int], float] = {}
    for mode, window in (("one-at-a-time", 0.0), ("batched", args.window_ms)):
        scfg = ServiceConfig(num_samples=args.samples, torch_threads=args.torch_threads, batch_window_ms=window,
                             batch_gather_ms=args.gather_ms, max_sessions=max(args.clients) + 4)
        with _native_server(args.server, policy, ckpt, scfg) as st:
            for n in args.clients:
                r = run_clients(n, args.duration, _native_client(st.url, f"{mode}-{n}", rgb, depth, intr, goal))
                s = r["stages"]
                rps[mode, n] = r["rps"]
                ratio = f", {r['rps'] / rps['one-at-a-time', n]:.2f}x one-at-a-time" if mode == "batched" else ""
                print(f"native {mode:<13} {n:>2} client(s): {r['n']} requests, {r['rps']:.2f} req/s{ratio}, "
                      f"p50 {r['p50']:.1f} ms, p95 {r['p95']:.1f} ms, errors {len(r['errors'])}, "
                      f"mean batch {s.get('batch_envs', 1.0):.1f} envs")
                print("        stage medians [ms]: " + ", ".join(f"{k} {s[k]:.1f}" for k in
                                                                  ("decode", "queue", "encode", "sample", "rank",
                                                                   "total")))

    with ServerThread(create_app(service, ServerConfig())) as st:
        NavDPClient(st.url).reset(intr.matrix(), 1)
        for n in args.navdp_clients:  # NavDP has one navigator: concurrent clients share it, as on NavDP's server
            def make_navdp(i):
                navdp = NavDPClient(st.url)
                return lambda: navdp.pointgoal_step(goal, rgb, depth) and None
            r = run_clients(n, args.duration, make_navdp)
            print(f"navdp   {n} client(s): {r['n']} requests, {r['rps']:.2f} req/s, p50 {r['p50']:.1f} ms, "
                  f"p95 {r['p95']:.1f} ms, errors {len(r['errors'])}")


@contextlib.contextmanager
def _native_server(kind: str, policy, ckpt: str, scfg: ServiceConfig):
    """A server for the native cases: ``navol serve`` in a subprocess (kind 'process') or a
    ServerThread in this process ('thread'); yields an object with ``url``."""
    if kind == "thread":
        with ServerThread(create_app(PolicyService(policy, scfg), ServerConfig())) as st:
            yield st
        return
    with socket.socket() as sock:  # a free port for the subprocess
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    flags = [f"--service.{k.replace('_', '-')}" + f"={v}" for k, v in (
        ("num_samples", scfg.num_samples), ("torch_threads", scfg.torch_threads),
        ("batch_window_ms", scfg.batch_window_ms), ("batch_gather_ms", scfg.batch_gather_ms),
        ("max_sessions", scfg.max_sessions))]
    proc = subprocess.Popen([sys.executable, "-m", "navol.cli", "serve", "--checkpoint", ckpt, "--port", str(port),
                             *flags], env={**os.environ, "OMP_NUM_THREADS": str(scfg.torch_threads or "")
                                           } if scfg.torch_threads else None, stdout=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    try:
        import httpx

        deadline = time.perf_counter() + 120.0
        while True:
            if proc.poll() is not None:
                raise RuntimeError(f"navol serve exited with code {proc.returncode} before it answered")
            try:
                if httpx.get(f"{url}/healthz", timeout=2.0).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.perf_counter() > deadline:
                raise RuntimeError("navol serve did not answer /healthz within 120 s")
            time.sleep(0.2)
        yield type("Server", (), {"url": url})()
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()


def _native_client(url: str, tag: str, rgb, depth, intr, goal):
    """make_call(i) for run_clients: client i has its own session, reset on its first request."""
    def make(i):
        client = NativeClient(url, session=f"bench-{tag}-{i}")
        body = dict(reset=[True])

        def call():
            reply = client.plan(rgb, depth, intr, "point", goal, **body)
            body.pop("reset", None)
            return {**reply.extra["timings_ms"], "batch_envs": float(reply.extra.get("batch_envs", 1))}
        return call
    return make


if __name__ == "__main__":
    main()
