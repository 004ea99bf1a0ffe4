"""The experiment plan: its arms, their seeds and budgets, and the steps (``navol`` commands) of every stage.

The experiment asks whether NavOL's online imitation beats the same compute spent offline
(NavOL paper, Tables 1, 4 and 5), with every arm trained here from this repository alone:

- **O** (the NavDP analogue): an offline prior on DART expert data from a *different* procedural
  family than the benchmark's training pool (``PRIOR_FAMILY``: smaller, sparsely furnished
  scenes from their own seed range);
- **N** (NavOL): O + online imitation on the benchmark family's training pool (``TARGET_POOL``),
  with two update rules: ``N-latest`` (the paper's: the latest rollout only, rho = 0.8) and
  ``N-replay`` (the cpu-small-v1 recipe's: O's own data replayed in half of every update, the
  last 3 rollouts kept). The main rule is chosen on closed-loop validation in the training pool
  at seed 0 (stage ``select``); the other becomes an ablation row;
- **B** (the control the paper lacks): O + offline fine-tuning on DART data from the target
  pool, with N's compute, its data collection charged to it;
- **S**: online imitation from a random initialisation (the paper's rule: its encoder is trained, which
  the replay rule's cached tokens exclude), with the compute of O + N;
- ablations of N (seed 0): rho = 1, 1 / 10 training scenes, rollout T halved / doubled, the
  expert without path processing, no camera randomisation, and (not in the paper) the expert's
  labels limited to a bearing the tracker executes (and the critic at test time, an evaluation
  of N's checkpoint).

A *stage* is one arm at one seed (``N-latest/seed-0``); it runs its *steps* (collect, train) in
order. :mod:`navol.experiment.runner` runs and resumes them; this module only says what they are.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from navol.config import check, check_range
from navol.errors import ConfigError

__all__ = ["ExperimentConfig", "Step", "Stage", "build_stages", "heldout_stage", "stage_dir", "MAIN_SEEDED_ARMS", "ABLATIONS",
           "RULES", "PRIOR_FAMILY", "TARGET_POOL", "arm_of", "stage_name"]

#: the benchmark family's training pool (seeds 0..39, below the reserved range): what N, B, S train on
TARGET_POOL = ("--scenes.seed", "0", "--scenes.num-scenes", "40", "--scenes.style", "mixed",
               "--scenes.size", "1.0", "--scenes.clutter", "1.0",
               "--scenes.rotate-every", "4", "--scenes.scenes-per-build", "8")
#: O's family: smaller (size 0.7) and sparsely furnished (clutter 0.4) scenes from seeds 100000..100039
PRIOR_FAMILY = ("--scenes.seed", "100000", "--scenes.num-scenes", "40", "--scenes.style", "mixed",
                "--scenes.size", "0.7", "--scenes.clutter", "0.4",
                "--scenes.rotate-every", "4", "--scenes.scenes-per-build", "8")
#: the episode set-up of all training data (the cpu-small-v1 recipe): 40 s episodes, start yaw +-90 deg
EPISODES = ("--env.termination.max-time", "40", "--env.randomize.yaw-offset-deg", "90")
#: DART data: heading noise up to +-45 deg on the executed expert trajectory; labels stay clean
DART = ("--noise.max-deg", "45")
#: the two online update rules: the paper's (latest rollout only) and the v1 recipe's (replay + kept rollouts)
RULES = ("latest", "replay")
#: fractions of a run's training time at which its checkpoint is evaluated for the learning curve
CURVE = (1 / 3, 2 / 3)
#: the arms with learning curves (at the first seed)
CURVE_ARMS = ("N-latest", "N-replay", "B", "S")
#: S's work budget: online iterations that cost what O (its collection and 1625 offline steps) and the
#: main N (66 iterations) cost, at the unit costs measured side by side on one machine by
#: `python benchmarks/experiment_unit_costs.py` (results/reproduce/unit_costs.json)
S_ITERATIONS = 231
#: the arms run at every seed
MAIN_SEEDED_ARMS = ("O", "N-latest", "N-replay", "B", "S")
#: ablations of the main N (one seed each): name -> extra flags of `navol train online`
ABLATIONS: dict[str, tuple[str, ...]] = {
    "N-rho1": ("--rho", "1.0"),
    "N-scenes1": ("--scenes.num-scenes", "1", "--scenes.scenes-per-build", "1"),
    "N-scenes10": ("--scenes.num-scenes", "10"),
    "N-T16": ("--num-steps", "16"),
    "N-T64": ("--num-steps", "64"),
    "N-nopost": ("--env.expert.postprocess.line-search", "false", "--env.expert.postprocess.resample", "false",
                 "--env.expert.postprocess.spline", "false", "--env.expert.postprocess.project", "false"),
    "N-nocamrand": ("--env.randomize.camera-height", "false", "--env.randomize.camera-pitch", "false"),
    # not in the paper: labels that start behind the robot limited to 100 deg (nav/bearing_limit.py), which
    # the benchmark's tracker executes; the policy's own states in online rollouts often need such turns
    "N-bearing100": ("--env.expert.max-bearing-deg", "100"),
}


@dataclass(frozen=True)
class ExperimentConfig:
    """Where the experiment lives, its seeds and the per-arm budgets.

    Budgets are work by default: every arm makes a fixed number of updates, the same on any machine.
    Seeds 0-1 ran with CPU-minute budgets (``budget_unit='cpu'``: ``prior_min``, ``online_min``), and
    a CPU-minute bought several times more work on a later sitting's machine than on theirs
    (docs/results.md, Compute); the work budgets are the updates those runs made (their means), so
    later seeds repeat their work, not their clock.
    """

    results: str = "results/reproduce"  # committed artifacts: results/<arm>/seed-<k>/ (DONE, metrics, records)
    work: str = "runs/reproduce"  # scratch: datasets and run directories (not committed; regenerated from seeds)
    benchmark: str = "benchmarks/navol-procedural-v1"  # the benchmark every arm is evaluated on
    seeds: tuple[int, ...] = (0, 1, 2)  # training seeds of O, N, B and S
    ablation_seeds: tuple[int, ...] = (0,)  # training seeds of the ablations
    budget_unit: str = "work"  # 'work': the update counts below; 'cpu': CPU-minute budgets (prior_min, online_min)
    prior_steps: int = 1625  # O (work): offline steps after its collection (seeds 0-2 made 1597, 1601, 1677)
    replay_iterations: int = 66  # N-replay (work): online iterations (seeds 0-1 made 70, 61)
    ablation_iterations: int = 70  # N's ablations (work): online iterations, those of N at seed 0, their reference
    latest_iterations: int = 105  # N-latest (and its ablations under that rule) (work): online iterations (seed 0: 105)
    b_steps: int = 2658  # B (work): offline steps after its collection (seeds 0-1 made 2734, 2581)
    s_iterations: int = S_ITERATIONS  # S (work): online iterations from scratch costing what O and N cost (S_ITERATIONS)
    prior_min: float = 25.0  # O ('cpu'): offline pretraining wall minutes (after its data collection)
    online_min: float = 40.0  # N and its ablations ('cpu'): online CPU minutes from O; B the same, collection included
    data_envs: int = 32  # DART collection: envs (O's and B's data)
    data_steps: int = 1500  # DART collection: env steps (32 x 1500 = 48k samples, about 6.5 min on one core)
    eval_envs: int = 128  # benchmark evaluation: envs in all
    eval_workers: int = 2  # benchmark evaluation: worker processes (one core each)
    minutes: dict = field(default_factory=dict)  # per-arm CPU-minute budgets ARM=M (O, N, B, S), whatever budget_unit

    def __post_init__(self) -> None:
        check(len(self.seeds) >= 1, "ExperimentConfig", "seeds", "needs at least one seed")
        for s in (*self.seeds, *self.ablation_seeds):
            check(isinstance(s, int) and s >= 0, "ExperimentConfig", "seeds", f"seeds are integers >= 0, got {s!r}")
        check(self.budget_unit in ("work", "cpu"), "ExperimentConfig", "budget_unit",
              f"must be 'work' or 'cpu', got {self.budget_unit!r}")
        for name in ("prior_steps", "replay_iterations", "ablation_iterations", "latest_iterations", "b_steps",
                     "s_iterations"):
            check_range(self, name, 1)
        check_range(self, "prior_min", 0.0, lo_open=True)
        check_range(self, "online_min", 0.0, lo_open=True)
        check_range(self, "data_envs", 1)
        check_range(self, "data_steps", 1)
        check_range(self, "eval_envs", 1)
        check_range(self, "eval_workers", 1)
        for k, v in self.minutes.items():
            if k not in ("O", "N", "B", "S"):
                raise ConfigError(f"ExperimentConfig.minutes: unknown arm {k!r} (O, N, B or S)")
            if not float(v) > 0:
                raise ConfigError(f"ExperimentConfig.minutes: {k}={v} must be > 0 minutes")

    def updates(self, arm: str, rule: str | None = None) -> int | None:
        """Updates ``arm`` makes under a work budget (offline steps or online iterations; N's ablations
        those of ``rule``), or None where it has a CPU-minute one (``budget_unit='cpu'`` or ``minutes``)."""
        key = "N" if arm.startswith("N") else arm
        if self.budget_unit == "cpu" or key in self.minutes:
            return None
        if arm in ABLATIONS:
            return self.ablation_iterations
        if key == "N":
            return self.latest_iterations if (rule or arm[2:]) == "latest" else self.replay_iterations
        return {"O": self.prior_steps, "B": self.b_steps, "S": self.s_iterations}[key]

    def budget(self, arm: str) -> float:
        """Nominal budget of ``arm`` in core-minutes (N's ablations have N's)."""
        base = {"N": self.online_min, "B": self.online_min}
        key = "N" if arm.startswith("N") else arm
        if key in self.minutes:
            return float(self.minutes[key])
        if key == "S":
            return self.budget("O") + self.budget("N")
        if key == "O":
            return self.prior_min  # + its collection, charged as measured
        return base[key]

    def with_overrides(self, **kw) -> "ExperimentConfig":
        return dataclasses.replace(self, **kw)


@dataclass(frozen=True)
class Step:
    """One command of a stage.

    kind: 'collect' (``navol data collect``; a partial dataset is removed and collected again, it
    is deterministic), 'offline' / 'online' (a training run; a killed one resumes from its run
    directory) or 'select' (in-process closed-loop validation). ``budget_rest``: the command gets
    ``--time-limit-min`` = the stage's budget minus what its earlier steps were charged.
    """

    name: str
    kind: str
    argv: tuple[str, ...]  # navol arguments (after ``navol``)
    out: str  # dataset or run directory the step writes
    budget_rest: bool = False
    cores: int = 1  # cores the command uses (charged: wall x cores)


@dataclass(frozen=True)
class Stage:
    """One arm at one seed: steps run in order, after the stages it needs are DONE."""

    name: str  # e.g. 'N-latest/seed-0'
    arm: str
    seed: int
    steps: tuple[Step, ...]
    needs: tuple[str, ...] = ()
    budget_min: float = 0.0  # the arm's budget (0 = none: the steps' own limits)
    checkpoint_from: str = ""  # step whose final checkpoint becomes the stage's result ('' = none)
    commit_checkpoint: bool = False  # keep the checkpoint in results/ (a fresh clone needs it: the O priors)
    charged_from: tuple[str, ...] = ()  # stages whose charged minutes the budget is computed from (S: O)
    curve: tuple[float, ...] = ()  # fractions of the training time whose checkpoints are kept for the learning curve
    snapshot: int = 0  # an evaluation of the checkpoint this many before the final one of the training stage it
                       # needs first (copied from that stage's run directory, which must still hold it; 0 = none)


def stage_name(arm: str, seed: int) -> str:
    return f"{arm}/seed-{seed}"


def arm_of(name: str) -> str:
    return name.split("/")[0]


def _collect(cfg: ExperimentConfig, out: Path, seed: int, pool: tuple[str, ...], threads: tuple[str, ...]) -> Step:
    return Step("data", "collect", ("data", "collect", "--out", str(out), "--num-envs", str(cfg.data_envs),
                                    "--num-steps", str(cfg.data_steps), "--seed", str(seed), *DART, *pool,
                                    *EPISODES, *threads, "--no-progress"), str(out))


def _offline(cfg: ExperimentConfig, data: Path, init: str, seed: int, run: Path, minutes: float | None,
             keep: int = 2, steps: int | None = None) -> Step:
    """Offline training: ``steps`` updates (a work budget), else ``minutes`` of wall clock (O's CPU
    path), else the rest of the stage's CPU budget (B's CPU path)."""
    argv = ("train", "offline", "--data", str(data), "--init", init, "--steps", str(steps or 1000000), "--seed", str(seed),
            "--batch-size", "64", "--lr", "5e-4", "--critic-weight", "0.002", "--torch-threads", "1",
            "--checkpoint-every", "250", "--keep-checkpoints", str(keep),
            "--diag.data", str(Path(cfg.work) / "heldout"), "--diag.every", "400",
            "--run-root", str(run.parent), "--run-name", run.name, "--no-progress")
    if steps is not None:
        return Step("train", "offline", argv, str(run))
    if minutes is not None:  # O: the prior's own wall-clock budget (its first seeds ran so)
        argv += ("--time-limit-min", f"{minutes:g}")
    else:  # B: the rest of the arm's budget, in CPU time
        argv += ("--time-limit-clock", "cpu")
    return Step("train", "offline", argv, str(run), budget_rest=minutes is None)


def _online(cfg: ExperimentConfig, init: str, seed: int, run: Path, rule: str, replay: Path | None,
            extra: tuple[str, ...], threads: tuple[str, ...], keep: int = 2, iterations: int | None = None) -> Step:
    """Online imitation: ``iterations`` (a work budget), else the rest of the stage's CPU budget."""
    rule_flags = (("--keep-rollouts", "0") if rule == "latest" else
                  ("--keep-rollouts", "3", "--replay-data", str(replay), "--replay-fraction", "0.5"))
    finetune = "true" if init == "scratch" else "false"
    argv = ("train", "online", "--init", init, "--seed", str(seed), "--iterations", str(iterations or 1000000),
            "--num-envs", "16", "--rho", "0.8", "--finetune-encoder", finetune, *rule_flags,
            "--critic-weight", "0.002", "--lr", "2e-5" if init != "scratch" else "5e-4", "--epochs", "1",
            *TARGET_POOL, *EPISODES,
            "--diag.data", str(Path(cfg.work) / "heldout"), "--diag.every", "20", "--diag.val-every", "40",
            "--diag.val-envs", "16", "--diag.val-samples", "1", "--checkpoint-every", "10",
            "--keep-checkpoints", str(keep), "--torch-threads", "1", *threads,
            "--run-root", str(run.parent), "--run-name", run.name, "--no-progress")
    if iterations is not None:
        return Step("train", "online", _merge(argv, extra), str(run))
    return Step("train", "online", _merge(argv + ("--time-limit-clock", "cpu"), extra), str(run), budget_rest=True)


def _cpu(cfg: ExperimentConfig, arm: str, minutes: float) -> float:
    """``minutes``, the stage's CPU budget, where ``arm`` has one; 0 (none) under a work budget."""
    return minutes if cfg.updates(arm) is None else 0.0


def env_threads(jobs: int) -> tuple[str, ...]:
    """Env flags of a command that shares the machine with ``jobs`` − 1 others: one render and walkable thread."""
    return ("--env.renderer.num-threads", "1", "--env.walkable.num-threads", "1") if jobs > 1 else ()


def _merge(argv: tuple[str, ...], extra: tuple[str, ...]) -> tuple[str, ...]:
    """``argv`` with the ``--flag value`` pairs of ``extra`` replacing the same flags' values (or appended)."""
    out = list(argv)
    for flag, value in zip(extra[::2], extra[1::2]):
        if flag in out:
            out[out.index(flag) + 1] = value
        else:
            out += [flag, value]
    return tuple(out)


def heldout_stage(work: Path, threads: tuple[str, ...] = ()) -> Stage:
    """The held-out diagnostics set (``diag/*`` of every training run): DART states of 4 training-range
    scenes (seeds 500-503) no arm trains on, 8 s episodes so the states are diverse."""
    heldout = work / "heldout"
    return Stage("heldout", "heldout", 0, (Step("data", "collect", (
        "data", "collect", "--out", str(heldout), "--num-envs", "32", "--num-steps", "120", "--seed", "99",
        *DART, "--scenes.seed", "500", "--scenes.num-scenes", "4", "--env.termination.max-time", "8",
        "--env.randomize.yaw-offset-deg", "90", *threads, "--no-progress"), str(heldout)),))


def stage_dir(results: Path, name: str) -> Path:
    """Where stage ``name`` keeps its artifacts: ``<results>/<arm>/seed-<k>``; an evaluation
    ``eval:<stage>`` lives in ``<results>/<stage>/eval``."""
    if name.startswith("eval:"):
        return Path(results) / name[len("eval:"):] / "eval"
    return Path(results) / name


def build_stages(cfg: ExperimentConfig, main_rule: str | None, jobs: int = 1) -> dict[str, Stage]:
    """Every stage of the experiment, by name. ``main_rule`` (from stage ``select``; None before it
    has run) decides the rule of the ablations; ``jobs > 1`` gives every command one renderer thread."""
    work, res = Path(cfg.work), Path(cfg.results)
    threads = env_threads(jobs)
    k0 = cfg.seeds[0]
    out: dict[str, Stage] = {"heldout": heldout_stage(work, threads)}

    def train_dir(arm: str, k: int) -> Path:
        return work / arm / f"seed-{k}" / "train"

    def curve(arm: str, k: int) -> tuple[tuple[float, ...], int]:
        return (CURVE, 100000) if arm in CURVE_ARMS and k == k0 else ((), 2)

    for k in cfg.seeds:
        o_data, o_ck = work / "O" / f"seed-{k}" / "data", str(res / "O" / f"seed-{k}" / "checkpoint")
        out[stage_name("O", k)] = Stage(
            stage_name("O", k), "O", k, (_collect(cfg, o_data, k, PRIOR_FAMILY, threads),
                                         _offline(cfg, o_data, "scratch", k, train_dir("O", k), cfg.budget("O"),
                                                  steps=cfg.updates("O"))),
            needs=("heldout",), checkpoint_from="train", commit_checkpoint=True)
        for rule in RULES:
            arm = f"N-{rule}"
            fr, keep = curve(arm, k)
            out[stage_name(arm, k)] = Stage(
                stage_name(arm, k), arm, k,
                (_online(cfg, o_ck, k, train_dir(arm, k), rule, o_data, (), threads, keep, cfg.updates(arm)),),
                needs=(stage_name("O", k),), budget_min=_cpu(cfg, arm, cfg.budget("N")), checkpoint_from="train",
                commit_checkpoint=k == k0, curve=fr)
        b_data = work / "B" / f"seed-{k}" / "data"
        fr, keep = curve("B", k)
        out[stage_name("B", k)] = Stage(
            stage_name("B", k), "B", k, (_collect(cfg, b_data, 1000 + k, TARGET_POOL, threads),
                                         _offline(cfg, b_data, o_ck, k, train_dir("B", k), None, keep, cfg.updates("B"))),
            needs=(stage_name("O", k),), budget_min=_cpu(cfg, "B", cfg.budget("B")), checkpoint_from="train", curve=fr)
        # S trains its encoder from scratch, so it takes the paper's rule: replay needs the frozen encoder's
        # cached tokens (train.config.OnlineConfig); the same rule as N-latest, whatever the main rule
        fr, keep = curve("S", k)
        s_steps = (_online(cfg, "scratch", k, train_dir("S", k), "latest", None, (), threads, keep, cfg.updates("S")),)
        own = "S" in cfg.minutes
        budget = _cpu(cfg, "S", cfg.budget("S") if own else cfg.budget("N"))  # not own: O's charge is added
        out[stage_name("S", k)] = Stage(
            stage_name("S", k), "S", k, s_steps, needs=("heldout", "select"), checkpoint_from="train",
            budget_min=budget, charged_from=(stage_name("O", k),) if budget and not own else (), curve=fr)
    sel = res / "select" / "validation.json"
    out["select"] = Stage("select", "select", k0, (Step("validate", "validate", (
        "policy", "validate", *(str(res / f"N-{r}" / f"seed-{k0}" / "checkpoint") for r in RULES),
        "--names", *RULES, "--out", str(sel)), str(sel)),),
        needs=tuple(stage_name(f"N-{r}", k0) for r in RULES))
    if main_rule is not None:
        for name, extra in ABLATIONS.items():
            for k in cfg.ablation_seeds:
                o_ck = str(res / "O" / f"seed-{k}" / "checkpoint")
                o_data = work / "O" / f"seed-{k}" / "data"
                out[stage_name(name, k)] = Stage(
                    stage_name(name, k), name, k,
                    (_online(cfg, o_ck, k, train_dir(name, k), main_rule, o_data, extra, threads,
                             iterations=cfg.updates(name, main_rule)),),
                    needs=(stage_name("O", k), "select"), budget_min=_cpu(cfg, name, cfg.budget("N")),
                    checkpoint_from="train")
    out.update(eval_stages(cfg, out, main_rule, jobs))
    return out


def _eval(cfg: ExperimentConfig, name: str, agents: list[tuple[str, str]], out: Path, jobs: int,
          subset: int = 0, trajectories: bool = False) -> Step:
    """A `navol bench eval` step; with ``jobs > 1`` it takes one core (1 worker), else ``eval_workers``.
    ``trajectories``: keep the executed paths (a JSON beside the CSV, ~5 MB for 800 episodes of a policy)."""
    workers = 1 if jobs > 1 else cfg.eval_workers
    argv: list[str] = ["bench", "eval", "--benchmark", cfg.benchmark, "--out", str(out),
                       "--num-envs", str(cfg.eval_envs // (cfg.eval_workers // workers)), "--workers", str(workers),
                       "--keep-trajectories", "true" if trajectories else "false"]
    if workers == 1 and jobs > 1:  # one core: one renderer thread (torch gets OMP_NUM_THREADS=1 from the runner)
        argv += ["--render-threads", "1"]
    if subset:
        argv += ["--episodes-per-scene", str(subset)]
    for label, spec in agents:
        argv += ["--agent", spec, "--name", label]
    return Step(name, "eval", tuple(argv), str(out), cores=workers)


#: inference settings of every evaluated arm: 1 sample, no ranking (DDPM 10 steps, the checkpoints' default)
EVAL_INFERENCE = "num_samples=1,rank=false,sampler=ddpm,steps=10"
#: episodes per scene of a learning-curve evaluation (the first ones of each scene: 200 of the 800)
CURVE_EPISODES = 25
#: the critic ablation: N's checkpoint with 8 samples ranked by the critic
CRITIC_INFERENCE = "num_samples=8,rank=true,sampler=ddpm,steps=10"


def eval_stages(cfg: ExperimentConfig, trained: dict[str, Stage], main_rule: str | None,
                jobs: int = 1) -> dict[str, Stage]:
    """``eval:<stage>`` for every trained stage (records in ``<stage>/eval/``: the final checkpoint on
    every episode, the learning-curve checkpoints on the first ``CURVE_EPISODES`` of each scene),
    the baselines, and the critic ablation on the main N at the first seed."""
    res = Path(cfg.results)
    out: dict[str, Stage] = {}
    for name, st in trained.items():
        if not st.checkpoint_from:
            continue
        label = f"{st.arm}-seed{st.seed}"
        steps = [_eval(cfg, "final", [(label, f"policy:{res / name / 'checkpoint'}@{EVAL_INFERENCE}")],
                       res / name / "eval", jobs)]
        for i, _ in enumerate(st.curve):
            ck = res / name / "curve" / f"c{i + 1}"
            steps.append(_eval(cfg, f"curve-{i + 1}", [(f"{label}-c{i + 1}", f"policy:{ck}@{EVAL_INFERENCE}")],
                               res / name / "eval" / "curve", jobs, CURVE_EPISODES))
        out[f"eval:{name}"] = Stage(f"eval:{name}", st.arm, st.seed, tuple(steps), needs=(name,),
                                    commit_checkpoint=st.commit_checkpoint)
    if main_rule is not None:  # the critic at test time, against none, on the same checkpoint
        n0 = stage_name(f"N-{main_rule}", cfg.seeds[0])
        ck = res / n0 / "checkpoint"
        out["eval:critic"] = Stage("eval:critic", "critic", cfg.seeds[0], (_eval(
            cfg, "final", [(f"N-{main_rule}-seed{cfg.seeds[0]}-critic", f"policy:{ck}@{CRITIC_INFERENCE}")],
            res / "critic" / "eval", jobs),), needs=(n0, "select"), commit_checkpoint=True)
    out["eval:baselines"] = Stage("eval:baselines", "baselines", 0, (_eval(
        cfg, "final", [("oracle", "oracle"), ("straight", "straight"), ("reactive", "reactive")],
        res / "baselines" / "eval", jobs),), commit_checkpoint=True)
    return out
