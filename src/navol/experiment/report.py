"""``docs/results.md``: the experiment's report, generated from the committed records only.

Tables laid out like the NavOL paper's: Table 1 (SR / SPL per benchmark scene, per arm), Table 4
(ablations) and Table 5 (compute, here in CPU-core-hours); per-seed and across-seed estimates with
95 % intervals over episodes and over seeds; paired differences with their sign in words; learning
curves (SR against core-hours); the commands; and a plain list of what reproduced. Nothing in it is
typed by hand: every number comes from ``results/reproduce/**`` (records, DONE and step files).
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path

import numpy as np

from navol.atomic import write_atomic
from navol.bench.failures import FAILURE_CAUSES, failure_cells
from navol.bench.records import ResultSet, read_records
from navol.experiment.compute import compute_table, status
from navol.experiment.ledger import charge, stage_charged_minutes, step_record
from navol.experiment.plan import ABLATIONS, RULES, ExperimentConfig, Stage, stage_dir, stage_name
from navol.experiment.statistics import SeedEstimate, arm_estimate, paired_estimate, points, words

logger = logging.getLogger(__name__)

__all__ = ["load_results", "eval_records", "write_report", "PAPER", "markdown"]

#: the paper's figures (its own benchmark, mSR / mSPL %), for the table beside ours
PAPER = {"O": (42.2, 37.7), "N": (69.0, 63.7), "S": (48.3, 45.5), "B": None,
         "N-rho1": (43.9, 41.4), "N-scenes1": (57.8, 53.4), "N-scenes10": (64.8, 60.5),
         "N-T16": None, "N-T64": None, "N-nopost": (64.2, 59.2), "N-nocamrand": (66.0, 59.2),
         "critic": (67.1, 61.6),  # the paper's N without its critic at test time
         "paper-T8": (67.9, None), "paper-T32": (68.5, None)}
ARM_TEXT = {"O": "O: offline prior, other scene family (NavDP analogue)", "N": "N: NavOL online from O",
            "B": "B: O + offline fine-tuning, same compute as N", "S": "S: online from scratch, compute of O + N"}
#: the paper's Table 4 rows among the ablations (the others are this project's own)
PAPER_ABLATIONS = ("N-rho1", "N-scenes1", "N-scenes10", "N-T16", "N-T64", "N-nopost", "N-nocamrand")
ABLATION_TEXT = {"N-rho1": "rho = 1 (no expert execution)", "N-scenes1": "1 training scene",
                 "N-scenes10": "10 training scenes", "N-T16": "rollout T = 16 (halved)",
                 "N-T64": "rollout T = 64 (doubled)", "N-nopost": "expert without path processing",
                 "N-nocamrand": "no camera randomisation",
                 "N-bearing100": "expert labels limited to 100° off the heading (not in the paper)",
                 "critic": "with the critic at test time (8 samples ranked)"}


def eval_records(results: Path, stage: str, label: str, sub: str = "") -> ResultSet | None:
    """The records ``<label>.csv`` (in subfolder ``sub``, e.g. ``curve``) of the evaluation of stage
    ``stage`` (its stage ``eval:<stage>``); None until that evaluation is DONE or if it has no such file."""
    d = stage_dir(results, f"eval:{stage}")
    p = d / sub / f"{label}.csv"
    return read_records(p) if (d / "DONE").is_file() and p.is_file() else None


def load_results(cfg: ExperimentConfig, stages: dict[str, Stage]) -> dict[str, dict[int, ResultSet]]:
    """Final-checkpoint records of every evaluated arm: ``{arm: {seed: ResultSet}}`` (baselines by name)."""
    res = Path(cfg.results)
    out: dict[str, dict[int, ResultSet]] = {}
    for name, st in stages.items():
        if name.startswith("eval:") or not st.checkpoint_from:
            continue
        rs = eval_records(res, name, f"{st.arm}-seed{st.seed}")
        if rs is not None:
            out.setdefault(st.arm, {})[st.seed] = rs
    for label in ("oracle", "straight", "reactive"):
        rs = eval_records(res, "baselines", label)
        if rs is not None:
            out[label] = {0: rs}
    crit_dir = stage_dir(res, "eval:critic")
    crit = sorted(crit_dir.glob("*-critic.csv")) if (crit_dir / "DONE").is_file() else []
    if crit:
        rs = read_records(crit[0])
        out["critic"] = {int(rs.agent.split("-seed")[1].split("-")[0]): rs}
    return out


def _pct(x: float) -> str:
    return "–" if x is None or math.isnan(x) else f"{100 * x:.1f}"


def _ci(lo: float, hi: float) -> str:
    return "–" if math.isnan(lo) else f"[{100 * lo:.1f}, {100 * hi:.1f}]"


def _sets(results: dict, arm: str) -> list[ResultSet]:
    return [results[arm][k] for k in sorted(results.get(arm, {}))]


def _scene_table(results: dict, rows: list[tuple[str, str]]) -> list[str]:
    """Table 1 layout: SR / SPL per scene, then mSR / mSPL (means over the arm's seeds)."""
    first = next((s for arm, _ in rows for s in _sets(results, arm)), None)
    if first is None:
        return ["_no evaluated arm yet_"]
    scenes = sorted(set(first.scenes))
    head = "| arm | seeds | " + " | ".join(f"{s} SR / SPL" for s in scenes) + " | **mSR** | **mSPL** | paper mSR / mSPL |"
    lines = [head, "|" + "---|" * (len(scenes) + 5)]
    for arm, label in rows:
        sets = _sets(results, arm)
        if not sets:
            continue
        cells = []
        for sc in scenes:
            sr = np.mean([np.mean([r.success for r in s.records if r.scene == sc]) for s in sets])
            spl = np.mean([np.mean([r.spl for r in s.records if r.scene == sc]) for s in sets])
            cells.append(f"{100 * sr:.0f} / {100 * spl:.0f}")
        msr, mspl = arm_estimate(sets, "success").mean, arm_estimate(sets, "spl").mean
        paper = PAPER.get(label.split(":")[0]) if ":" in label else PAPER.get(arm)
        ptxt = f"{paper[0]} / {paper[1] if paper[1] is not None else '–'}" if paper else "–"
        lines.append(f"| {label} | {len(sets)} | " + " | ".join(cells) + f" | **{_pct(msr)}** | **{_pct(mspl)}** | {ptxt} |")
    return lines


def _seed_table(results: dict, arms: list[tuple[str, str]]) -> list[str]:
    lines = ["| arm | seed | mSR [95 % CI, episodes] | mSPL | collisions / episode |", "|---|---|---|---|---|"]
    across = ["| arm | seeds | mSR | 95 % CI (episodes) | 95 % CI (seeds) | mSPL | 95 % CI (seeds) |",
              "|---|---|---|---|---|---|---|"]
    for arm, label in arms:
        sets = _sets(results, arm)
        if not sets:
            continue
        sr, spl = arm_estimate(sets, "success"), arm_estimate(sets, "spl")
        for k, s, e, p in zip(sorted(results[arm]), sets, sr.per_seed, spl.per_seed):
            coll = float(np.mean([r.collisions for r in s.records]))
            lines.append(f"| {label} | {k} | {_pct(e.mean)} {_ci(e.lo, e.hi)} | {_pct(p.mean)} | {coll:.2f} |")
        across.append(f"| {label} | {len(sets)} | {_pct(sr.mean)} | {_ci(*sr.episodes)} | {_ci(*sr.seeds)} | "
                      f"{_pct(spl.mean)} | {_ci(*spl.seeds)} |")
    return lines + [""] + across


def _failure_table(results: dict, arms: list[tuple[str, str]]) -> list[str]:
    """Failures of every evaluated arm and seed by cause (:func:`navol.bench.failures.failure_cells`)."""
    lines = ["Every failure, classified by its last 4.5 s (the benchmark's stuck window;",
             "`navol.bench.failures.classify_failure`): **pressed** = against an obstacle, **oscillating** /",
             "**turning** = turning in place back and forth / one way, **stopped** = standing in free space,",
             "**timeout** = the 120 s cap. Share of the row's failures in brackets.", "",
             "| arm | seed | failures | " + " | ".join(FAILURE_CAUSES) + " |", "|---|---|---|" + "---|" * len(FAILURE_CAUSES)]
    unlabelled = []
    for arm, label in arms:
        for k in sorted(results.get(arm, {})):
            cells = failure_cells(results[arm][k].records)
            if cells is None:
                unlabelled.append(f"{arm}/seed-{k}")
                continue
            lines.append(f"| {label} | {k} | " + " | ".join(cells) + " |")
    if unlabelled:
        lines += ["", f"Records without failure labels (evaluated before failures were classified): "
                  f"{', '.join(unlabelled)}."]
    return lines


def _common_seeds(results: dict, a: str, b: str) -> list[int]:
    return sorted(set(results.get(a, {})) & set(results.get(b, {})))


def _pair(results: dict, a: str, b: str) -> SeedEstimate | None:
    seeds = _common_seeds(results, a, b)
    if not seeds:
        return None
    return paired_estimate([results[a][k] for k in seeds], [results[b][k] for k in seeds], "success")


def _differences(results: dict, main: str, other: str) -> tuple[list[str], dict[str, SeedEstimate]]:
    """The paired differences of the claim (N − O, N − B, N − S, S − O) and the other online rule's
    against its prior (``other`` − O: the paper's rule when the main N is the replay one)."""
    pairs = (("N", main, "O", "O"), ("N", main, "B", "B"), ("N", main, "S", "S"), ("S", "S", "O", "O"),
             (other, other, "O", "O"))
    lines, found = [], {}
    for nb, b, na, a in pairs:
        est = _pair(results, a, b)
        if est is None:
            lines.append(f"- {nb} − {na}: not evaluated yet")
            continue
        found[f"{nb}-{na}"] = est
        per = ", ".join(f"seed {k}: {points(e.mean)} [{points(e.lo)}, {points(e.hi)}]"
                        for k, e in zip(_common_seeds(results, a, b), est.per_seed))
        lines.append(f"- {words(nb, na, est)}. Per seed: {per}.")
    return lines, found


def _ablation_table(results: dict, main: str, other: str) -> list[str]:
    lines = ["| variant | seed | mSR | mSPL | variant − N (paired, SR points) | paper mSR / mSPL |",
             "|---|---|---|---|---|---|"]
    rows = [(main, f"N ({main}, the main rule)"), (other, f"N with the other rule ({other})")]
    rows += [(a, ABLATION_TEXT[a]) for a in ABLATIONS] + [("critic", ABLATION_TEXT["critic"])]
    for arm, label in rows:
        for k in sorted(results.get(arm, {})):
            s = results[arm][k]
            sr, spl = arm_estimate([s], "success").mean, arm_estimate([s], "spl").mean
            if arm != main and k in results.get(main, {}):
                d = paired_estimate([results[main][k]], [s], "success")
                dtxt = f"{points(d.mean)} [{points(d.episodes[0])}, {points(d.episodes[1])}]"
            else:
                dtxt = "reference" if arm == main else "–"
            paper = PAPER.get("N" if arm in (main, "critic") else arm)  # the paper's N ranks with its critic
            ptxt = f"{paper[0]} / {paper[1] if paper[1] is not None else '–'}" if paper else "–"
            if arm == "critic":
                ptxt += f" (without the critic {PAPER['critic'][0]} / {PAPER['critic'][1]})"
            lines.append(f"| {label} | {k} | {_pct(sr)} | {_pct(spl)} | {dtxt} | {ptxt} |")
    return lines


def _curve_points(cfg: ExperimentConfig, stages: dict[str, Stage], results: dict, arm: str
                  ) -> list[tuple[float, float]]:
    """(core-hours, SR on the curve subset) along ``arm``'s run at the first seed."""
    res, k0 = Path(cfg.results), cfg.seeds[0]
    name = stage_name(arm, k0)
    done_p = res / name / "DONE"
    if not done_p.is_file() or not (res / name / "eval" / "DONE").is_file():
        return []
    done = json.loads(done_p.read_text())
    st = stages[name]
    base = 0.0 if arm == "S" else stage_charged_minutes(res / stage_name("O", k0))
    base += sum(charge(step_record(res / name, s.name)) for s in st.steps
                if s.kind == "collect" and step_record(res / name, s.name))
    pts: list[tuple[float, float]] = []
    subset = None
    for c in done.get("curve", []):
        rs = eval_records(res, name, f"{st.arm}-seed{k0}-{c['name']}", "curve")
        if rs is not None:
            subset = set(rs.keys)
            pts.append(((base + c["train_seconds"] / 60) / 60, float(rs.column("success").mean())))
    final = results.get(st.arm, {}).get(k0)
    if final is not None and subset:
        s = [r.success for r in final.records if r.key in subset]
        pts.append(((base + done.get("train_seconds", 0.0) / 60) / 60, float(np.mean(s))))
    o = results.get("O", {}).get(k0)
    if arm != "S" and o is not None and subset:
        pts.insert(0, (stage_charged_minutes(res / stage_name("O", k0)) / 60, float(np.mean([r.success for r in o.records if r.key in subset]))))
    return pts


def _plot_curves(curves: dict[str, list[tuple[float, float]]], path: Path) -> Path | None:
    if not any(curves.values()):
        return None
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.0, 3.6), dpi=120)
    for name, pts in curves.items():
        if pts:
            x, y = zip(*pts)
            ax.plot(x, [100 * v for v in y], marker="o", label=name)
    ax.set_xlabel("CPU-core-hours (collection + training, O's included for N and B)")
    ax.set_ylabel("SR on 200 benchmark episodes [%]")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=4, frameon=False)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path


def _verdicts(results: dict, diffs: dict[str, SeedEstimate], main: str) -> list[str]:
    out = []
    d = diffs.get("N-O")
    if d is None:
        out.append("- N − O ≥ +15 SR points, CI above 0 at every seed: **not evaluated yet**")
    else:
        every = all(e.lo > 0 for e in d.per_seed)
        ok = d.mean >= 0.15 and every
        out.append(f"- N − O ≥ +15 SR points with a CI above 0 at every seed (the paper: +26.8): "
                   f"**{'reproduced' if ok else 'not reproduced'}** ({points(d.mean)} points over {d.n_seeds} "
                   f"seed(s); CI above 0 at {sum(e.lo > 0 for e in d.per_seed)} of {d.n_seeds})")
    for key, text in (("N-B", "N − B > 0 with a CI above 0 (online data beats the same compute offline)"),
                      ("S-O", "S − O > 0 (the paper: from scratch 48.3 > NavDP 42.2)")):
        d = diffs.get(key)
        if d is None:
            out.append(f"- {text}: **not evaluated yet**")
        else:
            ok = d.episodes[0] > 0 if key == "N-B" else d.mean > 0
            out.append(f"- {text}: **{'reproduced' if ok else 'not reproduced'}** ({points(d.mean)} points)")
    return out + _ablation_verdicts(results, main)


def _ablation_verdicts(results: dict, main: str) -> list[str]:
    """The paper's ablations against N (its Table 4: each one below N, rho = 1 lowest) and the critic at
    test time (the paper: without it below N), paired at the seeds both have."""
    critic = _pair(results, main, "critic")
    critic_line = (f"- the critic at test time (the paper: {PAPER['N'][0]} with it, {PAPER['critic'][0]} without): "
                   + (f"**{'reproduced' if critic.episodes[0] > 0 else 'not reproduced'}** ("
                      f"{words('with', 'without', critic)})" if critic is not None else "**not evaluated yet**"))
    est = {a: e for a in PAPER_ABLATIONS if (e := _pair(results, main, a)) is not None}  # one bootstrap each
    rows = list(est)
    if not rows:
        return [f"- the ablation ranking (the paper: each of its {len(PAPER_ABLATIONS)} ablations below N): "
                "**not evaluated yet**", critic_line]
    below = [a for a in rows if est[a].episodes[1] < 0]
    above = [a for a in rows if est[a].episodes[0] > 0]
    ranked = ", ".join(f"{ABLATION_TEXT[a]} {points(est[a].mean)}" for a in sorted(rows, key=lambda a: est[a].mean))
    paper = ", ".join(ABLATION_TEXT[a] for a in sorted((a for a in PAPER_ABLATIONS if PAPER.get(a)),
                                                       key=lambda a: PAPER[a][0]))
    ok = len(below) == len(PAPER_ABLATIONS)
    spread = _seed_spread(results, main, max(abs(e.mean) for e in est.values()))
    out = [f"- the ablation ranking (the paper: each of its {len(PAPER_ABLATIONS)} ablations below N): "
           f"**{'reproduced' if ok else 'not reproduced'}** ({len(rows)} of {len(PAPER_ABLATIONS)} evaluated; "
           f"below N with the CI below 0: {len(below)}{_names(below)}; above N with the CI above 0: "
           f"{len(above)}{_names(above)}; the rest indistinguishable from N). Variant − N here, lowest first: "
           f"{ranked}. The paper's order, lowest first: {paper}.{spread}", critic_line]
    return out


def _seed_spread(results: dict, main: str, largest: float) -> str:
    """How far N's own training seeds lie apart, against ``largest`` (the largest |variant − N|): the
    scale of training-run noise, which the episode CIs of one-seed ablations do not cover."""
    sr = [arm_estimate([s], "success").mean for _, s in sorted(results.get(main, {}).items())]
    if len(sr) < 2:
        return ""
    spread = max(sr) - min(sr)
    than = "at least as far apart as" if spread >= largest else "less far apart than"
    return (f" Each ablation is one training run, and its episode CI does not cover training-run noise: N's own "
            f"{len(sr)} seeds lie {100 * spread:.1f} points apart (SD {100 * float(np.std(sr, ddof=1)):.1f}), "
            f"{than} the largest difference here ({100 * largest:.1f})")


def _names(arms: list[str]) -> str:
    return f" ({', '.join(ABLATION_TEXT[a] for a in arms)})" if arms else ""


def _commands(cfg: ExperimentConfig, stages: dict[str, Stage]) -> list[str]:
    res = Path(cfg.results)
    lines = []
    for name in stages:
        d = stage_dir(res, name) / "DONE"
        if d.is_file():
            for c in json.loads(d.read_text()).get("commands", []):
                lines.append(f"    # {name}\n    {c}")
    return lines


def _curve_table(curves: dict[str, list[tuple[float, float]]]) -> list[str]:
    """The curve figure's points as a table (arm, core-hours, SR on the curve subset)."""
    rows = [f"| {name} | {', '.join(f'{h:.2f} h: {100 * sr:.1f}' for h, sr in pts)} |"
            for name, pts in curves.items() if pts]
    if not rows:
        return []
    return ["| arm (seed 0) | core-hours: SR % on the curve episodes (25 per scene) |", "|---|---|", *rows, ""]


def markdown(cfg: ExperimentConfig, stages: dict[str, Stage], main_rule: str | None, results: dict,
             figure: Path | None, curves: dict[str, list[tuple[float, float]]] | None = None) -> str:
    """The report's text."""
    main = f"N-{main_rule}" if main_rule else "N-latest"
    other = next(f"N-{r}" for r in RULES if f"N-{r}" != main)
    sel = Path(cfg.results) / "select" / "validation.json"
    sel_txt = ["Stage `select` has not run yet: the main rule is not chosen."]
    if sel.is_file():
        v = json.loads(sel.read_text())["results"]
        sel_txt = [f"Closed-loop validation in the training pool at seed {cfg.seeds[0]} (never the benchmark): "
                   + ", ".join(f"`{r}` {100 * v[r]['val/success']:.1f} % SR" for r in sorted(v))
                   + f"; the main N uses the **{main_rule}** rule."]
    rows = [("O", ARM_TEXT["O"]), (main, ARM_TEXT["N"] + f" ({main_rule or 'latest'} rule)"), ("B", ARM_TEXT["B"]),
            ("S", ARM_TEXT["S"]), ("oracle", "oracle (privileged expert)"), ("reactive", "reactive depth"),
            ("straight", "straight to goal")]
    diff_lines, diffs = _differences(results, main, other)
    parts = [
        "# NavOL's claim, tested: online imitation against its prior and the same compute offline",
        "",
        "Generated by `navol reproduce --stage report` from `results/reproduce/` (records, DONE and step files);",
        "no number here is typed by hand. Benchmark: `benchmarks/navol-procedural-v1` (8 held-out scenes × 100",
        "episodes, 120 s cap), every arm with 1 sample, no ranking, DDPM 10 steps (the critic row aside).",
        "",
        "## Status", "", *status(cfg, stages), "",
        "## Set-up", "",
        "- O's scene family: mixed procedural styles at size 0.7 and clutter 0.4 (smaller, sparsely furnished",
        "  rooms), scene seeds 100000–100039. The benchmark's family (and the training pool of N, B, S): size 1.0,",
        "  clutter 1.0, scene seeds 0–39. Benchmark scenes come from seeds ≥ 1,000,000.",
        f"- Budgets of the first sittings: O {cfg.prior_min:g} wall-clock minutes of pretraining after its collection",
        f"  (one single-threaded process on a shared machine); N {cfg.online_min:g} CPU-minutes; B {cfg.online_min:g}",
        "  CPU-minutes including its data collection. They bought different work on different machines (Compute,",
        f"  below), so later stages are budgeted in updates: O {cfg.prior_steps} offline steps, N-replay",
        f"  {cfg.replay_iterations} iterations, N-latest {cfg.latest_iterations}, B {cfg.b_steps} offline steps after its collection",
        f"  (the means of what the first seeds made), the ablations {cfg.ablation_iterations} iterations (what N made at",
        f"  seed 0, their reference), S {cfg.s_iterations} iterations (the paper's rule",
        "  from scratch: its encoder is trained, which the replay rule's cached tokens exclude), which cost what O",
        "  and the main N cost, at unit costs measured side by side on one machine",
        "  (`python benchmarks/experiment_unit_costs.py`, results/reproduce/unit_costs.json). Online arms also pay",
        "  for their in-training closed-loop validation (16 training-pool episodes every 40 iterations); B does not.",
        f"- Seeds: {', '.join(map(str, cfg.seeds))} (O, N, B, S); ablations at seed {cfg.ablation_seeds[0]}.",
        *[f"- {t}" for t in sel_txt], "",
        "## Main table (laid out like the paper's Table 1; SR / SPL in %, means over seeds)", "",
        *_scene_table(results, rows), "",
        "## Per seed and across seeds", "",
        *_seed_table(results, rows[:4]), "",
        "## Why episodes fail", "",
        *_failure_table(results, [*rows[:4], (other, f"N, the other rule ({other})"),
                                  *((a, f"{a}: {ABLATION_TEXT[a]}") for a in (*ABLATIONS, "critic")), *rows[4:]]), "",
        "## Paired differences (same episodes, seed k against seed k)", "",
        "The bracket is the 95 % CI over episodes (paired, scene-stratified bootstrap of the seed-averaged",
        "difference); the interval over seeds (Student t) follows.", "",
        *diff_lines, "",
        "## Ablations of N (laid out like the paper's Table 4)", "",
        "Every variant is N's run at its seed with one thing changed (its budget, in updates, in the Compute",
        "table), evaluated as N (1 sample, no ranking); the critic row is N's checkpoint with 8 samples ranked by",
        "its critic. The paper's N ranks its samples with the critic, so its 'without the critic' figure is the",
        "one to read beside our N.", "",
        *_ablation_table(results, main, other), "",
        "## Compute (laid out like the paper's Table 5, in CPU-core-hours)", "",
        *compute_table(cfg, stages), "",
        "## Learning curves", "",
        "SR on the curve episodes against the CPU-core-hours each arm had spent, O's included for N and B, on the",
        "machine it ran on: N and B at seed 0 ran on a first sitting's machine, S on a later one, where the same",
        "work took several times less CPU time (Compute).", "",
        (f"![SR against core-hours]({figure.name})" if figure else "_no curve evaluated yet_"), "",
        *_curve_table(curves or {}),
        "## What reproduced", "", *_verdicts(results, diffs, main), "",
        "Diagnoses of the online arms (measured outside this experiment's stages): online and offline",
        "sample building agree (`benchmarks/online_offline_consistency.py`); the states online rollouts",
        "visit carry far more expert labels behind the robot, which the benchmark's tracker does not",
        "execute, than the DART data (`benchmarks/online_label_bearing.py`, docs/training.md); ablation",
        "N-bearing100 trains N with those labels limited to a bearing the tracker executes.", "",
        "## Commands", "", "    navol reproduce --stage all --jobs 2", "", *_commands(cfg, stages), "",
    ]
    return "\n".join(parts)


def write_report(cfg: ExperimentConfig, stages: dict[str, Stage], main_rule: str | None, path: Path) -> Path:
    """Write the report to ``path`` (and its curve figure beside it); returns the path."""
    results = load_results(cfg, stages)
    main = f"N-{main_rule}" if main_rule else "N-latest"
    other = next(f"N-{r}" for r in RULES if f"N-{r}" != main)
    curves = {f"N ({main})": _curve_points(cfg, stages, results, main),
              f"{other} (the other rule)": _curve_points(cfg, stages, results, other),
              "B": _curve_points(cfg, stages, results, "B"), "S": _curve_points(cfg, stages, results, "S")}
    fig = _plot_curves(curves, path.with_name(path.stem + "_curves.png"))
    write_atomic(path, markdown(cfg, stages, main_rule, results, fig, curves))
    return path
