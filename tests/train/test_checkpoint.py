import numpy as np
import pytest
import torch

from navol.errors import CheckpointError
from navol.train.checkpoint import (CheckpointManager, TrainingState, generator_states, load_training_state,
                                    numpy_states, restore_generators, restore_numpy, save_training_state)
from navol.train.learner import Learner, LearnerConfig
from tests.train.helpers import LinearPolicy, fixed_data
from navol.train.storage import Minibatch


def _batch():
    tokens, goal, expert, safety, valid = fixed_data(16)
    return Minibatch(tokens, goal, expert, safety, valid, torch.zeros(16, dtype=torch.bool))


def test_optimizer_and_rng_round_trip_without_pickle(tmp_path):
    pol = LinearPolicy()
    learner = Learner(pol, LearnerConfig(lr=1e-2))
    for _ in range(3):
        learner.step(_batch())
    g = torch.Generator().manual_seed(5)
    r = np.random.default_rng(7)
    st = TrainingState(optimizer=learner.state_dict(), torch_rng=generator_states({"noise": g}),
                       numpy_rng=numpy_states({"episodes": r}), iteration=3, extra={"schedule": [1, 2]})
    save_training_state(tmp_path / "ts", st)
    for f in (tmp_path / "ts").iterdir():
        assert f.suffix in (".json", ".safetensors")
    want_t, want_n = torch.rand(3, generator=g), r.random(3)

    pol2 = LinearPolicy()
    pol2.load_state_dict(pol.state_dict())
    learner2 = Learner(pol2, LearnerConfig(lr=1e-2))
    back = load_training_state(tmp_path / "ts")
    learner2.load_state_dict(back.optimizer)
    g2, r2 = torch.Generator(), np.random.default_rng(0)
    restore_generators({"noise": g2}, back.torch_rng)
    restore_numpy({"episodes": r2}, back.numpy_rng)
    assert torch.equal(torch.rand(3, generator=g2), want_t) and np.array_equal(r2.random(3), want_n)
    assert back.iteration == 3 and back.extra == {"schedule": [1, 2]}
    learner.step(_batch())
    learner2.step(_batch())
    for a, b in zip(pol.parameters(), pol2.parameters()):
        assert torch.equal(a, b)  # same optimizer moments -> identical next step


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


def test_missing_state_is_a_checkpoint_error(tmp_path):
    with pytest.raises(CheckpointError, match="state.json"):
        load_training_state(tmp_path)
