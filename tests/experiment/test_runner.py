"""Resumable stages: a kill at a stage boundary or mid-stage redoes no finished work; compute is charged."""

import json
from pathlib import Path

import pytest

from navol.errors import ConfigError
from navol.experiment.ledger import log_attempt, step_record
from navol.experiment.orchestra import Experiment
from navol.experiment.plan import ExperimentConfig


class Killed(BaseException):
    """Stands for the runner being killed (SIGKILL) in the middle of a command."""


class FakeNavol:
    """Pretends to be `navol`: writes what each command would write, charges fixed wall times."""

    WALL = {"collect": 120.0, "offline": 600.0, "online": 900.0, "validate": 30.0, "eval": 60.0}

    def __init__(self, kill_on=None):
        self.calls: list[list[str]] = []
        self.kill_on = kill_on  # (substring of the command, what to leave behind)

    def __call__(self, argv, log, on_start):
        self.calls.append(list(argv))
        on_start(4242)
        text = " ".join(argv)
        kind = {"collect": "collect", "offline": "offline", "online": "online", "validate": "validate",
                "eval": "eval"}[argv[1]]
        out = Path(argv[argv.index("--out") + 1]) if "--out" in argv else None
        if kind in ("offline", "online"):
            if "--resume" in argv:
                run = Path(argv[argv.index("--resume") + 1])
            else:
                run = Path(argv[argv.index("--run-root") + 1]) / argv[argv.index("--run-name") + 1]
            ck = run / "checkpoints" / f"iter-{len(list((run / 'checkpoints').glob('iter-*'))) + 1:06d}"
            (ck / "training_state").mkdir(parents=True)
            (ck / "model.safetensors").write_text("w")
            (ck / "training_state" / "state.json").write_text(json.dumps({"extra": {"train_seconds": 500.0}}))
            (run / "metrics.jsonl").write_text('{"step": 1}\n')
            (run / "config.json").write_text("{}")
        if self.kill_on and self.kill_on in text:
            self.kill_on = None
            raise Killed()
        if kind == "collect":
            out.mkdir(parents=True)
            (out / "manifest.json").write_text("{}")
        elif kind == "validate":
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps({"results": {"latest": {"val/success": 0.5}, "replay": {"val/success": 0.4}}}))
        elif kind == "eval":
            out.mkdir(parents=True, exist_ok=True)
        return 0, self.WALL[kind], self.WALL[kind] * 0.9


def _exp(tmp_path, fake, seeds=(0,)):
    cfg = ExperimentConfig(results=str(tmp_path / "results"), work=str(tmp_path / "work"), seeds=seeds,
                           ablation_seeds=seeds[:1], prior_min=25.0, online_min=40.0, budget_unit="cpu")
    return Experiment(cfg, execute=fake, echo=lambda s: None)


def _kinds(calls):
    return [c[1] + (":resume" if "--resume" in c else "") for c in calls]


def test_a_stage_killed_mid_stage_resumes_without_redoing_its_collection(tmp_path):
    fake = FakeNavol(kill_on="train offline --data")  # the runner dies during O's training
    exp = _exp(tmp_path, fake)
    with pytest.raises(Killed):
        exp.run("O")
    assert _kinds(fake.calls) == ["collect", "collect", "offline"]  # heldout, O's data, O's training
    res = Path(exp.cfg.results)
    assert step_record(res / "O/seed-0", "data") is not None and not (res / "O/seed-0/DONE").exists()
    fake.calls.clear()
    exp.run("O")
    assert _kinds(fake.calls) == ["offline:resume"]  # neither heldout nor the data again
    done = json.loads((res / "O/seed-0/DONE").read_text())
    assert done["core_minutes"] == pytest.approx(0.9 * (120 + 600) / 60)  # charged by CPU time
    assert (res / "O/seed-0/checkpoint/model.safetensors").is_file()
    assert not (res / "O/seed-0/checkpoint/training_state").exists()


def test_finished_stages_are_skipped_at_a_stage_boundary(tmp_path):
    fake = FakeNavol(kill_on="train online --init")  # dies in N-latest, after O finished
    exp = _exp(tmp_path, fake)
    with pytest.raises(Killed):
        exp.run("N-latest")
    fake.calls.clear()
    exp.run("N-latest")
    assert _kinds(fake.calls) == ["online:resume"]
    fake.calls.clear()
    exp.run("N-latest")
    assert fake.calls == []


def test_budgets_charge_collection_to_the_arm_that_uses_the_data(tmp_path):
    fake = FakeNavol()
    exp = _exp(tmp_path, fake)
    exp.run("B")
    b_train = [c for c in fake.calls if c[:2] == ["train", "offline"] and "--init" in c and "scratch" not in c][0]
    # B's budget is N's 40 minutes, minus the CPU time of its own collection (0.9 x 2 minutes)
    assert b_train[b_train.index("--time-limit-min") + 1] == "38.20"
    assert b_train[b_train.index("--time-limit-clock") + 1] == "cpu"
    done = json.loads((Path(exp.cfg.results) / "B/seed-0/DONE").read_text())
    assert done["core_minutes"] == pytest.approx(0.9 * (120 + 600) / 60)
    exp.run("N-replay")
    exp.run("N-latest")
    exp.run("select")
    exp.run("S")
    s_train = [c for c in fake.calls if "--init" in c and c[c.index("--init") + 1] == "scratch" and c[1] == "online"][0]
    o_min = 0.9 * (120 + 600) / 60
    assert float(s_train[s_train.index("--time-limit-min") + 1]) == pytest.approx(o_min + 40.0, abs=0.01)


def test_a_killed_attempt_is_charged_up_to_its_last_heartbeat(tmp_path):
    from navol.experiment.ledger import unfinished_seconds
    d = tmp_path / "stage"
    log_attempt(d, "train", "start")
    lines = (d / "steps/train.attempts.jsonl").read_text().splitlines()
    t0 = json.loads(lines[0])["time"]
    with open(d / "steps/train.attempts.jsonl", "a") as fh:
        fh.write(json.dumps({"event": "beat", "time": t0 + 90}) + "\n")
        fh.write(json.dumps({"event": "start", "time": t0 + 5000}) + "\n")
        fh.write(json.dumps({"event": "end", "time": t0 + 5100, "wall_s": 100.0}) + "\n")
    assert unfinished_seconds(d, "train") == (pytest.approx(90.0), 0.0)
    with open(d / "steps/train.attempts.jsonl", "a") as fh:  # a later abandon: that time was lost
        fh.write(json.dumps({"event": "abandon", "time": t0 + 6000}) + "\n")
    assert unfinished_seconds(d, "train") == (0.0, pytest.approx(90.0))


def test_print_runs_nothing(tmp_path, capsys):
    fake = FakeNavol()
    cfg = ExperimentConfig(results=str(tmp_path / "r"), work=str(tmp_path / "w"), seeds=(0,))
    lines = []
    Experiment(cfg, dry=True, execute=fake, echo=lines.append).run("all")
    assert fake.calls == [] and not (tmp_path / "r").exists()
    assert any("navol train offline" in x for x in lines) and any("navol bench eval" in x for x in lines)


def test_comma_separated_requests_share_one_run_with_their_needs(tmp_path):
    exp = _exp(tmp_path, FakeNavol())
    names = exp.resolve("N-replay/seed-0, eval:O/seed-0")
    assert names.index("O/seed-0") < names.index("N-replay/seed-0") and "eval:O/seed-0" in names
    assert len(names) == len(set(names)) and names[0] == "heldout"
    with pytest.raises(ConfigError, match="unknown stage"):
        exp.resolve("N-replay/seed-0,nope")


def test_an_evaluation_removes_the_checkpoints_no_later_stage_needs(tmp_path):
    fake = FakeNavol()
    exp = _exp(tmp_path, fake)
    exp.run("eval:N-latest/seed-0,eval:B/seed-0")
    res = Path(exp.cfg.results)
    assert (res / "O/seed-0/checkpoint").is_dir()  # the prior: N, B and S start from it
    assert (res / "N-latest/seed-0/checkpoint").is_dir()  # N at the first seed: the critic ablation
    for arm in ("N-latest", "B"):  # learning-curve checkpoints, evaluated: gone
        assert (res / arm / "seed-0/eval/DONE").is_file() and not (res / arm / "seed-0/curve").exists()
    assert not (res / "B/seed-0/checkpoint").exists()


def test_a_killed_attempt_whose_heartbeats_carry_cpu_time_is_charged_that(tmp_path):
    from navol.experiment.ledger import unfinished_charge, unfinished_seconds
    d = tmp_path / "stage"
    log_attempt(d, "train", "start")
    t0 = json.loads((d / "steps/train.attempts.jsonl").read_text().splitlines()[0])["time"]
    with open(d / "steps/train.attempts.jsonl", "a") as fh:
        for k, cpu in ((1, 20.0), (2, 41.5), (3, None)):  # the last beat could not read it: the one before counts
            fh.write(json.dumps({"event": "beat", "time": t0 + 30 * k, **({"cpu_s": cpu} if cpu else {})}) + "\n")
        fh.write(json.dumps({"event": "start", "time": t0 + 500}) + "\n")  # resumed; this one has no CPU beats
        fh.write(json.dumps({"event": "beat", "time": t0 + 530}) + "\n")
        fh.write(json.dumps({"event": "start", "time": t0 + 900}) + "\n")
        fh.write(json.dumps({"event": "end", "time": t0 + 1000, "wall_s": 100.0, "cpu_s": 80.0}) + "\n")
    assert unfinished_seconds(d, "train") == (pytest.approx(90.0 + 30.0), 0.0)  # wall
    assert unfinished_charge(d, "train") == (pytest.approx(41.5 + 30.0), 0.0)  # CPU where known, else wall


def test_the_runner_charges_killed_attempts_by_the_cpu_time_of_their_heartbeats(tmp_path, monkeypatch):
    import navol.experiment.runner as runner_mod
    from navol.experiment import ledger
    monkeypatch.setattr(runner_mod, "HEARTBEAT_S", 0.01)
    monkeypatch.setattr(runner_mod, "process_tree_cpu_s", lambda pid: 7.0 if pid == 4242 else None)

    class Slow(FakeNavol):
        def __call__(self, argv, log, on_start):
            import time
            on_start(4242)
            time.sleep(0.1)  # a few heartbeats before the command ends (or is killed)
            return super().__call__(argv, log, on_start)

    fake = Slow(kill_on="train offline --data")
    exp = _exp(tmp_path, fake)
    with pytest.raises(Killed):
        exp.run("O")
    exp.run("O")
    rec = step_record(Path(exp.cfg.results) / "O/seed-0", "train")
    assert rec["killed_attempt_s"] == pytest.approx(7.0)  # the heartbeat's CPU seconds, not its wall time
    assert ledger.charge(rec) == pytest.approx((0.9 * 600 + 7.0) / 60)


def test_process_tree_cpu_counts_live_and_reaped_descendants():
    import subprocess
    import sys
    import time

    from navol.experiment.runner import process_tree_cpu_s
    busy = "import time\nwhile time.process_time() < 0.6: pass\n"  # 0.6 CPU-s each, startup included
    # a child that runs one busy grandchild to its end (reaped: in the child's cutime), starts a second
    # that stays alive (busy, then asleep), and waits
    code = (f"import subprocess, sys, time\nsubprocess.run([sys.executable, '-c', {busy!r}])\n"
            f"p = subprocess.Popen([sys.executable, '-c', {busy + 'time.sleep(5)'!r}])\ntime.sleep(5)\n")
    child = subprocess.Popen([sys.executable, "-c", code])
    try:
        deadline = time.time() + 20
        cpu = 0.0
        while time.time() < deadline and cpu < 1.0:
            time.sleep(0.2)
            cpu = process_tree_cpu_s(child.pid) or 0.0
        assert cpu >= 1.0  # both grandchildren (1.2 s; one alone and the child stay well below 1.0)
    finally:
        child.kill()
        child.wait()
    assert process_tree_cpu_s(child.pid) is None  # reaped: gone from /proc


def test_two_stages_needing_one_missing_dataset_regenerate_it_once(tmp_path):
    import shutil
    import threading
    import time

    class SlowCollect(FakeNavol):  # a collection takes a while: the other stage asks for it meanwhile
        lock = threading.Lock()

        def __call__(self, argv, log, on_start):
            if argv[1] == "collect":  # the held-out set is still being written when N-replay asks for it
                time.sleep(1.0 if "heldout" in argv[argv.index("--out") + 1] else 0.1)
            with self.lock:
                return super().__call__(argv, log, on_start)

    fake = SlowCollect()
    exp = _exp(tmp_path, fake)
    exp.run("O")
    shutil.rmtree(exp.cfg.work)  # a fresh clone: no datasets, the committed results only
    fake.calls.clear()
    exp.jobs = 2
    exp.run("N-latest/seed-0,N-replay/seed-0")  # both read the held-out set; N-replay O's data too
    regen = [c[c.index("--out") + 1] for c in fake.calls if c[1] == "collect"]
    assert sorted(regen) == sorted(set(regen)) and len(regen) == 2  # held-out set and O's data, once each
    assert _kinds(fake.calls).count("online") == 2
