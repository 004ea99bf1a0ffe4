"""The training clock: wall or CPU time, continued across a resume."""

import time

import pytest

from navol.train.train_clock import TrainClock


def test_cpu_clock_does_not_count_waiting_and_restore_continues():
    wall, cpu = TrainClock("wall"), TrainClock("cpu")
    time.sleep(0.2)  # waiting (another process has the core): wall time passes, CPU time does not
    assert wall.seconds >= 0.19 and cpu.seconds < 0.1
    t0 = time.process_time()
    while time.process_time() - t0 < 0.1:  # computing
        pass
    assert cpu.seconds >= 0.09
    cpu.restore(100.0)
    assert 100.0 <= cpu.seconds < 100.1
    with pytest.raises(ValueError):
        TrainClock("sundial")
