import json

import numpy as np
import pytest
import torch

from navol.errors import CheckpointError
from navol.train.checkpoint import (CheckpointManager, generator_states, numpy_states, restore_generators,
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
