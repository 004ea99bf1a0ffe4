"""The experiment plan: every arm trains on training seeds only; O's family is not the benchmark's."""

from pathlib import Path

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
    assert stages["S/seed-0"].charged_from == ("O/seed-0",)
    assert stages["B/seed-0"].budget_min == stages["N-latest/seed-0"].budget_min == cfg.online_min
    for k in (0, 1):  # the seeds are the runs' master seeds
        assert _flag(stages[f"N-replay/seed-{k}"].steps[0].argv, "--seed") == str(k)


def test_every_stage_has_its_own_results_folder():
    cfg = ExperimentConfig(seeds=(0, 1))
    stages = build_stages(cfg, "replay")
    dirs = {n: stage_dir(Path(cfg.results), n) for n in stages}
    assert len(set(dirs.values())) == len(dirs)
    assert dirs["eval:N-replay/seed-1"] == dirs["N-replay/seed-1"] / "eval"
    assert dirs["O/seed-0"] == Path(cfg.results) / "O" / "seed-0"
