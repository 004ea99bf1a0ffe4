"""The validation set benchmarks/navol-val-v1: like the benchmark, on scenes no training config uses."""

from __future__ import annotations

from pathlib import Path

from navol.bench import RESERVED_SEED_MIN
from navol.bench.benchmark import Benchmark

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"


def test_validation_set_mirrors_the_benchmark_on_unused_training_range_seeds():
    val, ref = Benchmark(BENCH / "navol-val-v1"), Benchmark(BENCH / "navol-procedural-v1")
    m, r = val.manifest, ref.manifest
    assert m.name == "navol-val-v1" and len(val.scene_names) == 8 and len(val) == 200
    seeds = [s.spec["spec"]["seed"] for s in m.scenes]
    # below the reserved range; outside the training pool (0-39), the held-out diagnostics set (500-503) and
    # the experiment prior's family (100000-100039)
    assert all(40 <= k < RESERVED_SEED_MIN and not 500 <= k <= 503 and not 100000 <= k < 100040 for k in seeds)
    styles = sorted(s.spec["spec"]["style"] for s in m.scenes)
    assert styles == sorted(s.spec["spec"]["style"] for s in r.scenes)  # the same mix of styles
    for key in ("agent_radius", "agent_height", "camera", "max_episode_seconds", "success_radius", "stop_speed"):
        assert getattr(m, key) == getattr(r, key), key
    build, ref_build = m.planner["build"], r.planner["build"]
    for key in ("quotas", "min_geodesic", "max_geodesic", "medium_keypoints", "hard_keypoints", "clearance_margin",
                "yaw_offset_deg"):
        assert build[key] == ref_build[key], key
    for name in val.scene_names:
        assert len(m.episodes_of(name)) == 25


def test_validation_scenes_regenerate_from_their_specs():
    Benchmark(BENCH / "navol-val-v1").verify_all()
