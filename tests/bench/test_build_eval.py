"""Building a tiny benchmark and evaluating agents on it in NavEnv."""

from __future__ import annotations

import numpy as np
import pytest

from navol.bench.baselines import OracleAgent, StraightToGoalAgent
from navol.bench.benchmark import Benchmark
from navol.bench.build import BenchmarkBuildConfig, SceneSource, build_benchmark, difficulty_of, parse_scene_arg
from navol.bench.evaluator import EvalConfig, evaluate
from navol.errors import InputError, SceneError
from navol.scenes import MeshBuilder
from navol.scenes import Level
from tests.conftest import BOX, FLOOR, WALL


def _two_rooms():
    """7 x 4 m: a wall at x = 3.5 with a 1.0 m doorway at y in [0.1, 1.1] (far from the middle)."""
    b = MeshBuilder()
    b.add_box((0, 0, -0.05), (7, 4, 0), FLOOR)
    for lo, hi in (((0, 0, 0), (7, 0.1, 2.5)), ((0, 3.9, 0), (7, 4, 2.5)), ((0, 0, 0), (0.1, 4, 2.5)),
                   ((6.9, 0, 0), (7, 4, 2.5)), ((3.45, 1.1, 0), (3.55, 3.9, 2.5))):
        b.add_box(lo, hi, WALL)
    b.add_box((1.2, 3.0, 0), (1.6, 3.4, 0.7), BOX)
    return b.build([Level("0", 0.0, -0.05, 2.5, (0.0, 0.0, 7.0, 4.0))], {"name": "two-rooms"})


TINY = BenchmarkBuildConfig(name="tiny", episodes_per_scene=4, min_geodesic=2.5, max_geodesic=12.0,
                            medium_keypoints=3, hard_keypoints=4, camera_width=24, camera_height_px=24,
                            max_episode_seconds=40.0, seed=3)


@pytest.fixture(scope="module")
def tiny_bench(tmp_path_factory):
    root = tmp_path_factory.mktemp("bench")
    scene_file = root / "src" / "two-rooms.npz"
    _two_rooms().save(scene_file)
    manifest = build_benchmark([SceneSource("two-rooms", path=str(scene_file))], root / "b", TINY)
    return root / "b", manifest


def test_build_writes_both_layouts_and_difficulties(tiny_bench):
    root, m = tiny_bench
    assert (root / "episodes/navol/two-rooms/sample_4.npy").exists()
    assert np.load(root / "episodes/navdp/two-rooms_start_goal_pairs.npy").shape == (4, 5)
    b = Benchmark(root)
    b.verify_all()
    infos = m.episodes_of("two-rooms")
    counts = [sum(i.difficulty == d for i in infos) for d in ("easy", "medium", "hard")]
    assert tuple(counts) == TINY.bin_counts() == (2, 1, 1)
    for i, (s, g) in zip(infos, zip(b.episodes["two-rooms"].start, b.episodes["two-rooms"].goal)):
        assert i.geodesic_length >= max(i.euclidean_length - 1e-6, 2.5)
        assert i.euclidean_length == pytest.approx(np.hypot(*(g[:2] - s[:2])))
        assert i.difficulty == difficulty_of(i.keypoints, TINY)
    assert m.camera["width"] == 24 and m.agent_radius == 0.25


def test_build_is_deterministic(tiny_bench, tmp_path):
    root, m = tiny_bench
    src = SceneSource("two-rooms", path=str(root.parent / "src" / "two-rooms.npz"))
    again = build_benchmark([src], tmp_path / "b2", TINY)
    assert again.episodes == m.episodes
    a = np.load(root / "episodes/navol/two-rooms/sample_4.npy")
    b = np.load(tmp_path / "b2/episodes/navol/two-rooms/sample_4.npy")
    assert np.array_equal(a, b)


def test_oracle_succeeds_straight_fails_behind_wall_and_records_repeat(tiny_bench):
    root, _ = tiny_bench
    bench = Benchmark(root)
    cfg = EvalConfig(num_envs=3)
    oracle = evaluate(OracleAgent(), bench, cfg)
    assert len(oracle.records) == 4
    assert np.mean([r.success for r in oracle.records]) >= 0.95
    assert all(0.5 < r.spl <= 1.0 for r in oracle.records)
    again = evaluate(OracleAgent(), bench, cfg)
    assert again.records == oracle.records  # identical (wall time aside)
    assert all(a.trajectory == b.trajectory for a, b in zip(again.records, oracle.records))


def test_straight_to_goal_fails_behind_a_wall_oracle_does_not(tmp_path):
    # one hand-made episode straight across the wall (perpendicular: sliding does not help)
    from navol.bench.benchmark import write_benchmark
    from navol.bench.episodes import EpisodeSet
    from navol.bench.manifest import BenchmarkManifest, EpisodeInfo, SceneEntry
    from navol.nav.path import geodesic_distance
    from navol.nav.walkable import WalkableMap

    scene = _two_rooms()
    start, goal = np.array([1.5, 2.5]), np.array([5.5, 2.5])
    L = geodesic_distance(WalkableMap.build(scene, 0, 0.25, 0.8), start, goal)
    assert 5.0 < L < 8.0
    m = BenchmarkManifest("wall", "1", [SceneEntry("two-rooms", scene.content_hash(), path="scenes/two-rooms.npz")],
                          [EpisodeInfo("two-rooms", 0, 4, L, 4.0, "hard")], 0.25, 0.8,
                          camera={"width": 24, "height": 24}, max_episode_seconds=40.0)
    write_benchmark(tmp_path, m, {"two-rooms": EpisodeSet([[1.5, 2.5, 0]], [[5.5, 2.5, 0]], [0.0])},
                    {"two-rooms": scene})
    bench = Benchmark(tmp_path)
    straight = evaluate(StraightToGoalAgent(), bench, EvalConfig(num_envs=1)).records[0]
    assert not straight.success and straight.spl == 0.0
    assert straight.termination == "stuck" and straight.collisions > 0
    assert straight.final_distance > 1.5
    oracle = evaluate(OracleAgent(), bench, EvalConfig(num_envs=1)).records[0]
    assert oracle.success and oracle.spl > 0.8


def test_parse_scene_arg_and_errors():
    s = parse_scene_arg("office:1000007")
    assert s.name == "office-1000007" and s.spec["spec"] == {"style": "office", "seed": 1000007, "size": 1.0}
    assert parse_scene_arg("x/y/room.npz").path == "x/y/room.npz"
    with pytest.raises(InputError, match="STYLE:SEED"):
        parse_scene_arg("garden:3")
    with pytest.raises(InputError, match="unique"):
        build_benchmark([s, s], "/nonexistent", TINY)


def test_eval_rejects_unknown_scene_and_changed_scene(tiny_bench, tmp_path):
    root, _ = tiny_bench
    with pytest.raises(InputError, match="no scenes"):
        evaluate(OracleAgent(), Benchmark(root), EvalConfig(scenes=("nope",)))
    import shutil

    copy = tmp_path / "b"
    shutil.copytree(root, copy)
    bad = _two_rooms()
    bad.metadata["name"] = "changed"
    bad.save(copy / "scenes" / "two-rooms.npz")
    with pytest.raises(SceneError, match="does not match"):
        evaluate(OracleAgent(), Benchmark(copy), EvalConfig(num_envs=2))


def test_moved_episode_fails_eval_and_verify(tiny_bench, tmp_path, capsys):
    """A start moved by 0.25 m is caught by its episode hash; a manifest without hashes fails verify."""
    import json
    import shutil

    from navol.bench.episodes import load_episodes, save_episodes
    from navol.cli import main

    root, _ = tiny_bench
    copy = tmp_path / "b"
    shutil.copytree(root, copy)
    for layout, f in (("navol", copy / "episodes/navol/two-rooms/sample_4.npy"),
                      ("navdp", copy / "episodes/navdp/two-rooms_start_goal_pairs.npy")):
        eps = load_episodes(f, layout)
        eps.start[0, 0] += 0.25
        save_episodes(f, eps, layout)
    for argv in (["bench", "verify", str(copy)],
                 ["bench", "eval", "--agent", "straight", "--benchmark", str(copy), "--out", str(tmp_path / "r")]):
        capsys.readouterr()
        assert main(["-q", *argv]) == 1
        err = capsys.readouterr().err
        assert "episodes_hash" in err and "changed" in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()
    old = tmp_path / "old"
    shutil.copytree(root, old)
    m = json.loads((old / "manifest.json").read_text())
    for s in m["scenes"]:
        del s["episodes_hash"]
    (old / "manifest.json").write_text(json.dumps(m))
    capsys.readouterr()
    assert main(["-q", "bench", "verify", str(old)]) == 1
    err = capsys.readouterr().err
    assert "no episodes_hash" in err and "two-rooms" in err


def test_cli_build_eval_report(tiny_bench, tmp_path, capsys):
    from navol.cli import main

    root, _ = tiny_bench
    scene_file = root.parent / "src" / "two-rooms.npz"
    out = tmp_path / "b"
    assert main(["-q", "bench", "build", "--scenes", str(scene_file), "--episodes", "2", "--out", str(out),
                 "--name", "cli", "--camera-width", "16", "--camera-height-px", "16", "--quotas", "0.5,0.5,0",
                 "--min-geodesic", "2.5", "--max-episode-seconds", "30"]) == 0
    assert "2 episodes" in capsys.readouterr().out
    assert main(["-q", "bench", "verify", str(out)]) == 0
    res = tmp_path / "res"
    assert main(["-q", "bench", "eval", "--agent", "straight", "--benchmark", str(out), "--out", str(res),
                 "--num-envs", "2"]) == 0
    text = capsys.readouterr().out
    assert "mSR" in text and "episodes/min" in text
    assert (res / "straight-to-goal.csv").exists() and (res / "straight-to-goal.json").exists()
    assert main(["-q", "bench", "report", str(res / "straight-to-goal.json"), "--out", str(tmp_path / "rep"),
                 "--benchmark", str(out)]) == 0
    assert "straight-to-goal" in (tmp_path / "rep" / "report.md").read_text()
    # procedural seeds below the reserved range are refused unless asked for
    assert main(["-q", "bench", "build", "--scenes", "home:3", "--episodes", "1", "--out",
                 str(tmp_path / "x")]) == 1


def test_shipped_scene_file_used_when_spec_drifts(tmp_path):
    from navol.bench.benchmark import write_benchmark
    from navol.bench.episodes import EpisodeSet
    from navol.bench.manifest import BenchmarkManifest, EpisodeInfo, SceneEntry

    scene = _two_rooms()
    entry = SceneEntry("g", scene.content_hash(), spec={"v": 1}, path="scenes/g.npz")
    m = BenchmarkManifest("g", "1", [entry], [EpisodeInfo("g", 0, 2, 3.0, 3.0, "easy")], 0.25, 0.8)
    write_benchmark(tmp_path, m, {"g": EpisodeSet([[1, 1, 0]], [[1, 3, 0]], [0.0])}, {"g": scene})
    drifted = Benchmark(tmp_path, regenerate=lambda spec: _two_rooms().with_appearance(
        np.zeros((scene.num_triangles, 3), np.uint8)))
    with pytest.raises(SceneError, match="--scene-source file"):
        drifted.scene("g")
    shipped = Benchmark(tmp_path, regenerate=lambda spec: 1 / 0, scene_source="file")
    assert shipped.scene("g").content_hash() == scene.content_hash()


def test_import_navdp_file_computes_lengths_and_rejects_unreachable(tmp_path):
    from navol.bench.build import import_benchmark

    scene_file = tmp_path / "two-rooms.npz"
    _two_rooms().save(scene_file)
    pairs = tmp_path / "two-rooms_start_goal_pairs.npy"
    np.save(pairs, np.array([[1.0, 2.0, 5.5, 2.5, 0.0], [1.0, 1.0, 3.0, 1.0, 0.3]]))
    m = import_benchmark(SceneSource("two-rooms", path=str(scene_file)), pairs, tmp_path / "b", TINY)
    far, near = m.episodes
    assert far.geodesic_length > far.euclidean_length + 0.5 and far.keypoints >= 3  # around the wall
    assert near.geodesic_length == pytest.approx(2.0, abs=0.05) and near.keypoints == 2
    assert np.array_equal(np.load(tmp_path / "b/episodes/navdp/two-rooms_start_goal_pairs.npy"), np.load(pairs))
    np.save(pairs, np.array([[1.0, 2.0, 1.4, 3.2, 0.0]]))  # goal inside the box
    from navol.errors import PlanningError

    with pytest.raises(PlanningError, match="row 0"):
        import_benchmark(SceneSource("two-rooms", path=str(scene_file)), pairs, tmp_path / "c", TINY)


def test_cli_pipeline_on_a_benchmark(tiny_bench, tmp_path, capsys):
    from navol.cli import main

    root, _ = tiny_bench
    assert main(["-q", "bench", "pipeline", "--benchmark", str(root), "--out", str(tmp_path), "--episodes", "2",
                 "--agents", "straight,oracle", "--num-envs", "2", "--size", "16"]) == 0
    text = capsys.readouterr().out
    assert "oracle: 2 episodes" in text and "report:" in text
    md = (tmp_path / "report" / "report.md").read_text()
    assert "| oracle |" in md and "| straight-to-goal |" in md
    assert (tmp_path / "results" / "oracle.json").exists()
