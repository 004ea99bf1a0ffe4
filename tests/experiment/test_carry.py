"""A training run's committed copy: what it holds, when it is refreshed, and a fresh clone resuming from it."""

import json
import shutil
from pathlib import Path

import pytest

from navol.experiment.carry import carry_iteration, restore_carry, save_carry


def _run(root: Path, steps=(250, 500, 750)) -> Path:
    for k in steps:
        ck = root / "checkpoints" / f"iter-{k:06d}"
        (ck / "training_state").mkdir(parents=True)
        (ck / "model.safetensors").write_text(f"w{k}")
        (ck / "training_state" / "state.json").write_text("{}")
    (root / "config.json").write_text('{"kind": "offline"}')
    (root / "metrics.jsonl").write_text('{"step": 750}\n')
    return root


def test_the_copy_holds_the_newest_checkpoint_whole_and_the_one_before_without_optimizer(tmp_path):
    run, carry = _run(tmp_path / "run"), tmp_path / "results/prior/x/resume"
    assert save_carry(run, carry)
    assert sorted(p.name for p in (carry / "checkpoints").iterdir()) == ["iter-000500", "iter-000750"]
    assert (carry / "checkpoints/iter-000750/training_state/state.json").is_file()
    assert (carry / "checkpoints/iter-000500/model.safetensors").read_text() == "w500"
    assert not (carry / "checkpoints/iter-000500/training_state").exists()
    assert (carry / "config.json").read_text() == '{"kind": "offline"}'
    assert carry_iteration(carry) == 750
    assert not save_carry(run, carry)  # nothing newer: not copied again
    _run(run, steps=(1000,))
    assert save_carry(run, carry) and carry_iteration(carry) == 1000
    assert not list(carry.parent.glob(".resume.*"))  # no temporaries left beside it


def test_no_copy_of_a_run_without_a_checkpoint(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text("{}")
    assert not save_carry(run, tmp_path / "resume")
    assert not (tmp_path / "resume").exists()


def test_restore_puts_the_copy_back_only_where_the_run_has_no_checkpoint(tmp_path):
    run, carry = _run(tmp_path / "run"), tmp_path / "resume"
    save_carry(run, carry)
    assert not restore_carry(carry, run)  # the run is there: it resumes from its own checkpoints
    shutil.rmtree(run)
    (run / "checkpoints").mkdir(parents=True)  # a fresh clone's run killed before its first checkpoint
    assert restore_carry(carry, run)
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["iter-000500", "iter-000750"]
    assert (run / "config.json").is_file() and not (run / "README").exists()
    assert not restore_carry(tmp_path / "none", tmp_path / "run2")


class Killed(BaseException):
    """Stands for the session ending in the middle of a training command."""


def test_a_fresh_clone_continues_a_killed_training_from_the_committed_copy(tmp_path, monkeypatch):
    import time

    import navol.experiment.runner as runner_mod
    from navol.experiment.orchestra import Experiment
    from navol.experiment.plan import ExperimentConfig
    from tests.experiment.test_runner import FakeNavol
    monkeypatch.setattr(runner_mod, "HEARTBEAT_S", 0.01)

    class Trains(FakeNavol):
        """Writes a checkpoint, lets a few heartbeats pass (they copy it), then is killed once."""
        killed = False

        def __call__(self, argv, log, on_start):
            rc = super().__call__(argv, log, on_start)
            if argv[1] == "offline" and not self.killed:
                self.killed = True
                time.sleep(0.2)
                raise Killed()
            return rc

    fake = Trains()
    cfg = ExperimentConfig(results=str(tmp_path / "results"), work=str(tmp_path / "work"), seeds=(0,),
                           ablation_seeds=(0,), prior_min=25.0, online_min=40.0, budget_unit="cpu")
    exp = Experiment(cfg, execute=fake, echo=lambda s: None)
    with pytest.raises(Killed):
        exp.run("O")
    sdir = Path(cfg.results) / "O/seed-0"
    assert carry_iteration(sdir / "resume") == 1
    shutil.rmtree(cfg.work)  # the next session: a fresh clone with the committed results only
    fake.calls.clear()
    exp.run("O")
    kinds = [c[1] + (":resume" if "--resume" in c else "") for c in fake.calls]
    assert kinds == ["collect", "collect", "offline:resume"]  # data regenerated, training continued
    done = json.loads((sdir / "DONE").read_text())
    assert done["checkpoint"] == "iter-000002"  # the copy's step 1, then one more
    assert not (sdir / "resume").exists()  # done: nothing to resume
