"""What the experiment's stages cost, for its report: the compute table (laid out like the NavOL
paper's Table 5, in CPU-core-minutes and -hours, from the step records every command leaves) and
the status line, which projects what is left from the finished stages of the same kind."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from navol.experiment.ledger import charge, stage_charged_minutes, step_record
from navol.experiment.plan import ExperimentConfig, Stage, stage_dir

__all__ = ["compute_table", "status"]


def compute_table(cfg: ExperimentConfig, stages: dict[str, Stage]) -> list[str]:
    res = Path(cfg.results)
    rows, lines, total = _stage_costs(res, stages), [], 0.0
    for r in rows:
        s = r["collect"] + r["train"] + r["eval"]
        total += s
        work = f" ({r['train_wall'] / 60:.1f} wall, {r['updates']} updates)" if r["updates"] is not None else ""
        rate = f"{60 * r['train'] / r['updates']:.2f}" if r["updates"] else "–"
        lines.append(f"| {r['name']} | {r['collect']:.1f} min | {r['train']:.1f} min{work} | {rate} | "
                     f"{r['eval']:.1f} min | {s / 60:.2f} | {r['budget']} |")
    for extra in ("baselines", "critic"):
        rec = step_record(res / extra / "eval", "final")
        if rec:
            total += charge(rec)
            lines.append(f"| eval:{extra} | – | – | – | {charge(rec):.1f} min | {charge(rec) / 60:.2f} | – |")
    minutes = _unit_cost_minutes(res)
    if minutes:
        total += minutes
        lines.append(f"| unit costs (S's budget; `benchmarks/experiment_unit_costs.py`) | – | {minutes:.1f} min | – | – | "
                     f"{minutes / 60:.2f} | – |")
    lines.append(f"| **all so far** | | | | | **{total / 60:.2f}** | |")
    head = ["CPU time of every command (its processes and threads), in core-minutes. The training column also "
            "gives the wall time of the training command and the updates it made (online iterations or offline "
            "steps), and the next one their CPU cost: a CPU-second is not a fixed amount of work. The same "
            f"commands cost more CPU time on the machines of the first sittings than on a later one "
            f"({_speed_ratios(rows)}), so "
            "the first stages' budgets (last column: O's in wall-clock minutes, N's and B's in CPU-minutes) "
            "gave other seeds, on other machines, other work. Later stages are budgeted in updates, the means "
            "of what the first seeds made (`ExperimentConfig`), so each seed repeats the others' work.", "",
            "| stage | collection | training (wall, updates) | CPU-s / update | evaluation | total core-hours | budget |",
            "|---|---|---|---|---|---|---|"]
    return head + lines + _wall_charged(res, stages)


def _stage_costs(res: Path, stages: dict[str, Stage]) -> list[dict]:
    """What every finished training stage was charged, from its step records: core-minutes of its
    collections (each, and in all), training (and its wall time), evaluation (and its final step),
    its updates and its budget."""
    rows = []
    for name, st in stages.items():
        if name.startswith("eval:") or not (res / name / "DONE").is_file():
            continue
        r = {"name": name, "arm": st.arm, "collects": [], "train": 0.0, "train_wall": 0.0, "eval": 0.0,
             "eval_final": None, "updates": _last_step(res / name / "metrics.jsonl"),
             "budget": _budget_text(json.loads((res / name / "DONE").read_text()))}
        for step in st.steps:
            rec = step_record(res / name, step.name)
            if rec and step.kind == "collect":
                r["collects"].append(charge(rec))
            elif rec:
                r["train"] += charge(rec)
                r["train_wall"] += float(rec.get("wall_s", 0.0))  # killed attempts included (ledger)
        ev = stages.get(f"eval:{name}")
        for step in ev.steps if ev is not None else ():
            rec = step_record(res / name / "eval", step.name)
            if rec:
                r["eval"] += charge(rec)
                r["eval_final"] = charge(rec) if step.name == "final" else r["eval_final"]
        r["collect"] = sum(r["collects"])
        rows.append(r)
    return rows


def _speed_ratios(rows: list[dict]) -> str:
    """How much more CPU time the same work took under CPU / wall budgets (the first sittings) than
    under update budgets (rows of :func:`_stage_costs`): per training update of N-replay and B, per
    collection, per evaluation."""
    acc: dict[tuple[str, bool], list[float]] = {}
    for r in rows:
        work = r["budget"].endswith("updates")
        if r["name"] != "heldout":
            for c in r["collects"]:
                acc.setdefault(("collections", work), []).append(c)
        if r["arm"] in ("N-replay", "B") and r["updates"]:
            acc.setdefault((f"{r['arm']}'s updates", work), []).append(r["train"] / r["updates"])
        if r["eval_final"] is not None:
            acc.setdefault(("evaluations", work), []).append(r["eval_final"])
    parts = [f"{k} {np.mean(acc[(k, False)]) / np.mean(acc[(k, True)]):.1f}x"
             for k in ("N-replay's updates", "B's updates", "collections", "evaluations")
             if (k, False) in acc and (k, True) in acc]
    return ", ".join(parts) or "no stage under an update budget finished yet"


def _unit_cost_minutes(res: Path) -> float:
    """CPU-minutes of the measurement S's update budget comes from (results/.../unit_costs.json)."""
    p = res / "unit_costs.json"
    return sum(r["cpu_s"] for r in json.loads(p.read_text())["runs"]) / 60 if p.is_file() else 0.0


def _budget_text(done: dict) -> str:
    """A stage's budget, from its DONE: the training command's limit (minutes) or its update count."""
    train = next((c.split() for c in done.get("commands", []) if c.startswith("navol train ")), None)
    if not train:
        return "–"
    if "--time-limit-clock" in train and train[train.index("--time-limit-clock") + 1] == "cpu":
        return f"{float(done.get('budget_core_minutes', 0)):g} CPU-min"  # the runner adds the limit it computes
    if "--time-limit-min" in train:
        return f"{float(train[train.index('--time-limit-min') + 1]):g} wall-min"
    flag = "--steps" if "--steps" in train else "--iterations" if "--iterations" in train else None
    return f"{train[train.index(flag) + 1]} updates" if flag else "–"


def _wall_charged(res: Path, stages: dict[str, Stage]) -> list[str]:
    """A note naming the steps whose killed attempts are charged their wall time (an upper bound of
    their CPU time: the heartbeats of those attempts carried no CPU time)."""
    items = []
    for name, st in stages.items():
        sdir = res / name[len("eval:"):] / "eval" if name.startswith("eval:") else res / name
        for step in st.steps:
            rec = step_record(sdir, step.name) if (sdir / "steps").is_dir() else None
            killed = float(rec.get("killed_attempt_s", 0.0)) if rec else 0.0
            if killed > 0 and float(rec.get("killed_attempt_wall_s", killed)) == killed:
                items.append(f"{name} {step.name} ({killed / 60:.1f} min)")
    if not items:
        return []
    return ["", "Killed attempts are charged their CPU time up to their last heartbeat; these were charged their "
            "wall time instead (an upper bound: their heartbeats did not record CPU time yet): "
            + ", ".join(items) + "."]


def _last_step(metrics: Path) -> int | None:
    """The last logged ``step`` of a run's metrics.jsonl (None without one)."""
    if not metrics.is_file():
        return None
    last = None
    for line in metrics.read_text().splitlines():
        if line.strip():
            last = json.loads(line).get("step", last)
    return int(last) if last is not None else None


def status(cfg: ExperimentConfig, stages: dict[str, Stage]) -> list[str]:
    res = Path(cfg.results)
    done = [n for n in stages if (stage_dir(res, n) / "DONE").is_file()]
    todo = [n for n in stages if n not in done]
    return [f"{len(done)} of {len(stages)} stages done. Still to run: " + (", ".join(todo) if todo else "none") + ".",
            "", _projection(res, stages, done, todo)]


def _kind(name: str, stages: dict[str, Stage]) -> str:
    """What a stage's cost is estimated from: its arm (N's ablations: N's online arms), or for an
    evaluation whether it also evaluates learning-curve checkpoints (the critic row, 8 samples a step, is its own)."""
    if name == "eval:critic":
        return name
    if name.startswith("eval:"):
        return "eval+curve" if len(stages[name].steps) > 1 else "eval"
    arm = stages[name].arm
    return "N" if arm.startswith("N-") else arm


def _projection(res: Path, stages: dict[str, Stage], done: list[str], todo: list[str]) -> str:
    """Core-hours spent, and the cost of the stages still to run, estimated from the finished stages of
    their kind (:func:`_kind`; the stage's CPU budget where none has finished): at their mean cost, and
    at the cost of the one that finished last (the latest machine's speed: a CPU-second's work varies)."""
    cost = {n: stage_charged_minutes(stage_dir(res, n)) for n in done}
    by_kind: dict[str, list[tuple[str, float]]] = {}
    for n in done:
        finished = json.loads((stage_dir(res, n) / "DONE").read_text() or "{}").get("finished", "")
        by_kind.setdefault(_kind(n, stages), []).append((finished, cost[n]))
    mean = {k: float(np.mean([c for _, c in v])) for k, v in by_kind.items()}
    latest = {k: max(v)[1] for k, v in by_kind.items()}
    spent = sum(cost.values()) + _unit_cost_minutes(res)
    left_mean, left_latest = (_left(res, stages, todo, est) / 60 for est in (mean, latest))
    full = _left(res, stages, list(stages), latest) / 60
    again = (f"The whole experiment from nothing (no committed results), every stage at the latest machine's cost "
             f"of its kind: about {full:.1f} core-hours, {full / 2:.1f} hours with two stages side by side.")
    if not todo:
        return f"Spent: {spent / 60:.1f} CPU-core-hours, every stage done. {again}"
    return (f"Spent so far: {spent / 60:.1f} CPU-core-hours. The {len(todo)} stage(s) still to run would cost about "
            f"{left_mean:.1f} more at the mean cost of finished stages of the same kind (arm, or evaluation with / "
            f"without learning curve), the whole experiment about {spent / 60 + left_mean:.0f} core-hours; at the cost "
            f"of the latest finished stage of each kind (the latest machine), about {left_latest:.1f} more, "
            f"{left_latest / 2:.1f} hours on this 2-core machine with two stages side by side. {again}")


def _left(res: Path, stages: dict[str, Stage], todo: list[str], est: dict[str, float]) -> float:
    """Core-minutes the stages ``todo`` would cost at ``est`` (core-minutes by kind)."""
    left = 0.0
    for n in todo:
        st = stages[n]
        if _kind(n, stages) in est:
            left += est[_kind(n, stages)]
        elif st.budget_min:  # a CPU budget: S's includes what O was charged
            left += st.budget_min + sum(stage_charged_minutes(stage_dir(res, c)) for c in st.charged_from)
        elif st.arm == "S":  # updates that cost what O and N cost
            left += sum(est[k] for k in ("O", "N") if k in est)
    return left
