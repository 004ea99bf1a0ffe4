"""Round 4: online imitation from the shipped prior, scored over both checkpoints against the prior's."""

import json
from pathlib import Path

import numpy as np

from navol.experiment.online_levers import ONLINE_PRIORS, build_online_stages, online_candidate, online_rows
from tests.experiment.test_snapshots import _cfg, _records


def _argv(stage):
    return [a for s in stage.steps for a in s.argv]


def test_the_run_continues_the_prior_online_in_the_benchmarks_embodiment_and_keeps_two_checkpoints(tmp_path):
    cfg = _cfg(tmp_path)
    stages = build_online_stages(cfg, jobs=2)
    assert set(stages) == {f"{e}{n}{s}" for n in ("online-4x-fixed", "online-8x-fixed")
                           for e, s in (("", ""), ("eval:", ""), ("eval:", "/snapshot-1"))}
    st = stages["online-4x-fixed"]
    argv = _argv(st)
    assert argv[:2] == ["train", "online"] and st.needs == ("prior/recovery-4x", "data/recovery")
    assert argv[argv.index("--init") + 1] == f"{tmp_path}/res/prior/recovery-4x/checkpoint"
    assert argv[argv.index("--replay-data") + 1] == f"{tmp_path}/work/data/recovery"
    assert argv[argv.index("--keep-checkpoints") + 1] == "2" and argv[argv.index("--iterations") + 1] == "329"
    for flag, value in (("--env.randomize.agent-size", "false"), ("--env.sampler.contact-start-prob", "0.25"),
                        ("--env.expert.max-bearing-deg", "100"), ("--env.renderer.num-threads", "1")):
        assert argv[argv.index(flag) + 1] == value
    assert st.commit_checkpoint and st.checkpoint_from == "train"
    eight = _argv(stages["online-8x-fixed"])  # the same run from the 8x prior, the same replay
    assert stages["online-8x-fixed"].needs == ("prior/recovery-8x", "data/recovery")
    assert eight[eight.index("--init") + 1] == f"{tmp_path}/res/prior/recovery-8x/checkpoint"
    assert eight[eight.index("--run-root") + 1] == f"{tmp_path}/work/online-8x-fixed"
    assert [a for a in eight if "recovery-" not in a and "8x" not in a] == [a for a in argv if "4x" not in a]
    snap = stages["eval:online-4x-fixed/snapshot-1"]
    sargv = _argv(snap)
    assert snap.snapshot == 1 and snap.needs == ("online-4x-fixed",) and not snap.commit_checkpoint
    assert sargv[sargv.index("--agent") + 1].startswith(f"policy:{tmp_path}/res/online-4x-fixed/snapshot-1/checkpoint@")
    assert sargv[sargv.index("--benchmark") + 1] == "benchmarks/navol-val-v1"


def test_the_candidate_needs_a_ci_above_zero_over_both_checkpoints_and_goes_to_the_benchmark(tmp_path):
    cfg = _cfg(tmp_path)
    assert "not evaluated yet" in "\n".join(online_rows(cfg)) and online_candidate(cfg) is None
    n = np.arange(40)
    _records(cfg, "prior/recovery-4x", "v2-prior-recovery-4x", n % 2 == 0)  # the prior: 50 %, 25 %
    _records(cfg, "prior/recovery-4x/snapshot-1", "v2-prior-recovery-4x-snapshot-1", n % 4 == 0)
    _records(cfg, "online-4x-fixed", "v2-online-4x-fixed", n % 4 != 0)  # the run: 75 %, 50 %
    assert online_candidate(cfg) is None  # its snapshot is not evaluated yet
    _records(cfg, "online-4x-fixed/snapshot-1", "v2-online-4x-fixed-snapshot-1", n % 2 == 0)
    (Path(cfg.results) / "online-4x-fixed").mkdir(parents=True, exist_ok=True)
    (Path(cfg.results) / "online-4x-fixed/DONE").write_text(json.dumps({"checkpoint": "iter-000329",
                                                                          "core_minutes": 58.0}))
    (Path(cfg.results) / "online-4x-fixed/snapshot-1/eval/DONE").write_text(json.dumps({"snapshot": "iter-000320"}))
    (Path(cfg.results) / "prior/recovery-4x/DONE").write_text(json.dumps({"checkpoint": "iter-015528"}))
    text = "\n".join(online_rows(cfg))
    assert ("| online-4x-fixed (from `prior/recovery-4x`, replaying `data/recovery`) | iter-000329 / iter-000320 | "
            "75.0 / 50.0 | 1.00 / 1.00 | 0 / 0 / 0 / 0 / 0 ; 0 / 0 / 0 / 0 / 0 | 58.0 |") in text
    assert "| its prior `prior/recovery-4x` | iter-015528 | 50.0 / 25.0 | 1.00 / 1.00 |" in text
    assert "colliding steps per episode over both checkpoints: online-4x-fixed − prior/recovery-4x = +0.00" in text
    assert "online-4x-fixed − prior/recovery-4x = +25.0 [" in text and "over 2 seeds" not in text
    assert online_candidate(cfg) == "online-4x-fixed" and "**online-4x-fixed**" in text
    bench = build_online_stages(cfg)["eval:benchmark/online-4x-fixed"]
    argv = _argv(bench)
    assert argv[argv.index("--benchmark") + 1] == "benchmarks/navol-procedural-v1"
    assert argv[argv.index("--name") + 1] == "cpu-small-v2-online-4x-fixed"
    _records(cfg, "benchmark/v2-recovery-4x", "cpu-small-v2-recovery-4x", n % 2 == 0)
    _records(cfg, "benchmark/online-4x-fixed", "cpu-small-v2-online-4x-fixed", n % 4 != 0)
    assert "benchmark (all episodes, paired): online-4x-fixed − cpu-small-v2 = +25.0 [" in "\n".join(online_rows(cfg))
    _records(cfg, "online-4x-fixed", "v2-online-4x-fixed", n % 2 == 0)  # now no better than the prior
    _records(cfg, "online-4x-fixed/snapshot-1", "v2-online-4x-fixed-snapshot-1", n % 4 == 0)
    assert online_candidate(cfg) is None and "eval:benchmark/online-4x-fixed" not in build_online_stages(cfg)
    assert list(ONLINE_PRIORS) == ["online-4x-fixed", "online-8x-fixed"]
    assert "| online-8x-fixed (from `prior/recovery-8x`, replaying `data/recovery`) | – | not evaluated yet" in text
    table = text.split("|---|---|---|---|---|---|\n", 1)[1].split("\n\n", 1)[0].splitlines()
    assert [r.split(" |")[0] for r in table] == [  # every run's rows in the one table, the differences after it
        "| online-4x-fixed (from `prior/recovery-4x`, replaying `data/recovery`)", "| its prior `prior/recovery-4x`",
        "| online-8x-fixed (from `prior/recovery-8x`, replaying `data/recovery`)"]
