"""The experiment plan: every arm trains on training seeds only; O's family is not the benchmark's."""

from pathlib import Path

import pytest

from navol.errors import ConfigError, InputError
from navol.experiment.plan import ABLATIONS, ExperimentConfig, build_stages, stage_dir
from navol.seeds import check_training_seeds
from navol.train.config import SceneSetConfig


def _flag(argv, name, default=None):
    argv = list(argv)
    return argv[argv.index(name) + 1] if name in argv else default


def _pools(stages):
    for st in stages.values():
        for step in st.steps:
            if step.argv[:2] in (("data", "collect"), ("train", "online")):
                yield st.arm, step


def test_every_arms_scenes_come_from_training_seeds():
    stages = build_stages(ExperimentConfig(), main_rule="latest")
    assert set(ABLATIONS) <= {s.arm for s in stages.values()}
    seen = set()
    for arm, step in _pools(stages):
        seed, n = int(_flag(step.argv, "--scenes.seed", 0)), int(_flag(step.argv, "--scenes.num-scenes", 10))
        check_training_seeds(range(seed, seed + n))  # raises on a reserved (benchmark) seed
        SceneSetConfig(seed=seed, num_scenes=n)  # the CLI accepts it
        seen.add(arm)
    assert {"heldout", "O", "N-latest", "N-replay", "B", "S", "N-rho1"} <= seen


def test_the_prior_family_differs_from_the_target_pool():
    stages = build_stages(ExperimentConfig(seeds=(0,)), main_rule=None)
    o = stages["O/seed-0"].steps[0].argv
    n = stages["N-latest/seed-0"].steps[0].argv
    b = stages["B/seed-0"].steps[0].argv
    o_seeds = range(int(_flag(o, "--scenes.seed")), int(_flag(o, "--scenes.seed")) + int(_flag(o, "--scenes.num-scenes")))
    n_seeds = range(int(_flag(n, "--scenes.seed")), int(_flag(n, "--scenes.seed")) + int(_flag(n, "--scenes.num-scenes")))
    assert not set(o_seeds) & set(n_seeds)
    assert (_flag(o, "--scenes.size"), _flag(o, "--scenes.clutter")) != (_flag(n, "--scenes.size"), _flag(n, "--scenes.clutter"))
    assert _flag(b, "--scenes.seed") == _flag(n, "--scenes.seed") and _flag(b, "--scenes.size") == _flag(n, "--scenes.size")


def test_arms_start_where_the_design_says():
    cfg = ExperimentConfig(seeds=(0, 1))
    stages = build_stages(cfg, main_rule="replay")
    assert _flag(stages["N-latest/seed-1"].steps[0].argv, "--init").endswith("O/seed-1/checkpoint")
    assert _flag(stages["B/seed-1"].steps[1].argv, "--init").endswith("O/seed-1/checkpoint")
    assert _flag(stages["S/seed-1"].steps[-1].argv, "--init") == "scratch"
    assert _flag(stages["N-latest/seed-0"].steps[0].argv, "--keep-rollouts") == "0"
    assert _flag(stages["N-replay/seed-0"].steps[0].argv, "--replay-data").endswith("O/seed-0/data")
    assert _flag(stages["N-rho1/seed-0"].steps[0].argv, "--rho") == "1.0"  # ablation flags come last and win
    assert _flag(stages["S/seed-0"].steps[-1].argv, "--keep-rollouts") == "0"  # the paper's rule: encoder trained
    assert _flag(stages["S/seed-0"].steps[-1].argv, "--finetune-encoder") == "true"
    for k in (0, 1):  # the seeds are the runs' master seeds
        assert _flag(stages[f"N-replay/seed-{k}"].steps[0].argv, "--seed") == str(k)


def test_every_stage_has_its_own_results_folder():
    cfg = ExperimentConfig(seeds=(0, 1))
    stages = build_stages(cfg, "replay")
    dirs = {n: stage_dir(Path(cfg.results), n) for n in stages}
    assert len(set(dirs.values())) == len(dirs)
    assert dirs["eval:N-replay/seed-1"] == dirs["N-replay/seed-1"] / "eval"
    assert dirs["O/seed-0"] == Path(cfg.results) / "O" / "seed-0"


def test_budgets_are_updates_by_default_and_cpu_minutes_on_request():
    cfg = ExperimentConfig(seeds=(0,))
    st = build_stages(cfg, "replay")

    def train(name):
        return next(x for x in st[name].steps if x.name == "train")
    for name, flag, n in (("O/seed-0", "--steps", cfg.prior_steps), ("B/seed-0", "--steps", cfg.b_steps),
                          ("N-replay/seed-0", "--iterations", cfg.replay_iterations),
                          ("N-latest/seed-0", "--iterations", cfg.latest_iterations),
                          ("N-T16/seed-0", "--iterations", cfg.ablation_iterations),
                          ("S/seed-0", "--iterations", cfg.s_iterations)):
        step = train(name)
        assert _flag(step.argv, flag) == str(n) and "--time-limit-min" not in step.argv, name
        assert not step.budget_rest and st[name].budget_min == 0.0 and not st[name].charged_from
    cpu = build_stages(ExperimentConfig(seeds=(0,), budget_unit="cpu"), "replay")
    assert cpu["B/seed-0"].budget_min == cpu["N-latest/seed-0"].budget_min == cfg.online_min
    assert cpu["S/seed-0"].charged_from == ("O/seed-0",)
    assert all(next(x for x in cpu[n].steps if x.name == "train").budget_rest for n in ("B/seed-0", "N-T16/seed-0"))
    assert _flag(next(x for x in cpu["O/seed-0"].steps if x.name == "train").argv, "--time-limit-min") == "25"
    mixed = build_stages(ExperimentConfig(seeds=(0,), minutes={"B": 30}), "replay")  # one arm on the clock
    assert mixed["B/seed-0"].budget_min == 30 and _flag(mixed["N-replay/seed-0"].steps[0].argv, "--iterations") == "66"
    with pytest.raises(ConfigError, match="budget_unit"):
        ExperimentConfig(budget_unit="hours")


def test_s_gets_the_iterations_that_cost_what_o_and_n_cost():
    from navol.experiment.unit_costs import s_iterations, unit_costs
    runs = [{"kind": "collect", "n": 1, "cpu_s": 100.0},
            {"kind": "offline", "n": 100, "cpu_s": 30.0}, {"kind": "offline", "n": 600, "cpu_s": 130.0},
            {"kind": "N", "n": 5, "cpu_s": 110.0}, {"kind": "N", "n": 45, "cpu_s": 510.0},
            {"kind": "S", "n": 5, "cpu_s": 80.0}, {"kind": "S", "n": 45, "cpu_s": 880.0}]
    c = unit_costs(runs)
    assert c["offline"] == pytest.approx({"unit_s": 0.2, "startup_s": 10.0})
    assert c["N"] == pytest.approx({"unit_s": 10.0, "startup_s": 60.0}) and c["collect"]["unit_s"] == 100.0
    assert c["S"] == pytest.approx({"unit_s": 20.0, "startup_s": -20.0})
    # O: 100 + 10 + 0.2 x 1000; N: 60 + 10 x 50; S: -20 + 20 x n  =>  n = (310 + 560 + 20) / 20
    assert s_iterations(c, 1000, 50) == round(890 / 20)
    with pytest.raises(InputError, match="no more CPU"):
        unit_costs([{"kind": "N", "n": 5, "cpu_s": 50.0}, {"kind": "N", "n": 45, "cpu_s": 40.0}])


def test_s_iterations_is_what_the_committed_measurement_gives():
    import json

    from navol.experiment.plan import S_ITERATIONS
    from navol.experiment.unit_costs import s_iterations, unit_costs
    rec = json.loads((Path(__file__).parents[2] / "results" / "reproduce" / "unit_costs.json").read_text())
    assert s_iterations(unit_costs(rec["runs"]), rec["prior_steps"], rec["replay_iterations"]) == rec["s_iterations"]
    cfg = ExperimentConfig()
    assert S_ITERATIONS == rec["s_iterations"] and (rec["prior_steps"], rec["replay_iterations"]) == (
        cfg.prior_steps, cfg.replay_iterations)
