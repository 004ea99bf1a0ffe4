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


def test_verify_checks_shipped_scene_files_beside_their_specs(tmp_path, capsys):
    """With the default --scene-source spec, a corrupt shipped scene file still fails verify."""
    import json
    import shutil

    from navol.cli import main

    keep = "home-1000001"
    copy = tmp_path / "bench"
    shutil.copytree(ROOT / "episodes", copy / "episodes")
    (copy / "scenes").mkdir()
    shutil.copy(ROOT / "scenes" / f"{keep}.npz", copy / "scenes" / f"{keep}.npz")
    m = json.loads((ROOT / "manifest.json").read_text())
    m["scenes"] = [s for s in m["scenes"] if s["name"] == keep]
    m["episodes"] = [e for e in m["episodes"] if e["scene"] == keep]
    (copy / "manifest.json").write_text(json.dumps(m))
    assert main(["-q", "bench", "verify", str(copy)]) == 0
    out = capsys.readouterr().out
    assert "1 regenerated from their specs and 1 scene files" in out
    data = bytearray((copy / "scenes" / f"{keep}.npz").read_bytes())
    data[len(data) // 2] ^= 0xFF  # one flipped byte: the zip CRC fails
    (copy / "scenes" / f"{keep}.npz").write_bytes(bytes(data))
    assert main(["-q", "bench", "verify", str(copy)]) == 1
    err = capsys.readouterr().err
    assert keep in err and "Traceback" not in err
    (copy / "scenes" / f"{keep}.npz").unlink()  # no file: the spec alone is checked, and said so
    assert main(["-q", "bench", "verify", str(copy)]) == 0
    assert "1 regenerated from their specs)" in capsys.readouterr().out
