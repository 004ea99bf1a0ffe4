"""The shipped benchmark benchmarks/navol-procedural-v1 is intact and reproducible."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from navol.bench import RESERVED_SEED_MIN
from navol.bench.benchmark import Benchmark

ROOT = Path(__file__).resolve().parents[2] / "benchmarks" / "navol-procedural-v1"
REBUILD = "see benchmarks/navol-procedural-v1/README.md for the exact rebuild command (bump the version)"


def test_shipped_benchmark_layout_and_seeds():
    b = Benchmark(ROOT)
    m = b.manifest
    assert m.name == "navol-procedural-v1" and len(b.scene_names) == 8 and len(b) == 800
    styles = [s.spec["spec"]["style"] for s in m.scenes]
    assert sorted(set(styles)) == ["cluttered", "home", "office"]
    assert all(s.spec["spec"]["seed"] >= RESERVED_SEED_MIN for s in m.scenes)
    for name in b.scene_names:
        infos = m.episodes_of(name)
        assert len(infos) == 100
        assert [sum(i.difficulty == d for i in infos) for d in ("easy", "medium", "hard")] == [34, 33, 33]
        assert all(i.geodesic_length >= i.euclidean_length - 1e-6 for i in infos)
        eps = b.episodes[name]
        assert np.all(np.abs(eps.yaw) <= np.pi)


def test_shipped_scene_files_match_hashes():
    Benchmark(ROOT, scene_source="file").verify_all()


def test_shipped_scenes_regenerate_from_specs():
    """Fails when the procedural generator changes the benchmark's scenes: rebuild it then."""
    b = Benchmark(ROOT)
    try:
        b.verify_all()
    except Exception as e:  # pragma: no cover - message for whoever changed the generator
        raise AssertionError(f"{e}\n{REBUILD}") from e


def test_shipped_benchmark_is_found_explicitly_not_by_install_path(tmp_path, monkeypatch):
    import pytest

    from navol.bench.benchmark import find_shipped_benchmark
    from navol.errors import InputError

    monkeypatch.delenv("NAVOL_BENCHMARKS", raising=False)
    assert find_shipped_benchmark().resolve() == ROOT.resolve()  # the source checkout's, when run from it
    assert find_shipped_benchmark(explicit=ROOT) == ROOT
    with pytest.raises(InputError, match="no manifest.json"):
        find_shipped_benchmark(explicit=tmp_path)
    monkeypatch.setenv("NAVOL_BENCHMARKS", str(ROOT.parent))
    assert find_shipped_benchmark() == ROOT.parent / "navol-procedural-v1"
    monkeypatch.setenv("NAVOL_BENCHMARKS", str(tmp_path))
    monkeypatch.chdir(tmp_path)
    with pytest.raises(InputError, match="NAVOL_BENCHMARKS"):
        find_shipped_benchmark("no-such-benchmark")
