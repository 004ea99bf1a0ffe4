import json

import numpy as np
import pytest
import torch

from navol.errors import CheckpointError
from navol.train.run_checkpoints import (CheckpointManager, generator_states, numpy_states, restore_generators,
                                    restore_numpy)


def test_rng_states_are_json_and_round_trip():
    g, r = torch.Generator().manual_seed(5), np.random.default_rng(7)
    torch.rand(4, generator=g), r.random(2)
    st = json.loads(json.dumps({"t": generator_states({"noise": g}), "n": numpy_states({"mix": r})}))
    want_t, want_n = torch.rand(3, generator=g), r.random(3)
    g2, r2 = torch.Generator(), np.random.default_rng(0)
    restore_generators({"noise": g2}, st["t"])
    restore_numpy({"mix": r2}, st["n"])
    assert torch.equal(torch.rand(3, generator=g2), want_t) and np.array_equal(r2.random(3), want_n)
    with pytest.raises(CheckpointError, match="order"):
        restore_generators({"order": g2}, st["t"])


def test_manager_atomic_latest_and_prune(tmp_path):
    mgr = CheckpointManager(tmp_path / "ck", keep=2)
    assert mgr.latest() is None

    def writer(tag):
        def w(d):
            d.mkdir()
            (d / "f.txt").write_text(tag)
        return w

    for it in (1, 2, 3):
        mgr.save(it, writer(str(it)))
    assert [i for i, _ in mgr.list()] == [2, 3]
    assert (mgr.latest() / "f.txt").read_text() == "3"

    def crash(d):
        d.mkdir()
        (d / "f.txt").write_text("partial")
        raise KeyboardInterrupt  # killed mid-write
    with pytest.raises(KeyboardInterrupt):
        mgr.save(4, crash)
    assert mgr.latest().name == "iter-000003"  # the partial write is invisible


def test_prune_removes_temporaries_of_killed_runs_inner_ones_too(tmp_path):
    mgr = CheckpointManager(tmp_path / "ck", keep=2)
    mgr.root.mkdir()
    dead = 2 ** 22 + 12345  # not our pid
    leftovers = [f".tmp-iter-000007-{dead}", f"..tmp-iter-000007-{dead}.tmp-{dead}-1a2b3c4d",
                 ".iter-000006.tmp-77-deadbeef", f".old-iter-000005-{dead}"]
    for name in leftovers:
        (mgr.root / name / "half").mkdir(parents=True)
    (mgr.root / "notes").mkdir()
    mgr.save(1, lambda d: d.mkdir())
    assert sorted(p.name for p in mgr.root.iterdir()) == ["iter-000001", "notes"]


def test_latest_loadable_skips_an_unreadable_newest_checkpoint(tmp_path, caplog):
    mgr = CheckpointManager(tmp_path / "ck", keep=5)
    assert mgr.latest_loadable(lambda p: None) is None
    for it in (2, 4, 6):
        mgr.save(it, lambda d: (d.mkdir(), (d / "w").write_text("ok")))
    (mgr.path_for(6) / "w").write_text("truncated")

    def load(p):
        if (p / "w").read_text() != "ok":
            raise CheckpointError(f"{p}: corrupt")
    assert mgr.latest_loadable(load) == mgr.path_for(4)
    assert "iter-000006" in caplog.text and "falling back" in caplog.text
    for it in (2, 4):
        (mgr.path_for(it) / "w").write_text("bad")
    with pytest.raises(CheckpointError, match="none of the 3 checkpoints"):
        mgr.latest_loadable(load)
    assert CheckpointManager.iteration_of(mgr.path_for(4)) == 4
    with pytest.raises(CheckpointError, match="iter-NNNNNN"):
        CheckpointManager.iteration_of(tmp_path / "final")


def test_resume_cli_falls_back_to_the_previous_readable_checkpoint(tmp_path):
    """A real policy checkpoint truncated on disk: _resolve picks the one before it."""
    import argparse
    import shutil
    from pathlib import Path

    from navol.cli.train import _resolve
    from navol.config import to_dict
    from navol.train.config import OfflineConfig, offline_preset

    fixture = Path(__file__).parents[1] / "policy" / "fixtures" / "tiny_policy"
    run = tmp_path / "run"
    for it in (3, 5):
        shutil.copytree(fixture, run / "checkpoints" / f"iter-{it:06d}")
    w = run / "checkpoints" / "iter-000005" / "model.safetensors"
    w.write_bytes(w.read_bytes()[:100])
    (run / "config.json").write_text(json.dumps({"kind": "offline", "config": to_dict(OfflineConfig(data="d"))}))
    args = argparse.Namespace(resume=str(run))
    cfg, run_dir, ckpt = _resolve(args, "offline", OfflineConfig, offline_preset)
    assert run_dir == run and ckpt == run / "checkpoints" / "iter-000003" and cfg.data == "d"


_KILL_AT_FIRST_PRUNE_DELETE = """
import os, shutil, signal, sys
from pathlib import Path
from navol.train import run_checkpoints as rc

def write(path):
    path.mkdir()
    (path / "model.safetensors").write_bytes(b"x" * 1000)
    (path / "config.json").write_text("{}")

m = rc.CheckpointManager(Path(sys.argv[1]), keep=1)
m.save(1, write)
real = shutil.rmtree
def killed(p, *a, **k):  # SIGKILL lands in the first delete of the pruning, one file gone
    os.remove(sorted(Path(p).glob("*"))[-1])
    os.kill(os.getpid(), signal.SIGKILL)
rc.shutil.rmtree = killed
m.save(2, write)
"""


def test_a_kill_at_the_first_prune_delete_leaves_only_whole_checkpoints(tmp_path):
    import subprocess
    import sys
    root = tmp_path / "checkpoints"
    proc = subprocess.run([sys.executable, "-c", _KILL_AT_FIRST_PRUNE_DELETE, str(root)])
    assert proc.returncode == -9  # it was killed, in the pruning
    names = sorted(p.name for p in root.iterdir())
    whole = [n for n in names if n.startswith("iter-")]
    assert whole == ["iter-000002"]  # the pruned one was moved aside before any file went
    for n in whole:
        assert (root / n / "model.safetensors").stat().st_size == 1000 and (root / n / "config.json").is_file()
    assert any(n.startswith(".") for n in names)  # the hidden leftover...
    CheckpointManager(root, keep=1)
    assert sorted(p.name for p in root.iterdir()) == ["iter-000002"]  # ...is cleaned when a run starts
