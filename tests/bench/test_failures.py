"""The failure classifier on hand-made final windows, and failure labels in evaluation records."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from navol.bench.baselines import StraightToGoalAgent
from navol.bench.benchmark import Benchmark
from navol.bench.build import SceneSource, build_benchmark
from navol.bench.evaluator import EvalConfig, evaluate
from navol.bench.failures import (FAILURE_CAUSES, FailureConfig, FailureWindow, classify_failure, collision_cells,
                                  count_failures, failure_cells, window_stats)
from navol.errors import InputError
from navol.bench.records import read_records, write_records
from navol.errors import ConfigError, InputError
from tests.bench.test_build_eval import TINY, _two_rooms

W = 30
FREE = 1.0  # clearance [m] of a robot in open floor
R = 0.25  # agent radius [m]


def _label(yaw, blocked=None, clearance=FREE, termination="stuck", success=False):
    blocked = np.zeros(len(yaw) - 1, bool) if blocked is None else np.asarray(blocked, bool)
    return classify_failure(termination, success, np.asarray(yaw, float), blocked, clearance, R)


def test_pressed_against_an_obstacle_by_blocked_moves_or_by_contact():
    yaw = np.full(W, 0.3)
    assert _label(yaw, blocked=np.arange(W - 1) % 2 == 0) == "pressed"  # half the moves blocked
    assert _label(yaw, clearance=R + 0.01) == "pressed"  # touching, no blocked move recorded
    assert _label(np.linspace(0, np.pi, W), blocked=np.ones(W - 1)) == "pressed"  # contact beats turning


def test_turning_in_place_one_way():
    assert _label(np.linspace(0.0, 2.0, W)) == "turning"  # 115 deg to the left
    assert _label(np.linspace(3.0, -3.5, W)) == "turning"  # across the +-pi seam, to the right


def test_oscillating_turns_back_and_forth():
    yaw = 0.4 * np.sin(np.linspace(0, 6 * np.pi, W))  # +-23 deg, three times
    assert _label(yaw) == "oscillating"
    s = window_stats(yaw, np.zeros(W - 1, bool))
    assert s["total_turn"] > np.deg2rad(45) and s["net_turn"] < 0.1


def test_stopped_in_free_space():
    rng = np.random.default_rng(0)
    assert _label(0.7 + rng.normal(0, 0.002, W)) == "stopped"  # jitter only
    assert _label(np.linspace(0.0, 0.5, W)) == "stopped"  # a slow 29 deg creep is not turning


def test_successes_and_timeouts_keep_their_own_labels():
    assert _label(np.zeros(W), success=True, termination="arrive") == ""
    assert _label(np.linspace(0, 3, W), termination="timeout") == "timeout"


def test_failures_are_counted_by_cause_in_table_order():
    counts = count_failures(["", "stopped", "timeout", "stopped", "pressed", ""])
    assert list(counts) == list(FAILURE_CAUSES) and FAILURE_CAUSES[-1] == "timeout"
    assert counts == {"pressed": 1, "oscillating": 0, "turning": 0, "stopped": 2, "timeout": 1}
    with pytest.raises(InputError, match="stuck"):
        count_failures(["stuck"])  # a termination, not a failure label


def test_a_failure_row_gives_counts_with_shares_and_none_for_unlabelled_records():
    from types import SimpleNamespace as R

    rows = [R(success=True, failure=""), R(success=False, failure="pressed"), R(success=False, failure="pressed"),
            R(success=False, failure="stopped"), R(success=False, failure="timeout")]
    assert failure_cells(rows) == ["4", "2 (50 %)", "0 (0 %)", "0 (0 %)", "1 (25 %)", "1 (25 %)"]
    assert failure_cells(rows[:1]) == ["0", "0", "0", "0", "0", "0"]  # no failure: nothing to share
    assert failure_cells([R(success=False, failure=""), rows[0]]) is None  # written before labels existed


def test_a_collision_row_splits_the_colliding_steps_by_outcome():
    from types import SimpleNamespace as R

    rows = [R(success=True, failure="", collisions=0), R(success=True, failure="", collisions=2),
            R(success=False, failure="pressed", collisions=30), R(success=False, failure="pressed", collisions=20),
            R(success=False, failure="oscillating", collisions=8)]
    # all 60 / 5; successes 2 / 2; failures 58 / 3, 58 of 60 steps (97 %); pressed 50 / 2
    assert collision_cells(rows) == ["12.00", "1.00", "19.33", "97 %", "25.00"]
    assert collision_cells(rows[:2]) == ["1.00", "1.00", "–", "0 %", "–"]  # no failure
    assert collision_cells([R(success=True, failure="", collisions=0)]) == ["0.00", "0.00", "–", "–", "–"]
    unlabelled = [R(success=False, failure="", collisions=4), rows[0]]  # records before failure labels
    assert collision_cells(unlabelled) == ["2.00", "0.00", "4.00", "100 %", "–"]


def test_the_window_keeps_the_last_steps_only():
    win = FailureWindow(2, FailureConfig(window=4))
    win.start(1, 0.0)
    for k in range(1, 10):
        win.push(1, 0.1 * k, k == 9)
    yaw, blocked = win.arrays(1)
    assert np.allclose(yaw, [0.6, 0.7, 0.8, 0.9]) and blocked.tolist() == [False, False, True]
    win.start(1, 2.0)
    assert win.arrays(1)[0].tolist() == [2.0] and win.arrays(1)[1].size == 0
    with pytest.raises(ConfigError, match="FailureConfig.reversal_share"):
        FailureConfig(reversal_share=1.0)


@pytest.fixture(scope="module")
def straight_records(tmp_path_factory):
    root = tmp_path_factory.mktemp("fail")
    _two_rooms().save(root / "two-rooms.npz")
    build_benchmark([SceneSource("two-rooms", path=str(root / "two-rooms.npz"))], root / "b", TINY)
    return evaluate(StraightToGoalAgent(), Benchmark(root / "b"),
                    EvalConfig(num_envs=3, keep_trajectories=False, max_seconds=12.0)), root


def test_evaluation_labels_every_failure_and_files_round_trip(straight_records):
    res, root = straight_records
    fails = [r for r in res.records if not r.success]
    assert fails, "straight-to-goal should fail some episodes between two rooms"
    assert all(r.failure in ("pressed", "oscillating", "turning", "stopped", "timeout") for r in fails)
    assert all(r.failure == "" for r in res.records if r.success)
    assert {r.failure for r in fails if r.termination == "stuck"} & {"pressed"}  # driving into the wall
    for suffix in (".csv", ".json"):
        back = read_records(write_records(root / f"r{suffix}", res))
        assert [r.failure for r in back.records] == [r.failure for r in res.records]


def test_files_written_before_failures_were_classified_still_read(straight_records, tmp_path):
    res, _ = straight_records
    path = write_records(tmp_path / "old.csv", res)
    lines = path.read_text().splitlines()
    cut = lines[0].split(",").index("failure")
    path.write_text("\n".join(",".join(x for i, x in enumerate(ln.split(",")) if i != cut) for ln in lines) + "\n")
    assert {r.failure for r in read_records(path).records} == {""}
    with pytest.raises(InputError, match="failure must be one of"):
        dataclasses.replace(res.records[0], failure="sleepy")
