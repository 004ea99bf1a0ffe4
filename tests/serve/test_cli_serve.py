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


def test_serve_on_a_port_in_use_fails_before_saying_serving(checkpoint_dir):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        proc = subprocess.run([sys.executable, "-m", "navol.cli", "serve", "--checkpoint", checkpoint_dir, "--port",
                               str(port)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=120)
    out = proc.stdout.decode()
    assert proc.returncode == 1, out[-2000:]
    assert "serving on" not in out and f"127.0.0.1:{port}" in out and "Traceback" not in out


def test_every_4xx_has_the_projects_error_format(checkpoint_dir):
    from fastapi.testclient import TestClient

    from navol.policy import load_checkpoint
    from navol.serve.server import ServerConfig, create_app
    from navol.serve.service import PolicyService

    client = TestClient(create_app(PolicyService(load_checkpoint(checkpoint_dir)[0]), ServerConfig()))
    for method, path, kw in (("post", "/v1/plan", {"content": b"not json", "headers": {"content-type": "application/json"}}),
                             ("post", "/v1/plan", {"content": b"[1, 2]", "headers": {"content-type": "application/json"}}),
                             ("get", "/no/such/path", {}), ("get", "/v1/plan", {}),
                             ("post", "/navigator_reset", {"content": b"{{"})):
        r = getattr(client, method)(path, **kw)
        assert 400 <= r.status_code < 500, (path, r.status_code)
        body = r.json()
        assert set(body) == {"error", "field"}, (path, body)
        assert body["field"] in ("body", "path"), (path, body)
