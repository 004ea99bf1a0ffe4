"""Write docs/policy_results.md (and its curve PNG) from committed result files — no typed numbers.

    python benchmarks/policy_results.py --results results/cpu-small-v1 --out docs/policy_results.md

Reads, under ``--results``:

* ``eval/*.csv`` — ``navol bench eval`` records on all 800 episodes of
  ``benchmarks/navol-procedural-v1`` at the manifest's 120 s cap (the shipped policy,
  straight-to-goal, reactive; optional extra policy variants such as ``@rank=false``);
* ``eval-previous/*.csv``, ``eval-stages/*.csv`` — the same records for the previous release and for
  the recipe's other arms, compared paired with the shipped policy;
* ``validation*.json`` — ``benchmarks/validate_policy.py`` outputs (model selection);
* ``diag.json`` — ``benchmarks/diagnose_policy.py`` output for the checkpoints named in
  ``diag_labels.json`` (label -> checkpoint key);
* ``curve.csv`` — ``minutes,stage,checkpoint,episodes,success,spl`` rows: SR of
  intermediate checkpoints on the first episodes of every scene;
* ``<stage>/DONE`` — the commands and wall time of every recipe stage.

Every difference is written as "A − B = d [lo, hi]" with A and B named: the paired
bootstrap of ``navol.bench.metrics.paired_difference`` (episodes matched by scene and id,
stratified by scene, 2000 resamples, seed 0).
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

from navol.bench import metrics
from navol.bench.failures import FAILURE_CAUSES, collision_cells, count_failures, failure_cells
from navol.bench.records import read_records
from navol.bench.report import markdown_report


def _summ(r):
    scenes = [x.scene for x in r.records]
    vals = {"success": np.array([x.success for x in r.records], float), "spl": np.array([x.spl for x in r.records]),
            "spl_euclidean": np.array([x.spl_euclidean for x in r.records])}
    return metrics.aggregate(scenes, vals)


def _diff(a, b, field: str) -> str:
    """'A − B = d [lo, hi] points' (paired, same episodes)."""
    get = (lambda x: float(x.success)) if field == "success" else (lambda x: float(getattr(x, field)))
    est = metrics.paired_difference([x.key for x in b.records], np.array([get(x) for x in b.records]),
                                    [x.key for x in a.records], np.array([get(x) for x in a.records]))
    scale, unit = (100.0, " points") if field in ("success", "spl") else (1.0, "")
    return (f"{a.agent} − {b.agent} = {est.mean * scale:+.1f} [{est.lo * scale:+.1f}, {est.hi * scale:+.1f}]"
            f"{unit}")


def _validation(root: Path) -> list[str]:
    body = {"randomized": "randomised robot size and camera height / pitch, as in the training data",
            "fixed": "the benchmark's robot and camera (radius 0.25 m, height 0.8 m, camera 0.3 m, pitch 0)"}
    lines = []
    for path in sorted(root.glob("validation*.json")):
        v = json.loads(path.read_text())
        lines += [f"`{path.name}`: {v['episodes']} fixed episodes in the training scene pool (env seed {v['seed']}, "
                  f"{v['max_time']:.0f} s cap, one sample per step, {body[v.get('embodiment', 'randomized')]}), "
                  "written by `benchmarks/validate_policy.py`:", "",
                  "| checkpoint | SR | SPL | collisions / episode | stuck |", "|---|---|---|---|---|"]
        for ck, r in v["results"].items():
            lines.append(f"| `{ck}` | {100 * r['val/success']:.1f} % | {100 * r['val/spl']:.1f} % | "
                         f"{r['val/collisions']:.1f} | {100 * r['val/stuck']:.1f} % |")
        lines.append("")
    return lines or ["(no validation file)"]


def _previous(root: Path, pol) -> list[str]:
    """Paired comparisons on all 800 episodes against earlier releases (eval-previous/*.csv) and the
    recipe's other arms (eval-stages/*.csv)."""
    lines = []
    for p in sorted((root / "eval-previous").glob("*.csv")) + sorted((root / "eval-stages").glob("*.csv")):
        old = read_records(p)
        lines.append(f"- {old.agent}: SR {100 * np.mean([x.success for x in old.records]):.1f} % on "
                     f"{len(old.records)} episodes; SR: {_diff(pol, old, 'success')}; SPL: {_diff(pol, old, 'spl')}; "
                     f"collisions / episode: {_diff(pol, old, 'collisions')}")
    return lines or ["(no earlier release or other arm evaluated)"]


def _subset(root: Path, pol) -> list[str]:
    """Paired comparisons of variants evaluated on a subset against the shipped policy's records there."""
    from navol.bench.records import ResultSet
    lines = []
    for p in sorted((root / "eval-subset").glob("*.csv")):
        other = read_records(p)
        keys = {x.key for x in other.records}
        mine = ResultSet(pol.agent, pol.benchmark, [x for x in pol.records if x.key in keys], pol.meta)
        lines.append(f"- {other.agent} on {len(keys)} episodes (first episodes of every scene): SR "
                     f"{100 * np.mean([x.success for x in other.records]):.1f} % vs "
                     f"{100 * np.mean([x.success for x in mine.records]):.1f} %; SR: {_diff(other, mine, 'success')}; "
                     f"SPL: {_diff(other, mine, 'spl')}")
    return lines or ["(no subset evaluations)"]


def _ablation(root: Path) -> list[str]:
    """Paired comparisons between the runs in eval-ablation/ (listed in eval-ablation/pairs.json as [A, B])."""
    path = root / "eval-ablation" / "pairs.json"
    if not path.exists():
        return ["(no ablation evaluations)"]
    runs = {r.agent: r for r in (read_records(p) for p in sorted((root / "eval-ablation").glob("*.csv")))}
    lines = []
    for a, b in json.loads(path.read_text()):
        if a not in runs or b not in runs:
            lines.append(f"- {a} vs {b}: not evaluated (no results file)")
            continue
        ra, rb = runs[a], runs[b]
        lines.append(f"- on {len(ra.records)} episodes: SR {a} {100 * np.mean([x.success for x in ra.records]):.1f} %, "
                     f"{b} {100 * np.mean([x.success for x in rb.records]):.1f} %; SR: {_diff(ra, rb, 'success')}; "
                     f"collisions: {_diff(ra, rb, 'collisions')}")
    return lines


def _difficulty_table(results) -> list[str]:
    lines = ["| agent | easy SR | medium SR | hard SR |", "|---|---|---|---|"]
    for r in results:
        cells = []
        for d in ("easy", "medium", "hard"):
            s = [x.success for x in r.records if x.difficulty == d]
            cells.append(f"{100 * np.mean(s):.1f} % (n = {len(s)})" if s else "–")
        lines.append(f"| {r.agent} | " + " | ".join(cells) + " |")
    return lines


def _labelled(results, root: Path, dirs: list[Path]) -> tuple[list, list[str]]:
    """Every agent's records for the failure table, as (records, the JSON with their trajectories): those of
    ``results`` (in ``root/eval``), where they carry no failure labels replaced by a re-evaluation of the same
    agent in one of ``dirs`` (the cpu-small-v2 recipe's benchmark evaluations), plus the agents only those
    have. Returns (pairs, notes)."""
    extra = {r.agent: (r, d / f"{r.agent}.json")
             for d in dirs for r in (read_records(p) for p in sorted(d.glob("*.csv")))}
    out, notes = [], [f"`{d}`: not evaluated yet" for d in dirs if not d.is_dir()]
    for r in results:
        if r.agent in extra and _unlabelled(r):
            again, src = extra.pop(r.agent)
            out.append((again, src))
            n_old, n_new = (sum(not x.success for x in s.records) for s in (r, again))
            notes.append(f"{r.agent}: its row is a re-evaluation with failure labels (`{src.parent}`) on the same "
                         f"episodes, new draws of the policy: {n_new} failures, against {n_old} in the records above")
        else:
            out.append((r, root / "eval" / f"{r.agent}.json"))
    for agent, (_, src) in extra.items():
        notes.append(f"{agent}: records in `{src.parent}`, agent `{_agent_spec(src.parent)}` (the cpu-small-v2 "
                     "recipe's evaluation: docs/recipe_v2.md)")
    return out + list(extra.values()), notes


def _agent_spec(d: Path) -> str:
    """The ``--agent`` of the evaluation command in ``d``'s DONE marker ('?' without one)."""
    done = d / "DONE"
    cmds = json.loads(done.read_text()).get("commands", []) if done.is_file() else []
    argv = cmds[0].split() if cmds else []
    return argv[argv.index("--agent") + 1] if "--agent" in argv else "?"


def _unlabelled(r) -> bool:
    return failure_cells(r.records) is None


def _shipped_note(shipped: Path, agents: set[str]) -> list[str]:
    """Which failure-table row the shipped v2 checkpoint is (the lever in its ``training.json``); the other
    cpu-small-v2 rows are the recipe's candidates that were not shipped."""
    meta = shipped / "training.json"
    lever = json.loads(meta.read_text()).get("lever") if meta.is_file() else None
    row = f"cpu-small-v2-{lever}"
    if row not in agents:
        return []
    others = sorted(a for a in agents if a.startswith("cpu-small-v2") and a != row)
    return ["", f"The shipped `{shipped}` is the row {row} (the recipe's `prior/{lever}`, exported)"
            + (f"; not shipped: {', '.join(others)} (the recipe's other candidates run on the benchmark; "
               "cpu-small-v2 is its first, `prior/recovery`)." if others else ".")]


def _failures(results, notes: list[str], shipped: Path) -> list[str]:
    """Failures of every agent whose records carry failure labels, counted by cause."""
    modes = FAILURE_CAUSES
    lines = ["Every failure, classified by its last 30 steps (4.5 s, the benchmark's stuck window; "
             "`navol.bench.failures.classify_failure`): **pressed** = at least 20 % of the moves blocked or "
             "ending within 3 cm of contact; **oscillating** = the heading turned ≥ 45° in all but more than "
             "half of it reversed; **turning** = turned ≥ 45°, mostly one way; **stopped** = none of these, "
             "standing in free space; **timeout** = the 120 s cap. Share of the agent's failures in brackets.", "",
             "| agent | failures | " + " | ".join(modes) + " | stop time, median [s] | geodesic covered, median |",
             "|---|---|" + "---|" * len(modes) + "---|---|"]
    unlabelled = []
    for r in results:
        fails, cells = [x for x in r.records if not x.success], failure_cells(r.records)
        if cells is None:
            unlabelled.append(r.agent)
            continue
        t = np.median([x.sim_time for x in fails]) if fails else float("nan")
        cov = np.median([1 - min(x.final_distance / x.geodesic_length, 1) for x in fails]) if fails else float("nan")
        lines.append(f"| {r.agent} | " + " | ".join(cells) + f" | {t:.1f} | {100 * cov:.0f} % |")
    if notes:
        lines += [""] + [f"- {n}" for n in notes]
    lines += _shipped_note(shipped, {r.agent for r in results})
    if unlabelled:
        lines += ["", "Records without failure labels (written before failures were classified; rerun `navol bench "
                  f"eval` to label them): {', '.join(unlabelled)}."]
    return lines


def _collisions(results) -> list[str]:
    """Every agent's colliding steps split by outcome: how much of the collision count its failures make."""
    lines = ["A colliding step is a control step whose move the walkable map blocked (`collisions` in the records).",
             "", "| agent | colliding steps / episode | per success | per failure | failures' share of all "
             "colliding steps | per pressed failure |", "|---|---|---|---|---|---|"]
    return lines + [f"| {r.agent} | " + " | ".join(collision_cells(r.records)) + " |" for r in results]


def _contact_recovery(path: Path) -> list[str]:
    """The expert from contact states (benchmarks/contact_recovery.py output)."""
    if not path.is_file():
        return [f"(`{path}` missing: run `python benchmarks/contact_recovery.py`)"]
    d = json.loads(path.read_text())
    a = d["args"]
    lim = a.get("max_bearing_deg", [180.0])
    lim_txt = "" if lim == [180.0] else " --max-bearing-deg " + " ".join(f"{v:g}" for v in lim)
    lines = [f"`python benchmarks/contact_recovery.py --scenes {a['scenes']} --starts {a['starts']}{lim_txt}` "
             f"(training scenes, seeds 0..{a['scenes'] - 1}): the privileged expert's label executed from *contact "
             f"states* (clearance within {100 * a['margin']:.0f} cm of the agent radius, heading at the obstacle "
             "± 30°) and, as the reference, from open floor (clearance ≥ 0.6 m, any heading); same robot, "
             "tracker and stuck rule as the benchmark. *Label behind* = the label's point 0.5 m along lies "
             "behind the robot; *turn > window* = turning in place at the robot's top yaw rate to face it takes "
             "longer than the 4.5 s stuck window, in which a robot turning in place does not move.", "",
             "| starts | n | escaped | stuck | arrived | label behind | stuck if label within 90° | "
             "stuck if label behind | turn > window | stuck if turn > window |", "|---|---|---|---|---|---|---|---|---|---|"]
    settings = d.get("settings") or [{"max_bearing_deg": 180.0, "summary": d["summary"]}]
    pct = lambda v: f"{100 * v:.0f} %"  # noqa: E731
    for st in settings:
        lim = st["max_bearing_deg"]
        tag = ("" if len(settings) == 1 else " (labels as planned)" if lim >= 180
               else f" (labels limited to {lim:g}°)")
        for kind in ("contact", "open"):
            x = st["summary"][kind]
            lines.append(f"| {kind}{tag} | {x['starts']} | {pct(x['escaped'])} | {pct(x['stuck'])} | "
                         f"{pct(x['arrived'])} | {pct(x['behind'])} | {pct(x['stuck_if_label_within_90deg'])} | "
                         f"{pct(x['stuck_if_label_behind'])} | {pct(x['share_turn_longer_than_stuck_window'])} | "
                         f"{pct(x['stuck_if_turn_longer_than_stuck_window'])} |")
    for name, per_kind in (d.get("paired") or {}).items():
        lim, ref = name.split("-")
        lines += ["", f"The expert's labels limited to {lim}° (`ExpertConfig.max_bearing_deg`, "
                  "`navol.nav.bearing_limit`: a label that starts further off the heading is rotated about the base "
                  f"to that bearing) against labels as planned, paired on the same starts (95 % CI over starts):",
                  ""]
        for kind, p in per_kind.items():
            for key in ("stuck", "escaped"):
                e = p[key]
                side = "lower" if e["mean"] < 0 else "higher"
                sure = "the CI excludes 0" if e["lo"] > 0 or e["hi"] < 0 else "the CI includes 0"
                lines.append(f"- {kind} starts, {key}: limited − planned = {100 * e['mean']:+.1f} "
                             f"[{100 * e['lo']:+.1f}, {100 * e['hi']:+.1f}] points: limited {side} ({sure})")
    turn = d.get("tracker_turn")
    if turn:
        lines += ["", "The tracker itself (`tracker_turn_response`): degrees a standing robot turns in the 30-step "
                  "stuck window toward a plan that starts at each bearing (0° = ahead):", "",
                  "| bearing | " + " | ".join(f"{r['bearing_deg']}°" for r in turn) + " |",
                  "|---|" + "---|" * len(turn),
                  "| turned | " + " | ".join(f"{r['turned_deg']:.0f}°" for r in turn) + " |", "",
                  "Beyond the largest bearing it turns to, the MPC's optimum is to stand still (its horizon is "
                  "shorter than the turn, and turning on the spot lowers no position error within it): a label "
                  "that points behind the robot is one the tracker cannot execute."]
    return lines


def _plan_bearing(path: Path, val_dir: Path) -> list[str]:
    """Why the policy stands still in free space (benchmarks/policy_plan_bearing.py output), and the
    validation comparison of its plans limited to the bearing the tracker executes."""
    if not path.is_file():
        return [f"(`{path}` missing: run `python benchmarks/policy_plan_bearing.py`)"]
    d = json.loads(path.read_text())
    a = d["args"]
    lines = [f"`python benchmarks/policy_plan_bearing.py --successes {a['successes']}` runs the policy again on the "
             "episodes its records end `stuck` without a single collision, and on solved ones as the reference, "
             "logging the bearing of every plan it makes (the direction of the point 0.5 m along it). Rows: what "
             f"the episode did in the records, and in this run (new diffusion draws); the plans of the last 30 "
             f"steps (the stuck window). *Behind* = more than {a['behind_deg']:g}° off the heading, which the "
             "tracker does not turn a standing robot toward (table above).", "",
             "| episodes | n | plans behind | episodes mostly behind | median abs. bearing | median plan length |",
             "|---|---|---|---|---|---|"]
    for name, g in d["groups"].items():
        if g.get("episodes"):
            lines.append(f"| {name} | {g['episodes']} | {100 * g['share_plans_behind']:.0f} % | "
                         f"{100 * g['episodes_mostly_behind']:.0f} % | {g['median_abs_bearing_deg']:.0f}° | "
                         f"{g['median_plan_length_m']:.1f} m |")
    plain, limited = val_dir / "v1.csv", val_dir / "v1-b100.csv"
    if plain.is_file() and limited.is_file():
        a_, b_ = read_records(plain), read_records(limited)
        lines += ["", "The policy's executed plans limited to 100° (`policy:CKPT@max_bearing_deg=100`, "
                  "`InferenceConfig.max_bearing_deg`: a plan that starts further off the heading is rotated about "
                  "the base to that bearing, as the expert's labels above), against its plans as sampled, on the "
                  f"{len(a_.records)} episodes of the validation set `benchmarks/navol-val-v1` (training-range "
                  "scenes no arm trains on; the benchmark is not used for this choice), paired:", "",
                  f"- SR: {_diff(b_, a_, 'success')} (v1-b100: limited; v1: as sampled)",
                  f"- collisions / episode: {_diff(b_, a_, 'collisions')}",
                  f"- SR as sampled {100 * np.mean([r.success for r in a_.records]):.1f} %, limited "
                  f"{100 * np.mean([r.success for r in b_.records]):.1f} % (`navol bench eval --benchmark "
                  "benchmarks/navol-val-v1 --agent policy:checkpoints/cpu-small-v1@num_samples=1,rank=false "
                  "--name v1 --agent policy:checkpoints/cpu-small-v1@num_samples=1,rank=false,max_bearing_deg=100 "
                  "--name v1-b100 --num-envs 64`; records in results/diagnostics/v1-bearing-val)"]
        for rs, label in ((a_, "as sampled"), (b_, "limited")):
            counts = count_failures(x.failure for x in rs.records)
            text = ", ".join(f"{m} {n}" for m, n in counts.items() if n)
            lines.append(f"- failures {label}: {sum(not x.success for x in rs.records)} ({text})")
        lines += ["", "Read with the table above: where the policy stands still in free space, it plans behind "
                  "itself; executing such plans (limited) turns those stops into turning back and forth, because "
                  "the next plan from the turned pose flips to the other side, and the success rate does not "
                  "move. The remedy has to be in what the policy learns (labels from such states that the "
                  "tracker executes: the `recovery` lever of `benchmarks/recipe_cpu_small_v2.py`), not in the "
                  "executed plan."]
    return lines


def _failure_pictures(sources, bench_root: Path, out_dir: Path) -> list[str]:
    """One top-down picture per failure cause and policy: the first such episode of each of ``sources``
    ((records, JSON with their trajectories) pairs, labelled), its recorded path drawn on the scene's
    walkable map."""
    from PIL import Image

    from navol.bench.benchmark import Benchmark
    from navol.nav.walkable import WalkableMap
    from navol.viz.topdown import TopdownLayers, topdown_image

    bench, maps, lines = Benchmark(bench_root), {}, []
    for pol, src in sources:
        if not src.is_file():
            lines.append(f"(no pictures of {pol.agent}: `{src}` with trajectories is missing)")
            continue
        by_key = {x.key: x for x in read_records(src).records}
        out_dir.mkdir(parents=True, exist_ok=True)
        row = []
        for mode in ("pressed", "oscillating", "turning", "stopped"):
            rec = next((x for x in pol.records if x.failure == mode and by_key.get(x.key) is not None
                        and by_key[x.key].trajectory), None)
            if rec is None:
                continue
            if rec.scene not in maps:
                m = bench.manifest
                maps[rec.scene] = WalkableMap.build(bench.scene(rec.scene), 0, m.agent_radius, m.agent_height)
            traj = np.asarray(by_key[rec.key].trajectory)
            title = (f"{pol.agent}: {mode} — {rec.scene} #{rec.episode_id}\nstopped after {rec.sim_time:.1f} s, "
                     f"{rec.final_distance:.1f} m from the goal, {rec.collisions} blocked steps")
            img = topdown_image(maps[rec.scene], TopdownLayers(executed=traj, start=traj[0],
                                                               goal=np.array([rec.goal_x, rec.goal_y]), title=title),
                                size_px=420)
            name = f"failure-{pol.agent}-{mode}.png"
            Image.fromarray(img).save(out_dir / name)
            row.append(f"![{pol.agent}: {mode}]({out_dir.name}/{name})")
        lines += [" ".join(row), ""] if row else []
    if any(x.startswith("![") for x in lines):
        lines.insert(0, "The first failure of each cause of each policy: its executed path (orange) from the start "
                        "(blue dot) to where it stopped; the goal is the gold star.\n")
    return lines


def _diag_section(root: Path) -> list[str]:
    path, labels = root / "diag.json", root / "diag_labels.json"
    if not path.exists() or not labels.exists():
        return ["(no diagnostics file)"]
    diag, names = json.loads(path.read_text()), json.loads(labels.read_text())
    keys = ["diag/ade_near", "diag/ade_all", "diag/heading_err_near", "diag/goal_sensitivity", "diag/critic_spearman"]
    lines = ["| checkpoint | " + " | ".join(k.split("/")[1] for k in keys) + " |", "|---" * (len(keys) + 1) + "|"]
    for label, ck in names.items():
        d = diag[ck]
        lines.append(f"| {label} | " + " | ".join(f"{d[k]:.3f}" if k in d else "–" for k in keys) + " |")
    return lines


def _done_seconds(root: Path, stage: str) -> float | None:
    """Wall seconds of a finished recipe stage (its ``DONE`` file), None if it has not finished."""
    f = root / stage / "DONE"
    return json.loads(f.read_text())["wall_seconds"] if f.exists() else None


def _val_rows(root: Path, arms: list[str]) -> list[dict]:
    """Closed-loop validation (training-pool episodes) logged in the online stages of the shipped path,
    at cumulative training minutes (prior, then each stage in turn)."""
    start = _done_seconds(root, "prior") / 60
    rows = []
    for arm in arms:
        path = root / arm / "metrics.jsonl"
        cfg = json.loads((root / arm / "run_config.json").read_text())["config"]
        body = "randomised robot and camera" if cfg["env"]["randomize"]["camera_height"] else "benchmark embodiment"
        series, n_val = f"{arm} (val: training-pool episodes, {body})", str(cfg["diag"]["val_envs"])
        if path.exists():
            elapsed = 0.0
            for line in path.read_text().splitlines():
                r = json.loads(line)
                elapsed = r.get("time/elapsed_s", elapsed)
                if "val/success" in r:
                    rows.append({"minutes": start + elapsed / 60, "stage": series,
                                 "checkpoint": f"iter-{int(r['step']):06d}", "episodes": n_val,
                                 "success": r["val/success"], "spl": r["val/spl"]})
        start += (_done_seconds(root, arm) or 0.0) / 60
    return rows


def _stage_minutes(root: Path, stages: list[str]) -> float | None:
    """Training wall minutes at the end of ``stages`` (run one after the other), None if one is missing."""
    seconds = [_done_seconds(root, st) for st in stages]
    return None if None in seconds else sum(seconds) / 60


def _bench_rows(root: Path, pol, arms: list[str]) -> list[dict]:
    """SR on all 800 benchmark episodes of the checkpoints along the shipped path (eval-stages/prior.csv,
    eval-previous/*.csv of the release before, the shipped policy) and of the other arm."""
    shipped, other = "benchmark, 800 episodes (shipped path)", "benchmark, 800 episodes (other arm)"
    found = [(shipped, root / "eval-stages" / "prior.csv", ["prior"]),
             (shipped, next(iter(sorted((root / "eval-previous").glob("*.csv"))), None), ["prior", arms[0]]),
             (shipped, None, ["prior", *arms])]
    found += [(other, p, ["prior", arms[0], p.stem]) for p in sorted((root / "eval-stages").glob("online-*.csv"))]
    rows = []
    for series, path, stages in found:
        r = pol if path is None else (read_records(path) if path.exists() else None)
        minutes = _stage_minutes(root, stages)
        if r is None or minutes is None:
            continue
        rows.append({"minutes": minutes, "stage": series, "checkpoint": f"{r.agent} (end of {stages[-1]})",
                     "episodes": str(len(r.records)), "success": np.mean([x.success for x in r.records]),
                     "spl": np.mean([x.spl for x in r.records])})
    return rows


def _curve(root: Path, out_png: Path, arms: list[str], pol) -> list[str]:
    rows = _bench_rows(root, pol, arms) + _val_rows(root, arms)
    if (root / "curve.csv").exists():
        rows += [dict(r, stage=f"{r['stage']} (benchmark subset)") for r in csv.DictReader((root / "curve.csv").open())]
    if not rows:
        return ["(no curve data)"]
    lines = ["| training minutes | series | checkpoint | episodes | SR | SPL |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {float(r['minutes']):.1f} | {r['stage']} | {r['checkpoint']} | {r['episodes']} | "
                     f"{100 * float(r['success']):.1f} % | {100 * float(r['spl']):.1f} % |")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for stage in dict.fromkeys(r["stage"] for r in rows):
        pts = sorted((float(r["minutes"]), 100 * float(r["success"])) for r in rows if r["stage"] == stage)
        ax.plot(*zip(*pts), marker="o", label=stage)
    ax.set_xlabel("training wall time [min] (one core; prior, then online)")
    ax.set_ylabel("SR [%]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=1)
    fig.tight_layout()
    fig.savefig(out_png, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return lines + ["", f"![SR vs training minutes]({out_png.name})"]


def _cost(root: Path, arms: list[str]) -> list[str]:
    lines, total, shipped = ["| stage | wall time | command |", "|---|---|---|"], 0.0, 0.0
    path = ["heldout", "data", "prior", *arms]
    stages = path + sorted(p.parent.name for p in root.glob("*/DONE") if p.parent.name not in path)
    for st in stages:
        f = root / st / "DONE"
        if f.exists():
            d = json.loads(f.read_text())
            total += d["wall_seconds"]
            shipped += d["wall_seconds"] if st in path else 0.0
            lines.append(f"| {st} | {d['wall_seconds'] / 60:.1f} min | `{'; '.join(d['commands'])}` |")
    lines += ["", f"The shipped checkpoint's path ({', '.join(path)}): {shipped / 60:.1f} min wall, "
              f"{shipped / 3600:.2f} CPU-core-hours (each stage on one core; a comparison arm ran beside it "
              f"on the other core). All stages listed: {total / 3600:.2f} CPU-core-hours."]
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--results", default="results/cpu-small-v1")
    ap.add_argument("--policy", default="cpu-small-v1", help="agent name of the shipped policy in eval/")
    ap.add_argument("--arm", default="online-replay,online-replay-2-fixed", help="the shipped online stages in training order, "
                    "comma-separated (results/<stage>/), e.g. online-replay,online-replay-2")
    ap.add_argument("--out", default="docs/policy_results.md")
    ap.add_argument("--contact-recovery", default="results/diagnostics/contact_recovery.json",
                    help="benchmarks/contact_recovery.py output")
    ap.add_argument("--plan-bearing", default="results/diagnostics/v1_plan_bearing.json",
                    help="benchmarks/policy_plan_bearing.py output")
    ap.add_argument("--bearing-val", default="results/diagnostics/v1-bearing-val",
                    help="records of the policy with and without its plans limited, on the validation set")
    ap.add_argument("--benchmark", default="benchmarks/navol-procedural-v1", help="benchmark of the records "
                    "(its scenes are drawn under the failure pictures)")
    ap.add_argument("--labelled", default="results/cpu-small-v2/benchmark/v1/eval,results/cpu-small-v2/benchmark/v2/eval,"
                    "results/cpu-small-v2/benchmark/v2-recovery-4x/eval,results/cpu-small-v2/benchmark/v2-recovery-8x/eval",
                    help="evaluations with failure labels (comma-separated dirs of records): they replace unlabelled "
                    "records of the same agent in the failure table, and their policies get failure pictures")
    ap.add_argument("--shipped", default="checkpoints/cpu-small-v2", help="the shipped v2 checkpoint (its "
                    "training.json names the lever whose benchmark row it is)")
    args = ap.parse_args(argv)
    root, out, arms = Path(args.results), Path(args.out), args.arm.split(",")
    res = {r.agent: r for r in (read_records(p) for p in sorted((root / "eval").glob("*.csv")))}
    pol = res[args.policy]
    order = [pol] + [r for k, r in res.items() if k != args.policy]
    labelled, notes = _labelled(order, root, [Path(d) for d in args.labelled.split(",") if d])
    text = [markdown_report(order, [_summ(r) for r in order], "navol-procedural-v1", 0).replace(
        "# Benchmark", "# `checkpoints/cpu-small-v1` (shipped before cpu-small-v2) on benchmark", 1)]
    text += ["", "_Generated by `python benchmarks/policy_results.py`; do not edit by hand._", "",
             "## Paired differences (same 800 episodes)", "",
             "Each line reads \"A − B\": for SR and SPL positive means A is better; for collisions per "
             "episode positive means A collides more. Paired bootstrap, stratified by scene.", ""]
    for other in order[1:]:
        for f, label in (("success", "SR"), ("spl", "SPL"), ("collisions", "collisions / episode")):
            text.append(f"- {label}: {_diff(pol, other, f)}")
    text += ["", "## Against the prior, the earlier release and the other arm (same 800 episodes, paired)", "",
             "Read as above: A − B; for collisions per episode positive means A collides more.", "",
             *_previous(root, pol),
             "", "## By difficulty (shortest-path corners: easy / medium / hard)", "", *_difficulty_table(order),
             "", "## Variants on a subset (same episodes, paired)", "", *_subset(root, pol),
             "", "## Ablations on a subset (same episodes, paired)", "", *_ablation(root),
             "", "## Model selection: closed-loop validation on training scenes", "", *_validation(root),
             "", "## Held-out diagnostics (training seeds, DART states; `benchmarks/diagnose_policy.py`)", "",
             "ade = mean xy error [m] of one sample vs the expert label (near: first 1 m of arc, the part the "
             "tracker executes); heading_err_near [rad]; goal_sensitivity = change of the first-metre heading "
             "[rad] when only the goal is mirrored (0 = ignores the goal); critic_spearman = per-state rank "
             "correlation of critic value and true safety of the label and 4 perturbed candidates.", "",
             *_diag_section(root), "", "## Failures by cause (same 800 episodes)", "",
             *_failures([r for r, _ in labelled], notes, Path(args.shipped)),
             "", *_failure_pictures([(r, src) for r, src in labelled if r.agent.startswith("cpu-small")
                                     and not _unlabelled(r)], Path(args.benchmark), out.parent / "img"), "",
             "### Where the colliding steps are", "", *_collisions([r for r, _ in labelled]), "",
             "### Can the expert itself get away from a wall?", "",
             *_contact_recovery(Path(args.contact_recovery)),
             "", "### Why does it stand still in free space?", "",
             *_plan_bearing(Path(args.plan_bearing), Path(args.bearing_val)),
             "", "## SR vs training time", "", *_curve(root, out.with_name(out.stem + "_curve.png"), arms, pol),
             "", "## Training cost and commands", "", *_cost(root, arms), ""]
    out.write_text("\n".join(text))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
