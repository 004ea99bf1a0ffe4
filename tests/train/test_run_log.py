"""What a run logs as it goes: metrics.jsonl + TensorBoard + console (MetricsLogger), time per phase (PhaseTimer)."""

import json
import logging

import pytest

from navol.train.run_log import MetricsLogger, PhaseTimer


def test_metrics_logger_writes_one_json_row_per_step_and_tensorboard_events(tmp_path, caplog):
    log = MetricsLogger(tmp_path, console_keys=("train/loss",))
    with caplog.at_level(logging.INFO, logger="navol.train.run_log"):
        log.log(1, {"train/loss": 2.5, "rollout/sps": 10})
        log.log(2, {"train/loss": 1.25})
    log.flush()
    rows = [json.loads(x) for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert rows == [{"step": 1, "train/loss": 2.5, "rollout/sps": 10.0}, {"step": 2, "train/loss": 1.25}]
    assert isinstance(rows[0]["rollout/sps"], float)
    assert list((tmp_path / "tb").glob("events.out.tfevents.*"))
    assert "step 2: loss=1.25" in caplog.text and "sps" not in caplog.text  # only the console keys
    log.close()
    log.log(3, {"train/loss": 0.0})  # after close: nothing more is written
    log.close()
    assert len((tmp_path / "metrics.jsonl").read_text().splitlines()) == 2


def test_metrics_logger_appends_to_a_resumed_run(tmp_path):
    for step in (1, 2):
        log = MetricsLogger(tmp_path)
        log.log(step, {"x": step})
        log.close()
    assert [json.loads(x)["step"] for x in (tmp_path / "metrics.jsonl").read_text().splitlines()] == [1, 2]


@pytest.mark.parametrize("run_dir, enabled", [(None, True), ("dir", False)])
def test_a_disabled_logger_writes_nothing(tmp_path, run_dir, enabled):
    log = MetricsLogger(tmp_path / run_dir if run_dir else None, enabled=enabled)
    log.log(1, {"x": 1.0})
    log.flush()
    log.close()
    assert not log.enabled and list(tmp_path.iterdir()) == []


def test_phase_timer_accumulates_per_phase_and_pop_resets(monkeypatch):
    clock = iter([0.0, 1.5, 10.0, 10.25, 20.0, 23.0])
    monkeypatch.setattr("navol.train.run_log.time.perf_counter", lambda: next(clock))
    timer = PhaseTimer()
    with timer("rollout"):
        pass
    with timer("rollout"):
        pass
    with pytest.raises(ValueError):
        with timer("update"):  # a failing phase still counts its time
            raise ValueError("boom")
    assert timer.pop() == {"time/rollout": 1.75, "time/update": 3.0}
    assert timer.pop() == {}
