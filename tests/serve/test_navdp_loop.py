"""NavDP's stop threshold on a calibrated checkpoint, and NavDP's wire protocol driving the simulator."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from navol.policy import load_checkpoint
from navol.serve.calibration import CalibrationConfig, navdp_offset
from navol.serve.service import PlanInput, PolicyService, ServiceConfig

from .conftest import frames

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "checkpoints" / "cpu-small-v1"


def test_the_offset_puts_the_threshold_at_the_quantile():
    values = np.linspace(-20.0, -4.0, 1001)
    cfg = CalibrationConfig(quantile=0.05, target=-3.0)
    off = navdp_offset(values, cfg)
    assert np.quantile(values, 0.05) + off == pytest.approx(-3.0)
    assert np.mean(values + off < -3.0) == pytest.approx(0.05, abs=0.002)
    with pytest.raises(ValueError):
        navdp_offset(np.array([np.nan]), cfg)


def test_navdp_routes_apply_the_checkpoints_offset(checkpoint_dir):
    policy, _ = load_checkpoint(checkpoint_dir)
    rgb, depth = frames(2, seed=4)
    goal = np.array([[2.0, 0.5], [1.0, -1.0]], np.float32)
    raw_svc = PolicyService(policy, ServiceConfig(num_samples=4, steps=2, torch_threads=0))
    raw_svc.reset_session("s", 2)
    raw = raw_svc.plan("s", PlanInput(rgb, depth, "point", goal, seed=3, rules="navdp", stop_threshold=-1e9))
    offset = float(5.0 - raw.values.max())  # the batch's best value lands at +5 after the offset
    policy.cfg = dataclasses.replace(policy.cfg, inference=dataclasses.replace(policy.cfg.inference,
                                                                               navdp_value_offset=offset))
    svc = PolicyService(policy, ServiceConfig(num_samples=4, steps=2, torch_threads=0))
    for thr, stops in ((4.9, False), (5.1, True)):  # NavDP's test: the best (offset) value against the threshold
        svc.reset_session("s", 2)
        out = svc.plan("s", PlanInput(rgb, depth, "point", goal, seed=3, rules="navdp", stop_threshold=thr))
        np.testing.assert_allclose(out.values, raw.values + offset, atol=1e-4)
        assert out.stopped.all() == stops
    svc.reset_session("n", 2)  # the native rules see the raw values
    native = svc.plan("n", PlanInput(rgb, depth, "point", goal, seed=3, stop_threshold=-1e9))
    np.testing.assert_allclose(native.values, raw.values, atol=1e-4)


def test_the_shipped_checkpoint_is_calibrated_and_drives_for_navdps_client():
    """A tiny closed loop: NavDP's wire protocol, NavDP's default threshold, the shipped policy moves."""
    from navol.bench.benchmark import Benchmark
    from navol.bench.evaluator import EvalConfig, evaluate
    from navol.serve.client import NavDPClient
    from navol.serve.navdp_agent import NavDPWireAgent
    from navol.serve.server import ServerConfig, ServerThread, create_app
    from navol.sim.camera import Intrinsics

    policy, _ = load_checkpoint(SHIPPED)
    assert policy.cfg.inference.navdp_value_offset > 0  # written by `navol policy calibrate --write`
    bench = Benchmark(ROOT / "benchmarks" / "navol-procedural-v1")
    cam = bench.manifest.camera
    intr = Intrinsics.from_hfov(int(cam["width"]), int(cam["height"]), float(cam["hfov_deg"])).matrix()
    cfg = EvalConfig(num_envs=2, episodes_per_scene=1, scenes=("home-1000001", "office-1000004"), max_seconds=9.0)
    with ServerThread(create_app(PolicyService(policy), ServerConfig(navdp_compat=True))) as st:
        agent = NavDPWireAgent(NavDPClient(st.url), intr)  # stop threshold -3, NavDP's default
        served = evaluate(agent, bench, cfg, name="served")
    assert agent.steps > 10 and len(served.records) == 2
    assert all(r.path_length > 0.5 for r in served.records)  # it drives: no stop plan at every step
