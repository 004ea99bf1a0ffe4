"""Episode files (both layouts), the manifest and the benchmark directory."""

from __future__ import annotations

import json

import numpy as np
import pytest

from navol.bench.benchmark import Benchmark, write_benchmark
from navol.bench.episodes import EpisodeSet, load_episodes, save_episodes
from navol.bench.manifest import BenchmarkManifest, EpisodeInfo, SceneEntry
from navol.errors import InputError, SceneError
from tests.conftest import make_room


def _episodes(n: int = 5, seed: int = 0, z: float = 0.0) -> EpisodeSet:
    rng = np.random.default_rng(seed)
    start = np.c_[rng.uniform(0.5, 5.5, (n, 2)), np.full(n, z)]
    goal = np.c_[rng.uniform(0.5, 5.5, (n, 2)), np.full(n, z)]
    return EpisodeSet(start, goal, rng.uniform(-np.pi, np.pi, n))


def test_navol_layout_round_trip_bit_exact(tmp_path):
    eps = _episodes(z=1.25)
    p = save_episodes(tmp_path / "s" / "sample_5.npy", eps, "navol")
    raw = np.load(p)
    assert raw.shape == (5, 7) and raw.dtype == np.float64
    np.testing.assert_array_equal(raw[:, 6], eps.yaw)
    back = load_episodes(p)
    assert np.array_equal(back.to_array("navol"), eps.to_array("navol"))


def test_navdp_layout_round_trip_and_column_order(tmp_path):
    eps = _episodes()
    p = save_episodes(tmp_path / "room_start_goal_pairs.npy", eps, "navdp")
    raw = np.load(p)
    assert raw.shape == (5, 5)
    np.testing.assert_array_equal(raw[:, 0], eps.start[:, 0])
    np.testing.assert_array_equal(raw[:, 2], eps.goal[:, 0])
    np.testing.assert_array_equal(raw[:, 4], eps.yaw)
    back = load_episodes(p, floor_z=2.0)
    assert np.array_equal(back.to_array("navdp"), raw)
    assert (back.start[:, 2] == 2.0).all() and (back.goal[:, 2] == 2.0).all()


def test_import_existing_files_detects_layout(tmp_path):
    # files as the anchors write them: plain np.save of float64 arrays
    a7 = np.array([[1.0, 2.0, 0.0, 4.0, 5.0, 0.0, 0.5]])
    a5 = np.array([[1.0, 2.0, 4.0, 5.0, 0.5]])
    np.save(tmp_path / "sample_1.npy", a7)
    np.save(tmp_path / "x.npy", a5)
    e7, e5 = load_episodes(tmp_path / "sample_1.npy"), load_episodes(tmp_path / "x.npy")
    assert np.array_equal(e7.to_array("navdp"), e5.to_array("navdp"))


@pytest.mark.parametrize("arr, match", [
    (np.zeros((3, 6)), r"shape \(3, 6\)"),
    (np.zeros(7), r"shape \(7,\)"),
    (np.array([[0, 0, 0, 1, 1, 0, np.nan]]), "NaN"),
    (np.array([["a"] * 5]), "numeric"),
    (np.zeros((0, 7)), "no episodes"),
])
def test_bad_episode_files_name_the_file(tmp_path, arr, match):
    p = tmp_path / "bad.npy"
    np.save(p, arr)
    with pytest.raises(InputError, match=match) as ei:
        load_episodes(p)
    assert str(p) in str(ei.value)


def test_layout_mismatch_and_unreadable(tmp_path):
    p = tmp_path / "house_start_goal_pairs.npy"
    np.save(p, np.zeros((2, 7)))
    with pytest.raises(InputError, match="navdp layout"):
        load_episodes(p)
    q = tmp_path / "junk.npy"
    q.write_bytes(b"not numpy")
    with pytest.raises(InputError, match="junk.npy"):
        load_episodes(q)
    with pytest.raises(InputError, match="does not exist"):
        load_episodes(tmp_path / "missing.npy")


def _manifest(scene_hash: str, n: int = 5) -> BenchmarkManifest:
    entry = SceneEntry("room", scene_hash, path="scenes/room.npz")
    infos = [EpisodeInfo("room", i, 5, 4.0 + i, 3.0, "easy") for i in range(n)]
    return BenchmarkManifest("tiny", "1", [entry], infos, agent_radius=0.25, agent_height=0.5,
                             camera={"width": 64}, planner={"version": "test"}, seeds={"episodes": 3})


def test_manifest_json_round_trip(tmp_path):
    m = _manifest("a" * 64)
    m.save(tmp_path)
    back = BenchmarkManifest.load(tmp_path)
    assert back == m
    data = json.loads((tmp_path / "manifest.json").read_text())
    data["extra"] = 1
    (tmp_path / "manifest.json").write_text(json.dumps(data))
    with pytest.raises(InputError, match="unknown manifest fields"):
        BenchmarkManifest.load(tmp_path)


def test_manifest_rejects_inconsistent_content():
    with pytest.raises(InputError, match="unknown scene"):
        BenchmarkManifest("x", "1", [SceneEntry("a", "0" * 64, path="a.npz")],
                          [EpisodeInfo("b", 0, 5, 1.0, 1.0, "easy")], 0.25, 0.5)
    with pytest.raises(InputError, match="difficulty"):
        EpisodeInfo("a", 0, 5, 1.0, 1.0, "trivial")
    with pytest.raises(InputError, match="spec or a path"):
        SceneEntry("a", "0" * 64)


def test_benchmark_directory_loads_and_verifies_hash(tmp_path):
    room = make_room()
    eps = _episodes()
    write_benchmark(tmp_path, _manifest(room.content_hash()), {"room": eps}, {"room": room})
    b = Benchmark(tmp_path)
    assert b.scene_names == ["room"] and len(b) == 5
    assert np.array_equal(b.episodes["room"].to_array(), eps.to_array())
    assert b.scene("room").content_hash() == room.content_hash()
    assert (tmp_path / "episodes/navdp/room_start_goal_pairs.npy").exists()


def test_hash_mismatch_is_rejected(tmp_path):
    room = make_room()
    write_benchmark(tmp_path, _manifest(room.content_hash()), {"room": _episodes()}, {"room": room})
    make_room(boxes=[((2, 2, 0), (3, 3, 1))]).save(tmp_path / "scenes" / "room.npz")  # scene changed
    b = Benchmark(tmp_path)
    with pytest.raises(SceneError, match="does not match the manifest"):
        b.verify_all()


def test_regenerated_scene_hash_checked(tmp_path):
    room = make_room()
    entry = SceneEntry("gen", room.content_hash(), spec={"size": 6.0})
    m = BenchmarkManifest("g", "1", [entry], [EpisodeInfo("gen", 0, 5, 2.0, 2.0, "hard")], 0.25, 0.5)
    write_benchmark(tmp_path, m, {"gen": _episodes(1)})
    assert Benchmark(tmp_path, regenerate=lambda spec: make_room(spec["size"])).scene("gen") is not None
    with pytest.raises(SceneError, match="regenerated from spec"):
        Benchmark(tmp_path, regenerate=lambda spec: make_room(7.0)).scene("gen")


def test_navdp_file_disagreeing_with_navol_is_an_error(tmp_path):
    room = make_room()
    write_benchmark(tmp_path, _manifest(room.content_hash()), {"room": _episodes()}, {"room": room})
    save_episodes(tmp_path / "episodes/navdp/room_start_goal_pairs.npy", _episodes(seed=9), "navdp")
    with pytest.raises(InputError, match="differ"):
        Benchmark(tmp_path)


def test_written_files_are_not_private(tmp_path):
    import os
    import stat

    p = save_episodes(tmp_path / "e.npy", _episodes(), "navol")
    _manifest("a" * 64).save(tmp_path)
    for f in (p, tmp_path / "manifest.json"):
        assert os.stat(f).st_mode & stat.S_IRGRP  # group-readable like open(..., "w"), not mkstemp's 0600
    assert not [f for f in os.listdir(tmp_path) if f.endswith(".tmp")]


def test_content_hash_changes_with_any_episode_value():
    from navol.bench.episodes import EpisodeSet

    start = np.array([[1.0, 2.0, 0.0], [3.0, 1.0, 0.0]])
    goal = np.array([[4.0, 4.0, 0.0], [0.5, 0.5, 0.0]])
    e = EpisodeSet(start, goal, np.array([0.1, -0.2]))
    h = e.content_hash()
    assert len(h) == 64 and h == EpisodeSet(start.copy(), goal.copy(), np.array([0.1, -0.2])).content_hash()
    moved = start.copy()
    moved[0, 0] += 0.25
    assert EpisodeSet(moved, goal, e.yaw).content_hash() != h
    assert EpisodeSet(start, goal, np.array([0.1, -0.2 + 1e-9])).content_hash() != h
    assert e.subset(np.array([1, 0])).content_hash() != h
