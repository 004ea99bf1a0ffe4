"""The snapshot protocol: evaluations of each prior's checkpoint before its final one, and the score over both."""

import json
from pathlib import Path

import numpy as np
import pytest

from navol.bench.records import write_records
from navol.experiment.levers import LeverStudyConfig, build_lever_stages
from navol.experiment.runner import StageFailed, StageRunner
from navol.experiment.snapshots import (SNAPSHOT_LEVERS, build_snapshot_stages, snapshot_candidate, snapshot_priors,
                                       snapshot_rows)
from tests.experiment.test_report import _set


def _cfg(tmp_path):
    return LeverStudyConfig(results=str(tmp_path / "res"), work=str(tmp_path / "work"))


def test_every_seed_of_each_snapshot_lever_gets_an_evaluation_of_its_checkpoint_before_the_final(tmp_path):
    cfg = _cfg(tmp_path)
    stages = build_snapshot_stages(cfg, jobs=2)
    assert snapshot_priors(cfg, "recovery") == {0: "recovery", 1: "recovery-seed1", 2: "recovery-seed2",
                                                3: "recovery-seed3"}
    assert len(stages) == sum(len(snapshot_priors(cfg, lv)) for lv in SNAPSHOT_LEVERS) + 2  # + recovery's noise
    noise = [a for s in stages["eval:prior/recovery/noise-2"].steps for a in s.argv]
    assert noise[noise.index("--seed") + 1] == "2" and noise[noise.index("--name") + 1] == "v2-prior-recovery-noise-2"
    assert noise[noise.index("--agent") + 1].startswith(f"policy:{tmp_path}/res/prior/recovery/checkpoint@")
    st = stages["eval:prior/recovery-seed2/snapshot-1"]
    argv = [a for s in st.steps for a in s.argv]
    assert st.snapshot == 1 and st.needs == ("prior/recovery-seed2",) and not st.commit_checkpoint
    assert argv[argv.index("--benchmark") + 1] == "benchmarks/navol-val-v1"
    assert argv[argv.index("--agent") + 1] == (f"policy:{tmp_path}/res/prior/recovery-seed2/snapshot-1/checkpoint"
                                               "@num_samples=1,rank=false,sampler=ddpm,steps=10")
    assert argv[argv.index("--name") + 1] == "v2-prior-recovery-seed2-snapshot-1"


def _trained(cfg, prior: str, iters=(3750, 3882)) -> Path:
    """A prior stage DONE with its run directory holding checkpoints ``iters`` (each marked with its step)."""
    run = Path(cfg.work) / "prior" / prior / "train" / "checkpoints"
    for it in iters:
        ck = run / f"iter-{it:06d}"
        (ck / "training_state").mkdir(parents=True)
        (ck / "model.safetensors").write_text(str(it))
    d = Path(cfg.results) / "prior" / prior
    d.mkdir(parents=True)
    (d / "DONE").write_text(json.dumps({"checkpoint": f"iter-{iters[-1]:06d}"}))
    return run


def test_the_runner_evaluates_the_snapshot_copied_from_the_run_and_removes_it_after(tmp_path):
    cfg = _cfg(tmp_path)
    stages = {**build_lever_stages(cfg, None), **build_snapshot_stages(cfg)}
    _trained(cfg, "recovery")
    seen = []

    def execute(argv, log, on_start):
        ck = Path(argv[argv.index("--agent") + 1].split(":", 1)[1].split("@")[0])
        seen.append(((ck / "model.safetensors").read_text(), (ck / "training_state").exists()))
        out = Path(argv[argv.index("--out") + 1])
        out.mkdir(parents=True, exist_ok=True)
        return 0, 1.0, 1.0

    StageRunner(stages, cfg.results, cfg.work, execute=execute, echo=lambda s: None).run(
        ["eval:prior/recovery/snapshot-1"])
    assert seen == [("3750", False)]  # the checkpoint before the final one, without its optimiser state
    d = Path(cfg.results) / "prior" / "recovery" / "snapshot-1"
    assert json.loads((d / "eval" / "DONE").read_text())["snapshot"] == "iter-003750"
    assert not (d / "checkpoint").exists()  # evaluated: the records stay, the checkpoint goes


def test_a_snapshot_whose_run_directory_is_gone_or_another_run_is_refused_by_name(tmp_path):
    cfg = _cfg(tmp_path)
    stages = {**build_lever_stages(cfg, None), **build_snapshot_stages(cfg)}
    runner = StageRunner(stages, cfg.results, cfg.work, execute=lambda *a: (0, 1.0, 1.0), echo=lambda s: None)
    _trained(cfg, "base", iters=(3882,))  # a fresh clone after a rerun that kept one checkpoint
    with pytest.raises(StageFailed, match=r"prior/base's final checkpoint iter-003882 and the 1 before it.*"
                                          r"train the stage again"):
        runner.run(["eval:prior/base/snapshot-1"])
    _trained(cfg, "recovery", iters=(3500, 3750))  # not the run whose final checkpoint is committed
    (Path(cfg.results) / "prior/recovery/DONE").write_text(json.dumps({"checkpoint": "iter-003882"}))
    with pytest.raises(StageFailed, match="iter-003500"):
        runner.run(["eval:prior/recovery/snapshot-1"])
    assert not (Path(cfg.results) / "prior/recovery/snapshot-1").exists()


def _records(cfg, stage: str, label: str, success):
    d = Path(cfg.results) / stage / "eval"
    d.mkdir(parents=True, exist_ok=True)
    (d / "DONE").write_text("{}")
    write_records(d / f"{label}.csv", _set(label, success))


def test_the_score_averages_both_checkpoints_and_pairs_seed_with_seed(tmp_path):
    cfg = _cfg(tmp_path)
    text = "\n".join(snapshot_rows(cfg))
    assert text.count("not evaluated yet") == len(SNAPSHOT_LEVERS)
    n = np.arange(40)
    for seed, prior in snapshot_priors(cfg, "recovery").items():  # finals 50 %, snapshots 25 %
        _records(cfg, f"prior/{prior}", f"v2-prior-{prior}", n % 2 == 0)
        _records(cfg, f"prior/{prior}/snapshot-1", f"v2-prior-{prior}-snapshot-1", n % 4 == 0)
    for seed, prior in list(snapshot_priors(cfg, "recovery-cosine").items())[:2]:  # both 75 %; seeds 0, 1 only
        _records(cfg, f"prior/{prior}", f"v2-prior-{prior}", n % 4 != 0)
        _records(cfg, f"prior/{prior}/snapshot-1", f"v2-prior-{prior}-snapshot-1", n % 4 != 0)
    _records(cfg, "prior/base", "v2-prior-base", n < 40)  # a final without its snapshot: not scored
    (Path(cfg.results) / "prior/recovery/DONE").write_text(json.dumps({"checkpoint": "iter-003882"}))
    (Path(cfg.results) / "prior/recovery/snapshot-1/eval/DONE").write_text(json.dumps({"snapshot": "iter-003750"}))
    rows = {x.split(" | ")[0][2:]: x for x in snapshot_rows(cfg) if x.startswith("| ")}
    assert "50.0 / 25.0 (0); 50.0 / 25.0 (1); 50.0 / 25.0 (2); 50.0 / 25.0 (3) | 37.5 [" in rows["recovery"]
    assert rows["recovery"].endswith("| 4 |") and "not evaluated yet" in rows["base"]
    assert "| recovery | iter-003750, iter-003882 | 50.0 / 25.0 (0)" in rows["recovery"]
    assert rows["recovery-cosine"].endswith("| 2 |") and "| 75.0 [" in rows["recovery-cosine"]
    text = "\n".join(snapshot_rows(cfg))
    assert ("over seeds 0, 1 and both checkpoints: recovery-cosine − recovery = +37.5 [" in text
            and "over 2 seeds [" in text and "recovery-cosine higher" in text)
    # the protocol's candidate: recovery-cosine's CI is above 0, so its seed-0 final goes to the benchmark
    assert snapshot_candidate(cfg) == "recovery-cosine" and "**recovery-cosine**, its seed-0 final" in text
    bench = build_snapshot_stages(cfg)["eval:benchmark/v2-recovery-cosine"]
    argv = [a for st in bench.steps for a in st.argv]
    assert argv[argv.index("--benchmark") + 1] == "benchmarks/navol-procedural-v1" and bench.needs == (
        "prior/recovery-cosine",)
    assert argv[argv.index("--agent") + 1].startswith(f"policy:{tmp_path}/res/prior/recovery-cosine/checkpoint@")
    _records(cfg, "benchmark/v1", "cpu-small-v1", n % 2 == 0)
    _records(cfg, "benchmark/v2-recovery-cosine", "cpu-small-v2-recovery-cosine", n % 2 == 0)
    assert "## The snapshot protocol's candidate (`prior/recovery-cosine`, seed 0, final) against cpu-small-v1" in (
        "\n".join(snapshot_rows(cfg)))
    for name, minutes in (("heldout", 3.0), ("data/recovery", 6.0)):
        (Path(cfg.results) / name).mkdir(parents=True, exist_ok=True)
        (Path(cfg.results) / name / "DONE").write_text(json.dumps({"core_minutes": minutes}))
    (Path(cfg.results) / "prior/recovery-cosine/DONE").write_text(json.dumps({"core_minutes": 51.0}))
    assert ("its training path (`heldout`, `data/recovery`, `prior/recovery-cosine`): 1.00 CPU-core-hours"
            in "\n".join(snapshot_rows(cfg)))
    assert "against an earlier candidate" not in "\n".join(snapshot_rows(cfg))
    _records(cfg, "benchmark/v2-recovery-4x", "cpu-small-v2-recovery-4x", n % 4 == 0)   # an earlier candidate
    assert ("- on the benchmark, against an earlier candidate: recovery-cosine − recovery-4x = +25.0 ["
            in "\n".join(snapshot_rows(cfg)))
    for seed, prior in list(snapshot_priors(cfg, "recovery-cosine").items())[:2]:  # now as low as recovery's
        _records(cfg, f"prior/{prior}/snapshot-1", f"v2-prior-{prior}-snapshot-1", n % 4 == 0)
        _records(cfg, f"prior/{prior}", f"v2-prior-{prior}", n % 2 == 0)
    assert snapshot_candidate(cfg) is None and "eval:benchmark/v2-recovery-cosine" not in build_snapshot_stages(cfg)


def test_the_noise_rows_compare_each_sampling_seed_with_the_recipes(tmp_path):
    cfg = _cfg(tmp_path)
    n = np.arange(40)
    _records(cfg, "prior/recovery", "v2-prior-recovery", n % 2 == 0)
    assert "sampling seed" not in "\n".join(snapshot_rows(cfg))  # nothing re-evaluated yet
    _records(cfg, "prior/recovery/noise-1", "v2-prior-recovery-noise-1", n % 4 == 0)
    text = "\n".join(snapshot_rows(cfg))
    assert "other sampling noise (the same starts; `navol bench eval --seed k`): 50.0 (seed 0), 25.0 (seed 1)" in text
    assert "sampling seed 1 − seed 0 = -25.0 [" in text and "sampling seed 2" not in text


def test_a_lever_at_one_seed_is_compared_there_but_is_not_a_candidate(tmp_path):
    cfg = _cfg(tmp_path)
    n = np.arange(40)
    for prior, final, snap in (("recovery", n % 2 == 0, n % 4 == 0), ("recovery-4x", n % 2 == 0, n % 2 == 0),
                               ("recovery-8x", n % 4 != 0, n % 4 != 0)):  # 37.5, 50, 75 % at seed 0
        _records(cfg, f"prior/{prior}", f"v2-prior-{prior}", final)
        _records(cfg, f"prior/{prior}/snapshot-1", f"v2-prior-{prior}-snapshot-1", snap)
    text = "\n".join(snapshot_rows(cfg))
    assert "at seed 0 only, both checkpoints (one seed: not a candidate yet): recovery-8x − recovery = +37.5 [" in text
    assert "recovery-8x − recovery-4x = +25.0 [" in text and "recovery-4x − recovery = +12.5" in text
    assert snapshot_candidate(cfg) is None and "recovery-4x − recovery-4x" not in text


def test_a_scale_lever_at_two_seeds_is_also_compared_with_the_rung_it_varies(tmp_path):
    cfg = _cfg(tmp_path)
    n = np.arange(40)
    for lever, ok in (("recovery", n % 2 == 0), ("recovery-4x", n % 4 != 0), ("recovery-8x", n % 8 != 0)):
        for prior in list(snapshot_priors(cfg, lever).values())[:2]:  # seeds 0 and 1: 50, 75, 87.5 %
            _records(cfg, f"prior/{prior}", f"v2-prior-{prior}", ok)
            _records(cfg, f"prior/{prior}/snapshot-1", f"v2-prior-{prior}-snapshot-1", ok)
    text = "\n".join(snapshot_rows(cfg))
    assert "- over seeds 0, 1 and both checkpoints: recovery-8x − recovery = +37.5 [" in text
    assert "- over seeds 0, 1 and both checkpoints: recovery-8x − recovery-4x = +12.5 [" in text
    assert "at seed 0 only" not in text and snapshot_candidate(cfg) == "recovery-8x"


def test_a_fresh_clone_evaluates_the_snapshot_from_the_finished_priors_kept_copy(tmp_path):
    import shutil
    cfg = _cfg(tmp_path)
    stages = {**build_lever_stages(cfg, None), **build_snapshot_stages(cfg)}
    seen = []

    def execute(argv, log, on_start):
        if argv[:2] == ["data", "collect"]:
            out = Path(argv[argv.index("--out") + 1])
            out.mkdir(parents=True, exist_ok=True)
            (out / "manifest.json").write_text("{}")
        elif argv[:2] == ["train", "offline"]:
            run = Path(argv[argv.index("--run-root") + 1]) / argv[argv.index("--run-name") + 1]
            (run / "config.json").parent.mkdir(parents=True, exist_ok=True)
            (run / "config.json").write_text("{}")
            for it in (3750, 3882):
                ck = run / "checkpoints" / f"iter-{it:06d}"
                (ck / "training_state").mkdir(parents=True)
                (ck / "model.safetensors").write_text(str(it))
        else:
            ck = Path(argv[argv.index("--agent") + 1].split(":", 1)[1].split("@")[0])
            seen.append((ck / "model.safetensors").read_text())
            Path(argv[argv.index("--out") + 1]).mkdir(parents=True, exist_ok=True)
        return 0, 1.0, 1.0

    def runner():
        return StageRunner(stages, cfg.results, cfg.work, execute=execute, echo=lambda s: None)

    runner().run(["heldout", "data/recovery", "prior/recovery"])
    kept = Path(cfg.results) / "prior/recovery/resume/checkpoints"
    assert sorted(p.name for p in kept.iterdir()) == ["iter-003750", "iter-003882"]
    assert not list(kept.glob("*/training_state"))  # kept for the snapshot: the model only
    shutil.rmtree(cfg.work)  # the next sitting: a fresh clone
    runner().run(["eval:prior/recovery/snapshot-1"])
    assert seen == ["3750"]
    assert not (Path(cfg.results) / "prior/recovery/resume").exists()  # its use is over
    runner().run(["prior/recovery-seed1"])  # its snapshot evaluation is still to run: kept too
    assert (Path(cfg.results) / "prior/recovery-seed1/resume").exists()
