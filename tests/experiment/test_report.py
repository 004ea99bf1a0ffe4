"""The report turns a tiny fixture of record CSVs into its tables, with the right signs."""

import json
from pathlib import Path

import numpy as np
import pytest

from navol.bench.records import EpisodeRecord, ResultSet, write_records
from navol.errors import InputError
from navol.experiment.plan import ExperimentConfig, build_stages
from navol.experiment.report import write_report
from navol.experiment.statistics import arm_estimate, paired_estimate, t_interval, words


def _set(agent, success):
    recs = []
    for i, s in enumerate(int(x) for x in success):
        scene = f"home-{1000001 + i % 2}"
        recs.append(EpisodeRecord(scene, i, "easy", 3, 0.0, 0.0, 3.0, 0.0, bool(s), 0.9 * s, 0.8 * s, 3.0, 3.0,
                                  3.3, 0.2 if s else 2.0, 1, "arrive" if s else "stuck", 10, 1.5, 0.1))
    return ResultSet(agent, "tiny-bench", recs)


def test_paired_estimate_signs_and_seed_interval():
    a = [_set("O", [0, 0, 1, 0, 0, 1, 0, 0]), _set("O", [0, 1, 0, 0, 0, 0, 1, 0])]
    b = [_set("N", [1, 1, 1, 0, 1, 1, 0, 1]), _set("N", [1, 1, 1, 1, 0, 1, 1, 0])]
    d = paired_estimate(a, b)
    assert d.mean == pytest.approx(np.mean([e.mean for e in d.per_seed]))
    assert d.mean > 0 and d.n_seeds == 2
    assert words("N", "O", d).startswith("N − O = +")
    assert "N higher" in words("N", "O", d)
    assert "N lower" in words("N", "O", paired_estimate(b, a)) or "O" in words("N", "O", paired_estimate(b, a))
    assert paired_estimate(b, a).mean == pytest.approx(-d.mean)
    lo, hi = t_interval([0.2, 0.4])
    assert lo < 0.3 < hi and hi - lo == pytest.approx(2 * 12.706 * np.std([0.2, 0.4], ddof=1) / np.sqrt(2))
    assert np.isnan(t_interval([0.5])[0])
    est = arm_estimate(b)
    assert est.episodes[0] <= est.mean <= est.episodes[1]


def test_several_sets_of_a_seed_count_as_one_seed_in_the_seed_interval():
    sets = [_set("A", [1, 1, 0, 0]), _set("A", [1, 0, 0, 0]), _set("A", [1, 1, 1, 0]), _set("A", [1, 1, 1, 1])]
    est = arm_estimate(sets, seeds=[0, 0, 1, 1])  # two seeds, two snapshots each
    seed_means = [np.mean([e.mean for e in est.per_seed[:2]]), np.mean([e.mean for e in est.per_seed[2:]])]
    assert est.n_seeds == 2 and est.mean == pytest.approx(np.mean(seed_means))
    assert est.seeds == pytest.approx(t_interval(seed_means))
    assert est.episodes == arm_estimate(sets).episodes  # every set counts once over the episodes
    ref = [_set("B", [0, 0, 0, 0])] * 4
    d = paired_estimate(ref, sets, seeds=[0, 0, 1, 1])
    assert d.n_seeds == 2 and d.mean == pytest.approx(est.mean) and "over 2 seeds [" in words("A", "B", d)
    with pytest.raises(InputError, match="as many result sets"):
        arm_estimate(sets[:3], seeds=[0, 0, 1])
    with pytest.raises(InputError, match="3 training seeds named for 4"):
        arm_estimate(sets, seeds=[0, 0, 1])


def test_report_tables_from_fixture_csvs(tmp_path):
    cfg = ExperimentConfig(results=str(tmp_path / "res"), work=str(tmp_path / "work"), seeds=(0, 1))
    stages = build_stages(cfg, "latest")
    rng = np.random.default_rng(0)
    rates = {"O": 0.2, "N-latest": 0.7, "B": 0.4, "S": 0.3}
    res = Path(cfg.results)
    for arm, p in rates.items():
        for k in (0, 1):
            d = res / f"{arm}/seed-{k}"
            (d / "eval").mkdir(parents=True)
            (d / "DONE").write_text(json.dumps({"commands": [f"navol train {arm}"], "core_minutes": 40.0}))
            write_records(d / "eval" / f"{arm}-seed{k}.csv", _set(f"{arm}-seed{k}", rng.random(40) < p))
            if (arm, k) != ("S", 1):  # S/seed-1's evaluation has not finished: its file is not read
                (d / "eval" / "DONE").write_text("{}")
    out = write_report(cfg, stages, "latest", tmp_path / "docs" / "results.md")
    text = out.read_text()
    assert "| O: offline prior" in text and "| N: NavOL online from O (latest rule)" in text
    line = next(x for x in text.splitlines() if x.startswith("- N − O = "))
    assert "+" in line.split("=")[1][:3] and "N higher" in line
    line = next(x for x in text.splitlines() if x.startswith("- S − O = "))
    assert any(w in line for w in ("S higher", "S lower", "no difference"))
    assert "navol train O" in text  # the commands, from DONE
    s_rows = [x for x in text.split("## Per seed")[1].splitlines() if x.startswith("| S: online from scratch")]
    assert [x.split(" | ")[1] for x in s_rows] == ["0", "1"]  # seed 0 only; then "1 seed" across seeds
    assert "N − B > 0" in text and "not evaluated yet" not in text.split("## What reproduced")[1].split("\n")[1]


def test_compute_table_counts_killed_attempts_once_and_names_wall_charges(tmp_path):
    from navol.experiment.ledger import write_step_record
    cfg = ExperimentConfig(results=str(tmp_path / "res"), work=str(tmp_path / "work"), seeds=(0,))
    stages = build_stages(cfg, "latest")
    res = Path(cfg.results)
    for arm, extra in (("N-latest", {"killed_attempt_s": 600.0}),  # an old record: charged at wall
                       ("B", {"killed_attempt_s": 300.0, "killed_attempt_wall_s": 900.0})):  # CPU beats
        d = res / f"{arm}/seed-0"
        d.mkdir(parents=True)
        (d / "DONE").write_text(json.dumps({"commands": ["navol x"], "core_minutes": 1.0}))
        step = next(s for s in stages[f"{arm}/seed-0"].steps if s.kind != "collect")
        wall = 1200.0 + extra.get("killed_attempt_wall_s", extra["killed_attempt_s"])
        write_step_record(d, step.name, ["train"], 1, wall, 1200.0, extra)
        (d / "metrics.jsonl").write_text('{"step": 7}\n')
    text = write_report(cfg, stages, "latest", tmp_path / "results.md").read_text()
    row = next(x for x in text.splitlines() if x.startswith("| N-latest/seed-0 |"))
    assert "30.0 min (30.0 wall, 7 updates)" in row  # (1200 + 600) s charged; the wall counted once
    row = next(x for x in text.splitlines() if x.startswith("| B/seed-0 |"))
    assert "25.0 min (35.0 wall, 7 updates)" in row  # (1200 + 300 CPU) s charged; 2100 s wall
    note = next(x for x in text.splitlines() if x.startswith("Killed attempts are charged"))
    assert "N-latest/seed-0 train (10.0 min)" in note and "B/seed-0" not in note


def test_the_status_projects_what_is_left_from_finished_stages_of_the_same_kind(tmp_path):
    from navol.experiment.ledger import write_step_record
    from navol.experiment.compute import _projection
    cfg = ExperimentConfig(results=str(tmp_path / "res"), work=str(tmp_path / "work"), seeds=(0, 1), budget_unit="cpu")
    stages = build_stages(cfg, "replay")
    res = Path(cfg.results)

    def finish(name, minutes, sub=""):
        d = res / name / sub if sub else res / name
        d.mkdir(parents=True, exist_ok=True)
        write_step_record(d, "train", ["x"], 1, 60.0 * minutes, 60.0 * minutes)
        (d / "DONE").write_text("{}")
    finish("N-replay/seed-0", 40.0)
    finish("N-latest/seed-0", 44.0)
    finish("N-replay/seed-0", 50.0, "eval")  # an evaluation with learning curves
    done = ["N-replay/seed-0", "N-latest/seed-0", "eval:N-replay/seed-0"]
    todo = ["N-replay/seed-1", "N-rho1/seed-0", "eval:N-latest/seed-0", "S/seed-0"]
    text = _projection(res, stages, done, todo)
    # two N stages at the N mean (42), an evaluation with curves at 50, S at its budget (40; O not charged yet)
    left = (2 * 42.0 + 50.0 + 40.0) / 60
    assert f"Spent so far: {134 / 60:.1f} CPU-core-hours" in text and f"about {left:.1f} more at the mean" in text
    assert f"about {(134 / 60 + left):.0f} core-hours" in text
    work = build_stages(cfg.with_overrides(budget_unit="work"), "replay")  # S: what O and N cost
    finish("O/seed-0", 30.0)
    text = _projection(res, work, done + ["O/seed-0"], ["S/seed-1"])
    assert f"about {(30.0 + 42.0) / 60:.1f} more at the mean" in text
    d = res / "N-latest/seed-0"  # the N stage that finished last sets the latest machine's speed
    (d / "DONE").write_text(json.dumps({"finished": "2030-01-01T00:00:00"}))
    text = _projection(res, work, done + ["O/seed-0"], ["S/seed-1"])
    assert f"latest machine), about {(30.0 + 44.0) / 60:.1f} more" in text
    full = float(text.split("its kind: about ")[1].split(" core-hours")[0])  # every stage again, from nothing
    n_online = sum(1 for n in work if not n.startswith("eval:") and work[n].arm.startswith("N-"))
    assert full >= (n_online * 44.0 + 30.0 * len(cfg.seeds)) / 60 - 0.05
    from navol.experiment.compute import _kind
    assert _kind("eval:critic", work) != _kind("eval:N-rho1/seed-0", work)  # 8 samples a step: its own cost
    text = _projection(res, work, done + ["O/seed-0"], [])
    assert text.startswith(f"Spent: {(134 + 30) / 60:.1f} CPU-core-hours, every stage done.") and "from nothing" in text


def test_failures_are_tabled_by_cause_and_unlabelled_records_named():
    import dataclasses

    from navol.experiment.report import _failure_table
    s = _set("N-replay-seed0", [1, 0, 0, 0, 1])
    causes = iter(["pressed", "pressed", "timeout"])
    labelled = ResultSet(s.agent, s.benchmark, [r if r.success else dataclasses.replace(
        r, failure=next(causes), termination="stuck") for r in s.records])
    results = {"N-replay": {0: labelled}, "O": {0: _set("O-seed0", [0, 1, 0, 0, 0])}}
    lines = _failure_table(results, [("O", "O"), ("N-replay", "N")])
    row = next(x for x in lines if x.startswith("| N | 0 |"))
    assert row == "| N | 0 | 3 | 2 (67 %) | 0 (0 %) | 0 (0 %) | 0 (0 %) | 1 (33 %) |"
    assert not any(x.startswith("| O |") for x in lines) and lines[-1].endswith("O/seed-0.")


def test_the_compute_table_names_each_stage_budget_from_its_commands():
    from navol.experiment.compute import _budget_text
    cpu = {"commands": ["navol data collect --out d", "navol train offline --steps 1000000 --time-limit-clock cpu"],
           "budget_core_minutes": 40.0}
    assert _budget_text(cpu) == "40 CPU-min"
    assert _budget_text({"commands": ["navol train offline --steps 1000000 --time-limit-min 25"]}) == "25 wall-min"
    assert _budget_text({"commands": ["navol train online --iterations 66 --seed 2"]}) == "66 updates"
    assert _budget_text({"commands": ["navol policy validate a b"]}) == "–"


def test_a_difference_that_rounds_to_zero_is_written_as_none():
    from navol.bench.metrics import Estimate
    text = words("N", "O", Estimate(-0.00004, -0.018, 0.018, 800, 0.95))
    assert text.startswith("N − O = +0.0 [-1.8, +1.8]") and "no difference" in text
    assert words("N", "O", Estimate(-0.048, -0.068, -0.026, 800, 0.95)).startswith("N − O = -4.8 [-6.8, -2.6] SR points: N lower")


def test_the_ablation_verdict_counts_variants_below_n_and_writes_the_critic_sign(tmp_path):
    from navol.experiment.plan import ABLATIONS
    from navol.experiment.report import PAPER_ABLATIONS, _ablation_verdicts

    base = np.arange(200) % 2 == 0  # N solves half the episodes
    results = {"N-replay": {0: _set("N-replay-seed0", base)},
               "N-rho1": {0: _set("N-rho1-seed0", np.zeros(200, bool))},  # far below N
               "N-T16": {0: _set("N-T16-seed0", np.ones(200, bool))},  # far above N
               "N-nopost": {0: _set("N-nopost-seed0", base)}}  # the same as N
    lines = _ablation_verdicts(results, "N-replay")
    assert "**not reproduced** (3 of 7 evaluated" in lines[0]
    assert "below N with the CI below 0: 1 (rho = 1" in lines[0]
    assert "above N with the CI above 0: 1 (rollout" in lines[0]
    assert lines[0].index("rho = 1 (no expert execution) -50.0") < lines[0].index("rollout T = 16 (halved) +50.0")
    assert "critic" in lines[1] and "not evaluated yet" in lines[1]
    results["critic"] = {0: _set("N-replay-seed0-critic", np.ones(200, bool))}
    results.update({a: {0: _set(f"{a}-seed0", np.zeros(200, bool))} for a in PAPER_ABLATIONS})
    lines = _ablation_verdicts(results, "N-replay")
    assert "**reproduced** (7 of 7" in lines[0] and set(PAPER_ABLATIONS) <= set(ABLATIONS)
    assert "**reproduced** (with − without = +50.0" in lines[1] and "with higher" in lines[1]
    assert "training-run noise" not in lines[0]  # one seed of N: no spread to compare with
    results["N-replay"][1] = _set("N-replay-seed1", np.arange(200) % 4 == 0)  # N's seeds 25 points apart
    line = _ablation_verdicts(results, "N-replay")[0]
    assert "N's own 2 seeds lie 25.0 points apart" in line and "less far apart than the largest difference here (50.0)" in line
