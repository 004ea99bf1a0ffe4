"""``navol serve``: flags from ServerConfig, the OpenAPI dump, and a real server process on loopback."""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import time

import httpx
import numpy as np

from navol.cli import serve as serve_cli

from .conftest import INTR, frames

RUNNER = ("import sys, argparse; from navol.cli import serve, setup_logging; p = argparse.ArgumentParser(); "
          "serve.register(p.add_subparsers()); a = p.parse_args(sys.argv[1:]); setup_logging(); "
          "sys.exit(a.func(a))")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser()
    serve_cli.register(p.add_subparsers())
    return p


def test_flags_and_openapi(checkpoint_dir, capsys):
    args = _parser().parse_args(["serve", "--checkpoint", checkpoint_dir, "--port", "9999",
                                 "--service.num-samples", "4", "--print-openapi"])
    assert args.func(args) == 0
    api = json.loads(capsys.readouterr().out)
    assert {"/v1/plan", "/navigator_reset", "/pointgoal_step", "/imagegoal_step"} <= set(api["paths"])


def test_serve_process_answers_and_stops(checkpoint_dir):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen([sys.executable, "-c", RUNNER, "serve", "--checkpoint", checkpoint_dir, "--port",
                             str(port), "--service.num-samples", "16"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                if httpx.get(f"{url}/healthz", timeout=1).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            assert proc.poll() is None and time.monotonic() < deadline, proc.stdout.read().decode()[-2000:]
            time.sleep(0.2)
        from navol.serve.client import NavDPClient
        with NavDPClient(url) as client:
            client.reset(INTR.matrix(), 1)
            rgb, depth = frames(1)
            reply = client.pointgoal_step(np.array([[2.0, 0.0]]), rgb, depth)
        assert reply.trajectory.shape == (1, 24, 3) and reply.all_values.shape == (1, 16)
    finally:
        proc.terminate()
        assert proc.wait(timeout=30) in (0, -15), proc.stdout.read().decode()[-2000:]  # our SIGTERM, no crash
