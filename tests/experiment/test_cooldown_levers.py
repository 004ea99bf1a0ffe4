"""Round 5: the shipped prior continued for a tenth of its updates, the rate annealed to 0."""

import json
from pathlib import Path

import numpy as np

from navol.experiment.cooldown_levers import (COOLDOWNS, build_cooldown_stages, cooldown_candidate, cooldown_path,
                                              cooldown_rows, cooldown_runs, cooldown_steps)
from tests.experiment.test_snapshots import _cfg, _records


def _argv(stage):
    return [a for s in stage.steps for a in s.argv]


def test_each_arm_continues_each_seed_of_the_prior_with_its_schedule_and_keeps_two_checkpoints(tmp_path):
    cfg = _cfg(tmp_path)
    stages = build_cooldown_stages(cfg, jobs=2)
    assert cooldown_runs(cfg, "anneal-8x") == {0: ("cooldown/anneal-8x", "prior/recovery-8x"),
                                               1: ("cooldown/anneal-8x-seed1", "prior/recovery-8x-seed1")}
    assert cooldown_steps(cfg, "anneal-8x") == 3106  # a tenth of 8 x 3882, rounded up
    assert len(stages) == 3 * 2 * len(COOLDOWNS)  # run, final and snapshot evaluation; two seeds; no candidate yet
    st = stages["cooldown/anneal-8x-seed1"]
    argv = _argv(st)
    assert argv[:2] == ["train", "offline"] and st.seed == 1 and st.checkpoint_from == "train"
    assert st.needs == ("prior/recovery-8x-seed1", "data/recovery-4x", "heldout")
    assert argv[argv.index("--init") + 1] == f"{tmp_path}/res/prior/recovery-8x-seed1/checkpoint"
    assert argv[argv.index("--data") + 1] == f"{tmp_path}/work/data/recovery-4x"
    for flag, value in (("--lr-schedule", "cosine"), ("--steps", "3106"), ("--seed", "1"), ("--lr", "5e-4"),
                        ("--keep-checkpoints", "2")):
        assert argv[argv.index(flag) + 1] == value
    snap = stages["eval:cooldown/anneal-8x/snapshot-1"]
    sargv = _argv(snap)
    assert snap.snapshot == 1 and snap.needs == ("cooldown/anneal-8x",)
    assert sargv[sargv.index("--name") + 1] == "v2-cooldown-anneal-8x-snapshot-1"
    assert sargv[sargv.index("--benchmark") + 1] == "benchmarks/navol-val-v1"
    # the seed-0 run's checkpoint stays (a candidate's benchmark run and export read it), the others' go
    assert stages["eval:cooldown/anneal-8x"].commit_checkpoint
    assert not stages["eval:cooldown/anneal-8x-seed1"].commit_checkpoint
    assert cooldown_path("anneal-8x") == ["heldout", "data/recovery-8x", "prior/recovery-8x", "data/recovery-4x",
                                          "cooldown/anneal-8x"]


def _both(cfg, stage: str, final, snapshot):
    label = f"v2-{stage.replace('/', '-')}"
    _records(cfg, stage, label, final)
    _records(cfg, f"{stage}/snapshot-1", f"{label}-snapshot-1", snapshot)


def test_the_candidate_needs_a_ci_above_zero_over_both_seeds_and_checkpoints(tmp_path):
    cfg = _cfg(tmp_path)
    text = "\n".join(cooldown_rows(cfg))
    assert text.count("not evaluated yet") == 4 and "candidate (a difference to the prior with a CI above 0): none" in text
    n = np.arange(40)
    for prior in ("prior/recovery-8x", "prior/recovery-8x-seed1"):  # the priors: 50 %, 25 %
        _both(cfg, prior, n % 2 == 0, n % 4 == 0)
    _both(cfg, "cooldown/anneal-8x", n % 4 != 0, n % 4 != 0)  # anneal: 75 % at both checkpoints
    assert cooldown_candidate(cfg) is None  # anneal's seed 1 is not evaluated yet
    assert "anneal-8x − prior" not in "\n".join(cooldown_rows(cfg))
    _both(cfg, "cooldown/anneal-8x-seed1", n % 4 != 0, n % 4 != 0)
    (Path(cfg.results) / "cooldown/anneal-8x").mkdir(parents=True, exist_ok=True)
    (Path(cfg.results) / "cooldown/anneal-8x/DONE").write_text(json.dumps({"checkpoint": "iter-003106",
                                                                          "core_minutes": 14.5}))
    (Path(cfg.results) / "cooldown/anneal-8x/snapshot-1/eval/DONE").write_text(json.dumps({"snapshot": "iter-003000"}))
    text = "\n".join(cooldown_rows(cfg))
    assert ("| `cooldown/anneal-8x` | 0 | 3106 | iter-003106 / iter-003000 | 75.0 / 75.0 | 1.00 / 1.00 | "
            "0 / 0 / 0 / 0 / 0 ; 0 / 0 / 0 / 0 / 0 | 14.5 |") in text
    assert "| `prior/recovery-8x` (the prior) | 0 | 31056 | – | 50.0 / 25.0 |" in text
    assert "over every seed and both checkpoints: anneal-8x − prior = +37.5 [" in text
    assert "colliding steps per episode over every seed and both checkpoints: anneal-8x − prior = +0.00" in text
    assert cooldown_candidate(cfg) == "anneal-8x" and "**anneal-8x**" in text
    bench = build_cooldown_stages(cfg)["eval:benchmark/anneal-8x"]
    argv = _argv(bench)
    assert bench.needs == ("cooldown/anneal-8x",)
    assert argv[argv.index("--benchmark") + 1] == "benchmarks/navol-procedural-v1"
    assert argv[argv.index("--agent") + 1].startswith(f"policy:{tmp_path}/res/cooldown/anneal-8x/checkpoint@")
    assert argv[argv.index("--name") + 1] == "cpu-small-v2-anneal-8x"
    _records(cfg, "benchmark/v2-recovery-8x", "cpu-small-v2-recovery-8x", n % 2 == 0)
    _records(cfg, "benchmark/anneal-8x", "cpu-small-v2-anneal-8x", n % 4 != 0)
    assert "benchmark (all episodes, paired): anneal-8x − cpu-small-v2 = +25.0 [" in "\n".join(cooldown_rows(cfg))
    _both(cfg, "cooldown/anneal-8x-seed1", n < 0, n < 0)  # seed 1 now loses what seed 0 gains
    assert cooldown_candidate(cfg) is None and "eval:benchmark/anneal-8x" not in build_cooldown_stages(cfg)
