"""Round 3 of the cpu-small-v2 recipe: the same checkpoints evaluated with other inference."""

from pathlib import Path

import numpy as np

from navol.bench.records import write_records
from navol.bench.registry import inference_overrides
from navol.experiment.lever_report import lever_report
from navol.experiment.levers import LeverStudyConfig
from navol.experiment.sampling_levers import SAMPLED, SAMPLING, build_sampling_stages, sampling_rows, sampling_spec
from navol.policy.policy import InferenceConfig
from tests.experiment.test_report import _set


def test_each_variant_changes_only_its_own_fields_of_the_recipes_inference():
    assert sampling_spec("episode-noise") == "num_samples=1,rank=false,sampler=ddpm,steps=10,noise=episode"
    assert sampling_spec("critic-8") == "num_samples=8,rank=true,sampler=ddpm,steps=10"
    for variant in SAMPLING:  # every spec is one the policy agent accepts
        inf = inference_overrides(InferenceConfig(), sampling_spec(variant))
        assert inf.steps == 10 and inf.sampler == "ddpm"
    assert inference_overrides(InferenceConfig(), sampling_spec("consistent-4")).consistency == 1.0


def test_stages_evaluate_the_committed_checkpoints_on_validation_only(tmp_path):
    cfg = LeverStudyConfig(results=str(tmp_path / "res"), work=str(tmp_path / "work"))
    stages = build_sampling_stages(cfg, jobs=2)
    assert len(stages) == sum(len(v) for v in SAMPLED.values())
    st = stages["eval:sampling/consistent-2/online-fixed"]
    argv = [a for s in st.steps for a in s.argv]
    assert st.needs == ("online-fixed",) and not st.commit_checkpoint
    assert argv[argv.index("--benchmark") + 1] == "benchmarks/navol-val-v1"
    assert argv[argv.index("--agent") + 1] == (f"policy:{tmp_path}/res/online-fixed/checkpoint@num_samples=2,"
                                               "rank=false,sampler=ddpm,steps=10,consistency=1")
    assert argv[argv.index("--workers") + 1] == "1"  # one core per stage with --jobs 2


def _records(d: Path, label: str, success):
    d.mkdir(parents=True, exist_ok=True)
    (d / "DONE").write_text("{}")
    write_records(d / f"{label}.csv", _set(label, success))


def test_the_report_pairs_each_variant_with_its_checkpoints_own_evaluation(tmp_path):
    cfg = LeverStudyConfig(results=str(tmp_path / "res"), work=str(tmp_path / "work"))
    res = Path(cfg.results)
    text = "\n".join(sampling_rows(cfg))
    assert text.count("not evaluated yet") == sum(len(v) for v in SAMPLED.values())
    _records(res / "online-fixed" / "eval", "v2-online-fixed", np.arange(60) < 30)
    _records(res / "sampling" / "consistent-2" / "online-fixed" / "eval", "v2-online-fixed-consistent-2",
             np.arange(60) < 45)
    rows = {x.split(" | ")[1]: x for x in sampling_rows(cfg) if x.startswith("| online-fixed |")}
    row = rows["consistent-2"]
    assert "consistent-2 − one fresh sample = +25.0" in row and "consistent-2 higher" in row
    assert "| 75.0 [" in row and row.count(" / ") == 4
    assert "not evaluated yet" in rows["critic-8"]
    report = lever_report(cfg, {}, tuple(sampling_rows(cfg)))
    assert "## Round 3: sampling levers" in report and report.index("## Round 3") < report.index("## Commands")
