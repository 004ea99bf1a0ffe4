"""Benchmarks on scene files shaped like real interiors: too small, with pockets, too tall to stack."""

from __future__ import annotations

import numpy as np
import pytest

from navol.bench.baselines import OracleAgent
from navol.bench.benchmark import Benchmark
from navol.bench.build import BenchmarkBuildConfig, SceneSource, build_benchmark
from navol.bench.evaluator import EvalConfig, evaluate
from navol.errors import SceneError
from navol.nav.sampler import island_span
from navol.nav.walkable import WalkableMap
from navol.scenes import Level
from tests.conftest import make_room

TINY = BenchmarkBuildConfig(name="tiny", episodes_per_scene=2, min_geodesic=2.0, max_geodesic=12.0,
                            medium_keypoints=3, hard_keypoints=4, camera_width=16, camera_height_px=16,
                            max_episode_seconds=30.0, seed=1, quotas=(1.0, 0.0, 0.0))


def test_room_too_small_for_the_pairs_is_a_scene_error_naming_the_file(tmp_path):
    path = tmp_path / "closet.npz"
    make_room(size=2.2).save(path)  # free square 1.5 m wide at radius 0.25: diagonal 2.1 m, geodesic < 2.2
    cfg = BenchmarkBuildConfig(**{**TINY.__dict__, "min_geodesic": 2.5})
    with pytest.raises(SceneError, match="too small for the benchmark's pairs") as ei:
        build_benchmark([SceneSource("closet", path=str(path))], tmp_path / "b", cfg)
    assert ei.value.source == str(path) and "min_geodesic 2.5 m" in ei.value.problem
    assert not (tmp_path / "b").exists()


def test_a_pocket_island_does_not_break_the_build(tmp_path):
    # a bedroom with a 2 x 2-cell free pocket in a corner (a goal drawn there used to end in skfmm's
    # "the array phi contains no zero contour")
    p = 0.6
    room = make_room(size=5.0, boxes=[((0.1 + p, 0.1, 0), (1.6, 1.6, 1.0)), ((0.1, 0.1 + p, 0), (0.1 + p, 1.6, 1.0))])
    wmap = WalkableMap.build(room, 0, 0.25, 0.8)
    assert wmap.num_islands == 2 and min(wmap.island_areas()) < 0.02
    assert island_span(wmap) > 4.0
    path = tmp_path / "bedroom.npz"
    room.save(path)
    m = build_benchmark([SceneSource("bedroom", path=str(path))], tmp_path / "b", TINY)
    assert len(m.episodes_of("bedroom")) == 2


def test_a_multi_level_scene_file_is_refused_at_build(tmp_path):
    room = make_room()
    two = room.__class__(room.vertices, room.faces, room.face_material, room.face_colors,
                         np.where(np.arange(room.num_triangles) < 6, 1, 0), room.materials,
                         [room.levels[0], Level("1", 0.0, -0.05, 2.5, room.levels[0].bounds)], {})
    path = tmp_path / "storeys.npz"
    two.save(path)
    with pytest.raises(SceneError, match="has 2 levels") as ei:
        build_benchmark([SceneSource("storeys", path=str(path))], tmp_path / "b", TINY)
    assert ei.value.source == str(path)


def test_a_scene_taller_than_the_stacking_spacing_evaluates(tmp_path):
    # a warehouse 10.1 m tall beside a normal room: the evaluator stacks them (default spacing 10 m)
    files = []
    for name, scene in (("room", make_room()), ("warehouse", make_room(size=7.0, wall_h=10.1))):
        files.append(tmp_path / f"{name}.npz")
        scene.save(files[-1])
    build_benchmark([SceneSource(f.stem, path=str(f)) for f in files], tmp_path / "b", TINY)
    res = evaluate(OracleAgent(), Benchmark(tmp_path / "b"), EvalConfig(num_envs=2))
    assert len(res.records) == 4 and {r.scene for r in res.records} == {"room", "warehouse"}
    assert np.mean([r.success for r in res.records]) >= 0.75
