"""The cpu-small-v2 lever study: its stages, the choice on validation records, and its report."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from navol.bench.records import write_records
from navol.experiment.lever_report import lever_report
from navol.experiment.levers import (FIXED, LEVERS, ONLINE, ROUND2, SEEDS, LeverStudyConfig, build_lever_stages,
                                     choose_lever, choose_v2, chosen_lever, chosen_v2, round2_candidate)
from navol.policy.checkpoint import load_checkpoint
from tests.experiment.test_report import _set

ROOT = Path(__file__).resolve().parents[2]


def _cfg(tmp_path):
    return LeverStudyConfig(results=str(tmp_path / "res"), work=str(tmp_path / "work"))


def _argv(stage):
    return [a for st in stage.steps for a in st.argv]


def test_levers_differ_only_in_their_lever(tmp_path):
    stages = build_lever_stages(_cfg(tmp_path), None)
    assert "online" not in stages and "eval:benchmark/v2" not in stages  # nothing past the choice yet
    v1 = _argv(stages["eval:benchmark/v1"])  # v1 needs no lever; its paths are kept for the failure pictures
    assert stages["eval:benchmark/v1"].needs == () and v1[v1.index("--keep-trajectories") + 1] == "true"
    val1 = _argv(stages["eval:validation/v1"])  # the same policy where the levers are compared, a reference
    assert val1[val1.index("--benchmark") + 1] == "benchmarks/navol-val-v1" and "--agent" in val1
    assert any(a.startswith("policy:checkpoints/cpu-small-v1@num_samples=1") for a in val1)
    base, rec = _argv(stages["data/base"]), _argv(stages["data/recovery"])
    for argv in (base, rec):  # both datasets carry the rays: base and rays train on the same samples
        assert argv[argv.index("--rays.num-rays") + 1] == "16"
    flags = ["--env.sampler.contact-start-prob", "0.25", "--env.expert.max-bearing-deg", "100"]
    assert rec == [a.replace("data/base", "data/recovery") for a in base] + flags
    p_base, p_rays = _argv(stages["prior/base"]), _argv(stages["prior/rays"])
    assert p_rays == [a.replace("prior/base", "prior/rays") for a in p_base] + ["--aux-rays", "true"]
    assert p_base[p_base.index("--data") + 1] == p_rays[p_rays.index("--data") + 1]
    for lever, (data, _) in LEVERS.items():
        st = stages[f"prior/{lever}"]
        assert st.budget_min == 0.0 and st.needs == ("heldout", f"data/{data}")  # a work budget, the same for all
        train = _argv(st)
        assert train[train.index("--steps") + 1] == "3882"
        ev = _argv(stages[f"eval:prior/{lever}"])
        assert ev[ev.index("--benchmark") + 1] == "benchmarks/navol-val-v1"  # never the benchmark


def test_round_two_varies_the_chosen_lever_one_factor_at_a_time(tmp_path):
    stages = build_lever_stages(_cfg(tmp_path), None)
    rec, fixed, big = (_argv(stages[f"data/{d}"]) for d in ("recovery", "recovery-fixed", "recovery-2x"))
    assert fixed == [a.replace("data/recovery", "data/recovery-fixed") for a in rec] + list(FIXED)
    assert [a.replace("data/recovery-2x", "data/recovery") for a in big] == [
        "3000" if a == "1500" else a for a in rec]  # twice the collection steps, else the same
    p_rec, p_big = _argv(stages["prior/recovery"]), _argv(stages["prior/recovery-2x"])
    assert [a.replace("recovery-2x", "recovery") for a in p_big] == ["7764" if a == "3882" else a for a in p_rec]
    big4 = _argv(stages["data/recovery-4x"])
    assert big4[big4.index("--num-steps") + 1] == "6000" and "--env.sampler.contact-start-prob" in big4
    c50, d90 = _argv(stages["data/recovery-contact50"]), _argv(stages["data/recovery-dart90"])
    assert ["0.25" if a == "0.5" else a.replace("data/recovery-contact50", "data/recovery") for a in c50] == rec
    i = d90.index("--noise.max-deg") + 1  # twice the DART noise bound, else the same
    assert d90[i] == "90" and [a.replace("data/recovery-dart90", "data/recovery") for a in d90[:i] + d90[i + 1:]] == (
        rec[:i] + rec[i + 1:]) and rec[i] == "45"
    for lever, (data, _) in ROUND2.items():
        assert stages[f"prior/{lever}"].needs == ("heldout", f"data/{data}")
    mem, mem1 = _argv(stages["prior/recovery-mem4"]), _argv(stages["prior/recovery-mem4-seed1"])
    assert [a.replace("prior/recovery-mem4", "prior/recovery") for a in mem] == p_rec + [
        "--memory-size", "4", "--memory-stride", "7"]  # the same data and updates, another network
    assert mem1[mem1.index("--memory-stride") + 1] == "7" and mem1[mem1.index("--seed") + 1] == "1"
    p8 = _argv(stages["prior/recovery-patch8"])
    assert [a.replace("prior/recovery-patch8", "prior/recovery") for a in p8] == p_rec + ["--patch", "8"]
    ctg, ctg_data = _argv(stages["prior/recovery-ctg"]), _argv(stages["data/recovery-ctg"])
    assert [a.replace("recovery-ctg", "recovery") for a in ctg] == p_rec + ["--aux-ctg", "true"]
    assert [a.replace("data/recovery-ctg", "data/recovery") for a in ctg_data] == rec + ["--ctg.num-bearings", "16"]
    ema = _argv(stages["prior/recovery-ema"])
    assert [a.replace("prior/recovery-ema", "prior/recovery") for a in ema] == p_rec + ["--ema-power", "0.75"]
    cos = _argv(stages["prior/recovery-cosine"])
    assert [a.replace("prior/recovery-cosine", "prior/recovery") for a in cos] == p_rec + ["--lr-schedule", "cosine"]
    lr = _argv(stages["prior/recovery-lr1e-3"])
    assert [a.replace("prior/recovery-lr1e-3", "prior/recovery") for a in lr] == [
        "1e-3" if a == "5e-4" else a for a in p_rec]  # twice the rate, else the same
    p4, d4, s4 = (_argv(stages[f"prior/{lv}"]) for lv in ("recovery-4x", "recovery-4x-data", "recovery-4x-steps"))
    assert [a.replace("recovery-4x-data", "recovery-4x") for a in d4] == [  # its data, recovery's updates
        "3882" if a == "15528" else a for a in p4]
    assert [a.replace("prior/recovery-4x-steps", "prior/recovery") for a in s4] == [  # recovery's data, 4x's updates
        "15528" if a == "3882" else a for a in p_rec]
    assert stages["prior/recovery-4x-data"].needs == ("heldout", "data/recovery-4x")
    many = _argv(stages["data/recovery-4x-scenes160"])  # recovery-4x's data over four times the scenes
    i = big4.index("--scenes.num-scenes") + 1
    assert [a.replace("data/recovery-4x-scenes160", "data/recovery-4x") for a in many] == [
        "160" if j == i else a for j, a in enumerate(big4)] and big4[i] == "40"
    assert _argv(stages["prior/recovery-4x-scenes160"]) == [a.replace("recovery-4x", "recovery-4x-scenes160")
                                                            for a in p4]
    m4 = _argv(stages["prior/recovery-4x-mem4"])  # recovery-4x's data and updates with a strided frame memory
    assert [a.replace("prior/recovery-4x-mem4", "prior/recovery-4x") for a in m4] == p4 + [
        "--memory-size", "4", "--memory-stride", "7"] and stages["prior/recovery-4x-mem4"].needs == (
        "heldout", "data/recovery-4x")
    n4 = _argv(stages["prior/recovery-4x-near4"])  # recovery-4x's data and updates, near-obstacle samples weighted
    assert [a.replace("prior/recovery-4x-near4", "prior/recovery-4x") for a in n4] == p4 + ["--near-weight", "4"]
    c4 = _argv(stages["prior/recovery-4x-critic4"])  # recovery-4x's data and updates, the critic every 4th update
    assert [a.replace("prior/recovery-4x-critic4", "prior/recovery-4x") for a in c4] == p4 + ["--critic-every", "4"]
    d16, p16 = _argv(stages["data/recovery-16x"]), _argv(stages["prior/recovery-16x"])
    assert [a.replace("data/recovery-16x", "data/recovery") for a in d16] == [  # 16x the steps, half-precision depth
        "24000" if a == "1500" else a for a in rec] + ["--depth-dtype", "float16"]
    assert [a.replace("recovery-16x", "recovery") for a in p16] == [  # 16x the updates, images memory-mapped
        "62112" if a == "3882" else a for a in p_rec] + ["--data-mmap", "true"]
    again = _argv(stages["prior/recovery-dart90-seed1"])
    assert again[again.index("--data") + 1].endswith("data/recovery-dart90") and again[again.index("--seed") + 1] == "1"
    assert chosen_lever(_cfg(tmp_path)) is None  # round 2 is not part of round 1's choice
    for name, (lever, seed) in SEEDS.items():  # the same lever's prior, another training seed
        again, first = _argv(stages[f"prior/{name}"]), _argv(stages[f"prior/{lever}"])
        assert [a.replace(f"prior/{name}", f"prior/{lever}") for a in again] == [
            str(seed) if i == first.index("--seed") + 1 else a for i, a in enumerate(first)]


def test_choice_goes_to_the_best_and_ties_to_the_simpler():
    assert choose_lever({"base": 0.4, "recovery": 0.5, "rays": 0.45, "recovery-rays": 0.5}) == "recovery"
    assert choose_lever({"base": 0.5, "rays": 0.5}) == "base"
    with pytest.raises(ValueError):
        choose_lever({})
    assert choose_v2({"online": 0.6, "online-fixed": 0.6, "prior/recovery": 0.6}) == "prior/recovery"
    assert choose_v2({"online": 0.6, "online-fixed": 0.6, "prior/recovery": 0.5}) == "online"
    assert choose_v2({"online": 0.6, "online-fixed": 0.65, "prior/recovery": 0.5}) == "online-fixed"


def _evaluated(cfg, rates, kind="prior"):
    rng = np.random.default_rng(1)
    res = Path(cfg.results)
    for name, p in rates.items():
        stage, label = (f"prior/{name}", f"v2-prior-{name}") if kind == "prior" else (name, f"v2-{name}")
        d = res / stage
        (d / "eval").mkdir(parents=True)
        (d / "DONE").write_text(json.dumps({"commands": [f"navol train {kind} {name}"], "core_minutes": 39.5}))
        (d / "metrics.jsonl").write_text(json.dumps({"diag/ade_near": 0.3}) + "\n"
                                         + json.dumps({"diag/ade_near": 0.2125, "step": 9}) + "\n")
        (d / "eval" / "DONE").write_text(json.dumps({"commands": [f"navol bench eval {name}"]}))
        write_records(d / "eval" / f"{label}.csv", _set(label, rng.random(60) < p))


def test_the_online_stage_continues_the_chosen_prior_with_its_flags(tmp_path):
    cfg = _cfg(tmp_path)
    _evaluated(cfg, {"base": 0.2, "recovery": 0.9, "rays": 0.3})
    assert chosen_lever(cfg) is None  # one lever is not evaluated yet
    _evaluated(cfg, {"recovery-rays": 0.25})
    assert chosen_lever(cfg) == "recovery"
    stages = build_lever_stages(cfg, "recovery")
    assert "eval:benchmark/v2" not in stages  # the online runs are not compared yet
    on, fixed = _argv(stages["online"]), _argv(stages["online-fixed"])
    assert on[on.index("--init") + 1].endswith("prior/recovery/checkpoint")
    assert on[on.index("--replay-data") + 1].endswith("data/recovery")
    assert on[on.index("--env.sampler.contact-start-prob") + 1] == "0.25"
    assert stages["online"].budget_min == 0.0 and stages["online"].curve
    assert on[on.index("--iterations") + 1] == "329"
    # the two online runs differ only in the embodiment (and where they write)
    assert [a.replace("work/online-fixed", "work/online") for a in fixed] == on + list(ONLINE["online-fixed"])
    for flag in ("--env.randomize.agent-size", "--env.randomize.camera-height", "--env.randomize.camera-pitch"):
        assert fixed[fixed.index(flag) + 1] == "false" and flag not in on
    text = lever_report(cfg, stages)
    assert "Chosen (highest validation SR, ties to the simpler): **recovery**" in text
    row = next(x for x in text.splitlines() if x.startswith("| recovery |"))
    assert "recovery − base = +" in row and "recovery higher" in row and "| 39.5 |" in row
    assert row.count(" / ") == 4 and "| 0.212 |" in row  # failures by cause; the last held-out ade_near
    assert "navol train prior base" in text  # the commands, from DONE
    _evaluated(cfg, {"online": 0.5, "online-fixed": 0.95}, kind="online")
    assert chosen_v2(cfg) == "online-fixed"
    stages = build_lever_stages(cfg, "recovery", v2=chosen_v2(cfg))
    v1, v2 = _argv(stages["eval:benchmark/v1"]), _argv(stages["eval:benchmark/v2"])
    assert v1[v1.index("--benchmark") + 1] == v2[v2.index("--benchmark") + 1] == "benchmarks/navol-procedural-v1"
    assert "policy:checkpoints/cpu-small-v1@num_samples=1,rank=false,sampler=ddpm,steps=10" in v1
    assert any("online-fixed/checkpoint@" in a for a in v2) and stages["eval:benchmark/v2"].needs == ("online-fixed",)
    text = lever_report(cfg, stages)
    assert "online-fixed − online = +" in text and "**online-fixed**" in text
    row = next(x for x in text.splitlines() if x.startswith("| online-fixed |"))
    assert "benchmark's robot and camera" in row and "online-fixed − prior recovery = +" in row
    assert "## Training cost" not in text  # the path's datasets have no DONE here yet
    res = Path(cfg.results)
    for name, minutes in (("heldout", 0.5), ("data/recovery", 2.0)):
        (res / name).mkdir(parents=True)
        (res / name / "DONE").write_text(json.dumps({"core_minutes": minutes}))
    run = {"core_minutes": 60.0, "train_seconds": 3000.0, "checkpoint": "iter-000329",
           "curve": [{"name": "c1", "checkpoint": "iter-000110", "train_seconds": 1000.0}]}
    (res / "online-fixed" / "DONE").write_text(json.dumps(run))
    text = lever_report(cfg, stages)
    rows = {x.split(" |")[0]: x for x in text.splitlines() if x.startswith("| prior/recovery |") or "iter-000" in x}
    assert "| 0.70 |" in rows["| prior/recovery"]  # 0.5 + 2.0 + 39.5 core-minutes
    assert "| 1.03 | not evaluated yet |" in rows["| online-fixed c1 (iter-000110)"]  # 42 + 60 / 3
    assert "| 1.70 |" in rows["| round 1's v2: online-fixed (iter-000329)"]
    assert "round 1's v2 path: 1.70 CPU-core-hours" in text
    # an online run below the prior on validation: v2 is the prior itself
    for name in ONLINE:
        write_records(res / name / "eval" / f"v2-{name}.csv", _set(f"v2-{name}", np.arange(60) < 3))
    assert chosen_v2(cfg) == "prior/recovery"
    stages = build_lever_stages(cfg, "recovery", v2=chosen_v2(cfg))
    assert any("prior/recovery/checkpoint@" in a for a in _argv(stages["eval:benchmark/v2"]))
    text = lever_report(cfg, stages)
    assert "| round 1's v2: prior/recovery | 0.70 |" in text and "round 1's v2 path: 0.70 CPU-core-hours" in text
    assert "| recovery-fixed | recovery-fixed | 3882 | not evaluated yet |" in text
    _evaluated(cfg, {"recovery-fixed": 0.99})
    assert chosen_lever(cfg) == "recovery"  # round 2 does not move round 1's choice
    row = next(x for x in lever_report(cfg, stages).splitlines() if x.startswith("| recovery-fixed |"))
    assert "recovery-fixed − recovery = +" in row and "| 39.5 |" in row
    (res / "data" / "recovery-fixed").mkdir(parents=True)
    (res / "data" / "recovery-fixed" / "DONE").write_text(json.dumps({"core_minutes": 2.0}))
    assert "| prior/recovery-fixed | 0.70 |" in lever_report(cfg, stages)  # on the cost curve: its own data
    _bench(cfg, {"v2-recovery-fixed": ("cpu-small-v2-recovery-fixed", 0.75)})  # shipped, run on the benchmark
    plot = tmp_path / "docs" / "cost.png"
    text = lever_report(cfg, stages, shipped="recovery-fixed", plot=plot)
    row = next(x for x in text.splitlines() if x.startswith("| **shipped v2**: prior/recovery-fixed | 0.70 |"))
    assert row.split(" | ")[-1].startswith("75.0 [")  # its benchmark SR beside its validation SR
    assert ("the shipped v2's training path (`heldout`, `data/recovery-fixed`, `prior/recovery-fixed`): 0.70 "
            "CPU-core-hours") in text
    assert plot.stat().st_size > 10_000 and "![SR against CPU-core-hours](cost.png)" in text
    _evaluated(cfg, {"base-seed1": 0.3, "recovery-seed1": 0.8})
    text = lever_report(cfg, stages)
    assert "| recovery, seed 1 |" in text and "recovery seed 1 − seed 0 = " in text
    assert "over both seeds: recovery − base = +" in text and "over 2 seeds [" in text
    assert "recovery-contact50 − recovery" not in text.split("## Training-seed spread")[1]  # one seed only
    _evaluated(cfg, {"recovery-contact50": 0.95, "recovery-contact50-seed1": 0.9})
    text = lever_report(cfg, stages)
    assert "over both seeds: recovery-contact50 − recovery = +" in text
    assert "| recovery-contact50, seed 1 |" in text and "recovery-contact50 seed 1 − seed 0 = " in text
    assert "## cpu-small-v1 on the validation episodes" not in text
    d = Path(cfg.results) / "validation" / "v1" / "eval"
    d.mkdir(parents=True)
    (d / "DONE").write_text("{}")
    write_records(d / "cpu-small-v1.csv", _set("cpu-small-v1", np.arange(60) < 30))
    text = lever_report(cfg, stages)
    assert "## cpu-small-v1 on the validation episodes" in text and "recovery (seed 0) − cpu-small-v1 = " in text
    _evaluated(cfg, {"recovery-seed2": 0.6})  # a third seed of recovery only: recovery − base stays over 0 and 1
    text = lever_report(cfg, stages)
    assert "over both seeds: recovery − base = +" in text and "recovery's validation SR by training seed: " in text
    _evaluated(cfg, {"base-seed2": 0.2})
    text = lever_report(cfg, stages)
    assert "over seeds 0, 1, 2: recovery − base = +" in text and "over 3 seeds [" in text


def test_the_script_prints_its_commands_and_runs_nothing(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks/recipe_cpu_small_v2.py"), "--print",
                          "--results", str(tmp_path / "r"), "--work", str(tmp_path / "w")],
                         capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "[prior/recovery-rays] navol train offline" in out.stdout and "--aux-rays true" in out.stdout
    assert not (tmp_path / "r").exists() and not (tmp_path / "w").exists()


def _bench(cfg, rates):
    res = Path(cfg.results)
    for key, (name, p) in rates.items():
        d = res / "benchmark" / key / "eval"
        d.mkdir(parents=True, exist_ok=True)
        (d / "DONE").write_text("{}")
        write_records(d / f"{name}.csv", _set(name, np.arange(60) < p * 60))


def _recipe_module():
    import importlib.util
    spec = importlib.util.spec_from_file_location("recipe_cpu_small_v2", ROOT / "benchmarks/recipe_cpu_small_v2.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_export_writes_the_evaluated_inference_and_refuses_a_v2_that_does_not_beat_v1(tmp_path):
    cfg = _cfg(tmp_path)
    _evaluated(cfg, {"base": 0.2, "recovery": 0.9, "rays": 0.3, "recovery-rays": 0.25})
    _evaluated(cfg, {"online": 0.1, "online-fixed": 0.2}, kind="online")
    res = Path(cfg.results)
    for name in ("heldout", "data/recovery"):
        (res / name).mkdir(parents=True)
        (res / name / "DONE").write_text(json.dumps({"core_minutes": 1.5}))
    shutil.copytree(ROOT / "checkpoints" / "cpu-small-v1", res / "prior" / "recovery" / "checkpoint")
    cmd = [sys.executable, str(ROOT / "benchmarks/recipe_cpu_small_v2.py"), "--stage", "export", "--results",
           str(res), "--work", str(tmp_path / "w"), "--export-to", str(tmp_path / "v2"),
           "--calibration", "envs=2,steps=2,scenes_per_build=1,num_scenes=1"]
    _bench(cfg, {"v1": ("cpu-small-v1", 0.5), "v2": ("cpu-small-v2", 0.5)})
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode != 0 and "refused, v2 does not beat v1" in out.stderr and not (tmp_path / "v2").exists()
    _bench(cfg, {"v2": ("cpu-small-v2", 0.9)})
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    meta = json.loads((tmp_path / "v2" / "config.json").read_text())
    assert meta["config"]["inference"]["num_samples"] == 1 and meta["config"]["inference"]["rank"] is False
    cal = meta["calibration"]["navdp_value_offset"]  # measured anew for the exported weights and inference
    assert cal["envs"] == 2 and cal["plans"] == 4 and meta["config"]["inference"]["navdp_value_offset"] != 17.253
    assert cal["command"] == f"navol policy calibrate {tmp_path / 'v2'} --write"  # the final path, not the staging one
    assert "navdp_value_offset = " in out.stdout
    facts = json.loads((tmp_path / "v2" / "training.json").read_text())
    assert facts["checkpoint_of"] == "prior/recovery" and facts["core_hours"] == round((1.5 + 1.5 + 39.5) / 60, 2)
    assert "v2 higher" in facts["benchmark"]
    policy, state = load_checkpoint(tmp_path / "v2")
    assert state is None and policy.cfg.inference.num_samples == 1
    # a later round's candidate: its own benchmark records and training path
    cand = cmd + ["--candidate", "recovery-4x"]
    out = subprocess.run(cand, capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode != 0 and "--stage eval:benchmark/v2-recovery-4x" in out.stderr
    _bench(cfg, {"v2-recovery-4x": ("cpu-small-v2-recovery-4x", 0.9)})
    shutil.copytree(ROOT / "checkpoints" / "cpu-small-v1", res / "prior" / "recovery-4x" / "checkpoint")
    for name in ("data/recovery-4x", "prior/recovery-4x"):
        (res / name).mkdir(parents=True, exist_ok=True)
        (res / name / "DONE").write_text(json.dumps({"core_minutes": 30.0}))
    out = subprocess.run(cand, capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    facts = json.loads((tmp_path / "v2" / "training.json").read_text())
    assert facts["checkpoint_of"] == "prior/recovery-4x" and facts["core_hours"] == round(61.5 / 60, 2)
    assert facts["command"].endswith("--stage heldout,data/recovery-4x,prior/recovery-4x --jobs 2")
    assert facts["against_shipped"].startswith("recovery-4x − shipped recovery = ")   # it replaced round 1's
    # a successor that beats v1 but is worse than the shipped policy on the same episodes is refused
    _bench(cfg, {"v2-recovery-8x": ("cpu-small-v2-recovery-8x", 0.7)})
    shutil.copytree(ROOT / "checkpoints" / "cpu-small-v1", res / "prior" / "recovery-8x" / "checkpoint")
    out = subprocess.run(cmd + ["--candidate", "recovery-8x"], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode != 0 and "refused, the new policy is worse than the shipped one" in out.stderr
    assert json.loads((tmp_path / "v2" / "training.json").read_text())["lever"] == "recovery-4x"   # untouched
    out = subprocess.run(cmd + ["--candidate", "nope"], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode != 0 and "--candidate must be a round-2 lever" in out.stderr and "a round-4 online run" in out.stderr
    assert "or a round-5 arm" in out.stderr
    out = subprocess.run(cmd + ["--calibration", "envz=2"], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode != 0 and "--calibration: CalibrationConfig: unknown field 'envz'" in out.stderr
    before = {p.name: p.read_bytes() for p in (tmp_path / "v2").iterdir() if p.is_file()}
    _bench(cfg, {"v2-recovery-8x": ("cpu-small-v2-recovery-8x", 0.95)})   # better, but an invalid calibration
    out = subprocess.run(cmd + ["--candidate", "recovery-8x", "--calibration", "envs=0"], capture_output=True,
                         text=True, cwd=ROOT, timeout=120)
    assert out.returncode != 0 and "--calibration: " in out.stderr and "envs" in out.stderr
    recipe = _recipe_module()
    with pytest.MonkeyPatch.context() as mp:  # the calibration fails half-way through the export
        mp.setattr("navol.serve.calibration.closed_loop_values", lambda *a: (_ for _ in ()).throw(RuntimeError("x")))
        with pytest.raises(RuntimeError):
            recipe._export(cfg, tmp_path / "v2", "recovery-8x")
    assert {p.name: p.read_bytes() for p in (tmp_path / "v2").iterdir() if p.is_file()} == before  # untouched
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no staging copy left behind


def _export_later_round(tmp_path, arm: str, stage: str, path: tuple[str, ...]):
    """A later round's ``arm`` (checkpoint of ``stage``, training ``path``) exported with its own benchmark
    records; the missing records named first. Returns (cfg, recipe, results, export dir, calibration)."""
    from navol.serve.calibration import CalibrationConfig
    cfg, recipe = _cfg(tmp_path), _recipe_module()
    res, out = Path(cfg.results), tmp_path / "v2"
    cal = CalibrationConfig(envs=2, steps=2, scenes_per_build=1, num_scenes=1)
    _bench(cfg, {"v1": ("cpu-small-v1", 0.5)})
    with pytest.raises(SystemExit, match=f"--stage eval:benchmark/{arm}"):
        recipe._export(cfg, out, arm, cal)
    _bench(cfg, {arm: (f"cpu-small-v2-{arm}", 0.9)})
    shutil.copytree(ROOT / "checkpoints" / "cpu-small-v1", res / stage / "checkpoint")
    for name in path:
        (res / name).mkdir(parents=True, exist_ok=True)
        (res / name / "DONE").write_text(json.dumps({"core_minutes": 12.0}))
    recipe._export(cfg, out, arm, cal)
    facts = json.loads((out / "training.json").read_text())
    assert facts["lever"] == arm and facts["checkpoint_of"] == stage
    assert facts["command"].endswith(f"--stage {','.join(path)} --jobs 2") and facts["core_hours"] == 1.0
    assert "v2 higher" in facts["benchmark"] and "against_shipped" not in facts
    shutil.copytree(ROOT / "checkpoints" / "cpu-small-v1", res / "prior" / "recovery-8x" / "checkpoint")
    return cfg, recipe, res, out, cal


def test_export_takes_a_round_five_arm_with_its_own_records_and_training_path(tmp_path):
    path = ("heldout", "data/recovery-8x", "prior/recovery-8x", "data/recovery-4x", "cooldown/anneal-8x")
    cfg, recipe, res, out, cal = _export_later_round(tmp_path, "anneal-8x", "cooldown/anneal-8x", path)
    _bench(cfg, {"v2-recovery-8x": ("cpu-small-v2-recovery-8x", 0.95)})  # a later round-2 export compares with it
    shutil.move(res / "benchmark" / "anneal-8x", tmp_path / "aside")
    with pytest.raises(SystemExit, match=r"shipped policy's \(anneal-8x\) benchmark records are missing.*"
                                         r"--stage eval:benchmark/anneal-8x\)"):
        recipe._export(cfg, out, "recovery-8x", cal)
    shutil.move(tmp_path / "aside", res / "benchmark" / "anneal-8x")
    recipe._export(cfg, out, "recovery-8x", cal)
    assert json.loads((out / "training.json").read_text())["against_shipped"].startswith(
        "recovery-8x − shipped anneal-8x = ")


def test_export_takes_a_round_four_online_run_with_its_own_records_and_training_path(tmp_path):
    path = ("heldout", "data/recovery-8x", "prior/recovery-8x", "data/recovery", "online-8x-fixed")
    cfg, recipe, res, out, cal = _export_later_round(tmp_path, "online-8x-fixed", "online-8x-fixed", path)
    _bench(cfg, {"v2-recovery-8x": ("cpu-small-v2-recovery-8x", 0.6)})  # worse than the shipped run: refused
    with pytest.raises(SystemExit, match="refused, the new policy is worse than the shipped one"):
        recipe._export(cfg, out, "recovery-8x", cal)
    assert json.loads((out / "training.json").read_text())["lever"] == "online-8x-fixed"


def test_round_twos_candidate_needs_both_seeds_and_a_ci_above_zero_against_recovery(tmp_path):
    cfg = _cfg(tmp_path)
    two_seeded = [lv for lv in ROUND2 if any(x == lv for x, _ in SEEDS.values())]
    _evaluated(cfg, {"recovery": 0.5, "recovery-seed1": 0.45})
    _evaluated(cfg, {lv: 0.3 for lv in two_seeded[1:]} | {f"{lv}-seed1": 0.3 for lv in two_seeded[1:]})
    assert round2_candidate(cfg) is None  # the first lever has no records yet
    _evaluated(cfg, {two_seeded[0]: 0.3})
    assert round2_candidate(cfg) is None  # nor its second seed
    _evaluated(cfg, {f"{two_seeded[0]}-seed1": 0.3})
    assert round2_candidate(cfg) is None  # none is above recovery with a CI above 0
    best = two_seeded[-1]
    for name in (best, f"{best}-seed1"):  # much better at both seeds
        write_records(Path(cfg.results) / "prior" / name / "eval" / f"v2-prior-{name}.csv",
                      _set(f"v2-prior-{name}", np.arange(60) < 57))
    assert round2_candidate(cfg) == best
    stages = build_lever_stages(cfg, None, r2=best)
    ev = stages[f"eval:benchmark/v2-{best}"]
    argv = _argv(ev)
    assert ev.needs == (f"prior/{best}",) and argv[argv.index("--benchmark") + 1] == "benchmarks/navol-procedural-v1"
    assert any(f"prior/{best}/checkpoint@num_samples=1" in a for a in argv)
    assert "Round 2's candidate" not in lever_report(cfg, stages)  # not on the benchmark yet
    res = Path(cfg.results)
    _bench(cfg, {"v1": ("cpu-small-v1", 0.5), f"v2-{best}": (f"cpu-small-v2-{best}", 0.8)})
    text = lever_report(cfg, stages)
    assert f"## Round 2's candidate (`prior/{best}`) against cpu-small-v1" in text and "v2 − v1 = +" in text
    assert (res / "benchmark" / f"v2-{best}" / "eval" / f"cpu-small-v2-{best}.csv").is_file()
