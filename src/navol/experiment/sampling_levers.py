"""Round 3 of the cpu-small-v2 recipe: sampling levers — the same checkpoints, other inference.

Round 1 and 2 changed what a policy learns; every change that made it collide less (online imitation, the
benchmark's embodiment, more data) made it oscillate: 22–38 of 200 validation episodes end turning back and
forth, none of the chosen prior's do. A plan is drawn afresh at every control step (0.15 s) from new noise,
so a policy whose plans split between two sides of an obstacle can pick the other side at the next step.
These levers change how the executed plan is drawn, on round 1's v2 candidate (``prior/recovery``), on
the online run with the fewest collisions (``online-fixed``) and on the v2 shipped later
(``prior/recovery-8x``), each against the same checkpoint with the recipe's inference (one fresh sample,
no ranking), paired on validation:

- ``episode-noise`` — each env keeps one noise draw for its whole episode (``noise=episode``): plans
  change only with what the robot sees;
- ``critic-8`` — eight samples ranked by the critic (NavDP's rule);
- ``consistent-2``, ``consistent-4`` — two or four samples, the one nearest the env's previous plan
  executed (``consistency=1``, :mod:`navol.policy.episode_state`).

Each is one evaluation stage (``eval:sampling/<variant>/<checkpoint>``); nothing is trained. The cost of
k samples per plan is measured by ``navol policy bench --samples k`` on a quiet machine, not from the
evaluations (they share the cores with training).
"""

from __future__ import annotations

from pathlib import Path

from navol.bench.failures import FAILURE_CAUSES
from navol.bench.records import ResultSet
from navol.experiment.lever_report import _ci, _coll, _failures
from navol.experiment.levers import LeverStudyConfig, _policy_eval
from navol.experiment.plan import EVAL_INFERENCE, Stage
from navol.experiment.report import eval_records
from navol.experiment.statistics import paired_estimate, words

__all__ = ["SAMPLING", "SAMPLED", "sampling_spec", "build_sampling_stages", "sampling_rows"]

#: variant -> InferenceConfig overrides on top of the recipe's EVAL_INFERENCE
SAMPLING: dict[str, str] = {"episode-noise": "noise=episode", "critic-8": "num_samples=8,rank=true",
                            "consistent-2": "num_samples=2,consistency=1",
                            "consistent-4": "num_samples=4,consistency=1"}
#: checkpoints (their stages) -> the variants applied to them. The shipped v2 (``prior/recovery-8x``) gets
#: the ones that did not lose on both earlier checkpoints (one noise draw per episode lost 21–25 points on both)
SAMPLED: dict[str, tuple[str, ...]] = {"prior/recovery": tuple(SAMPLING), "online-fixed": tuple(SAMPLING),
                                       "prior/recovery-8x": ("critic-8", "consistent-2", "consistent-4")}


def sampling_spec(variant: str) -> str:
    """The ``policy:DIR@...`` options of ``variant``: EVAL_INFERENCE with the variant's fields replaced."""
    fields = dict(kv.split("=") for kv in EVAL_INFERENCE.split(","))
    fields.update(kv.split("=") for kv in SAMPLING[variant].split(","))
    return ",".join(f"{k}={v}" for k, v in fields.items())


def _label(variant: str, ck: str) -> str:
    return f"v2-{ck.replace('/', '-')}-{variant}"


def build_sampling_stages(cfg: LeverStudyConfig, jobs: int = 1) -> dict[str, Stage]:
    """``eval:sampling/<variant>/<checkpoint>`` for every variant and checkpoint, each after the checkpoint's
    own stage."""
    res, out = Path(cfg.results), {}
    for ck, variants in SAMPLED.items():
        for variant in variants:
            name = f"sampling/{variant}/{ck.replace('/', '-')}"
            st = _policy_eval(cfg, ck, name, cfg.validation, res / ck / "checkpoint", _label(variant, ck), jobs,
                             inference=sampling_spec(variant), keep=False)
            out[st.name] = st
    return out


def sampling_rows(cfg: LeverStudyConfig) -> list[str]:
    """The round's markdown section: each variant against its checkpoint's own evaluation, paired."""
    res = Path(cfg.results)
    lines = ["", "## Round 3: sampling levers (the same checkpoints, other inference)", "",
             "Each variant against the same checkpoint with the recipe's inference (one fresh sample, no "
             "ranking), paired on validation. `episode-noise`: one noise draw per episode; `critic-8`: 8 samples "
             "ranked by the critic; `consistent-k`: k samples, the one nearest the previous plan executed.", "",
             "| checkpoint | variant | inference | validation SR [95 % CI] | variant − one fresh sample (paired, "
             f"SR points) | failures ({' / '.join(FAILURE_CAUSES)}) | collisions / episode |",
             "|---|---|---|---|---|---|---|"]
    for ck, variants in SAMPLED.items():
        ref: ResultSet | None = eval_records(res, ck, f"v2-{ck.replace('/', '-')}")
        for variant in variants:
            name, label = f"sampling/{variant}/{ck.replace('/', '-')}", _label(variant, ck)
            r = eval_records(res, name, label)
            head = f"| {ck} | {variant} | `{SAMPLING[variant]}` |"
            if r is None:
                lines.append(f"{head} not evaluated yet | – | – | – | – |")
                continue
            diff = words(variant, "one fresh sample", paired_estimate([ref], [r])) if ref is not None else "–"
            lines.append(f"{head} {_ci(r)} | {diff} | {_failures(r)} | {_coll(r)} |")
    return lines
