"""The shipped real-scene benchmark benchmarks/navol-real-v1 is intact, hash-checked and documented."""

from __future__ import annotations

import json
from pathlib import Path

from navol.bench.benchmark import Benchmark

ROOT = Path(__file__).resolve().parents[2] / "benchmarks" / "navol-real-v1"
PROCEDURAL = ROOT.parent / "navol-procedural-v1"
MAX_BYTES = 25 * 2 ** 20  # the budget for the committed scene files


def test_navol_bench_verify_passes_on_the_shipped_real_benchmark(capsys):
    from navol.cli import main

    assert main(["-q", "bench", "verify", str(ROOT)]) == 0
    assert "4 scene files" in capsys.readouterr().out


def test_real_benchmark_matches_the_procedural_agent_camera_and_cap():
    real, proc = Benchmark(ROOT, scene_source="file").manifest, Benchmark(PROCEDURAL).manifest
    assert real.name == "navol-real-v1"
    for k in ("agent_radius", "agent_height", "camera", "success_radius", "stop_speed", "max_episode_seconds"):
        assert getattr(real, k) == getattr(proc, k), k
    keep = ("min_geodesic", "max_geodesic", "medium_keypoints", "hard_keypoints", "quotas", "yaw_offset_deg",
            "clearance_margin")
    assert {k: real.planner["build"][k] for k in keep} == {k: proc.planner["build"][k] for k in keep}
    for part in ("walkable", "sampler"):  # settings added since the procedural build aside (the expert's
        # los_step default became 1.0 cell, outputs re-checked, after navol-procedural-v1 was built)
        common = set(real.planner[part]) & set(proc.planner[part])
        assert {k: real.planner[part][k] for k in common} == {k: proc.planner[part][k] for k in common}, part
    assert all(s.spec is None and s.path == f"scenes/{s.name}.npz" for s in real.scenes)  # files, not specs


def test_every_real_scene_has_its_source_license_and_fits_the_size_budget():
    b = Benchmark(ROOT, scene_source="file")
    sources = json.loads((ROOT / "sources.json").read_text())["scenes"]
    assert sorted(sources) == sorted(b.scene_names) == ["bookstore", "hospital", "small-house", "small-warehouse"]
    for name, src in sources.items():
        assert src["repository"].startswith("https://github.com/aws-robotics/") and len(src["commit"]) == 40
        lic = (ROOT / src["license_file"]).read_text()
        assert src["license"] == "MIT-0" and "Permission is hereby granted, free of charge" in lic
        assert "Amazon.com, Inc. or its affiliates" in lic and "subject to the following conditions" not in lic
        assert len(b.manifest.episodes_of(name)) == len(b.episodes[name]) > 0
    size = sum(p.stat().st_size for p in (ROOT / "scenes").glob("*.npz"))
    assert 0 < size <= MAX_BYTES


def test_training_refuses_the_real_scenes_by_content_and_by_geometry():
    import dataclasses

    import numpy as np
    import pytest

    from navol.errors import ConfigError
    from navol.scenes import Scene
    from navol.scenes.held_out import check_training_scene, held_out_scenes

    held = held_out_scenes([ROOT.parent])
    scene = Scene.load(ROOT / "scenes" / "small-warehouse.npz")
    with pytest.raises(ConfigError, match="navol-real-v1/small-warehouse .same content hash"):
        check_training_scene(scene, "warehouse.npz", held_out=held)
    recoloured = dataclasses.replace(scene, face_colors=np.zeros_like(scene.face_colors))
    with pytest.raises(ConfigError, match="navol-real-v1/small-warehouse .same geometry hash"):
        check_training_scene(recoloured, "warehouse-grey.npz", held_out=held)
