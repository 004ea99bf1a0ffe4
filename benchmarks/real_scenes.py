"""Write docs/real_scenes.md (and its pictures) from the committed records of navol-real-v1 — no typed numbers.

    python benchmarks/real_scenes.py                  # docs/real_scenes.md + docs/real_scenes/<scene>.png
    python benchmarks/real_scenes.py --no-pictures    # the text only (what tests/test_real_scenes_doc.py checks)

Reads:

* ``--benchmark`` (benchmarks/navol-real-v1): the manifest (agent, camera, cap, episodes),
  ``sources.json`` (where each scene came from) and the hash-checked scene files;
* ``--results`` (results/real-v1): ``navol bench eval`` records ``<agent>.csv`` of the four agents on
  every episode of the benchmark, and ``<agent>.json`` (with trajectories) of the oracle and
  cpu-small-v1 for the pictures;
* ``--procedural`` (results/cpu-small-v1/eval): the same four agents' records on all 800 episodes of
  benchmarks/navol-procedural-v1.

SR and SPL are the mean over scenes of per-scene means (the paper's mSR / mSPL) with 95 %
percentile-bootstrap CIs stratified by scene (``navol.bench.metrics.aggregate``, 2000
resamples, seed 0). Paired differences on the same episodes use
``navol.bench.metrics.paired_difference``. The procedural-to-real gap compares different episodes,
so it is an *unpaired* bootstrap: both record sets are resampled independently (each stratified
by scene) and the CI is that of the difference of their mSR.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from navol.bench import metrics
from navol.bench.records import TERMINATIONS, ResultSet, read_records

ROOT = Path(__file__).resolve().parents[1]
AGENTS = ("oracle", "straight-to-goal", "reactive-depth", "cpu-small-v1")
POLICY, ORACLE = "cpu-small-v1", "oracle"
#: paired comparisons written as "A − B"
PAIRS = ((POLICY, "reactive-depth"), (POLICY, "straight-to-goal"), (ORACLE, POLICY),
         ("reactive-depth", "straight-to-goal"))
ORACLE_BAR = 0.95  # the bar: the oracle reaches >= 95 % SR
RESAMPLES, SEED = 2000, 0
PICTURE_DIR = "real_scenes"  # beside the doc
TURNS_FILE = "oracle_start_turns.json"  # written by --diagnose into --results


def _shown(p: Path) -> str:
    """A path as the doc shows it: relative to the repository when inside it."""
    try:
        return str(Path(p).resolve().relative_to(ROOT))
    except ValueError:
        return str(p)


def _pct(e: metrics.Estimate) -> str:
    return f"{100 * e.mean:.1f} [{100 * e.lo:.1f}, {100 * e.hi:.1f}]"


def _signed(e: metrics.Estimate) -> str:
    return f"{100 * e.mean:+.1f} [{100 * e.lo:+.1f}, {100 * e.hi:+.1f}]"


def _words(a: str, b: str, e: metrics.Estimate, metric: str) -> str:
    """The sign of ``a − b`` in words."""
    if e.lo > 0:
        return f"{a}'s {metric} is higher than {b}'s (the CI is above 0)"
    if e.hi < 0:
        return f"{a}'s {metric} is lower than {b}'s (the CI is below 0)"
    return f"no {metric} difference between {a} and {b} shown (the CI holds 0)"


def load_results(results: Path, agents=AGENTS) -> dict[str, ResultSet]:
    """agent -> its records from ``results/<agent>.csv`` (a missing file is an error naming it)."""
    out = {}
    for a in agents:
        p = results / f"{a}.csv"
        if not p.is_file():
            raise SystemExit(f"{p}: no records of agent {a!r}; run navol bench eval first (see the doc's commands)")
        out[a] = read_records(p)
    return out


def _values(r: ResultSet, field: str) -> np.ndarray:
    return np.array([float(getattr(x, field)) for x in r.records])


def _summary(r: ResultSet) -> dict:
    return metrics.aggregate(r.scenes, {"success": _values(r, "success"), "spl": _values(r, "spl")},
                             RESAMPLES, seed=SEED, source=r.source)


def _paired(a: ResultSet, b: ResultSet, field: str) -> metrics.Estimate:
    """A − B on the same episodes (paired_difference returns its second set minus its first)."""
    return metrics.paired_difference(b.keys, _values(b, field), a.keys, _values(a, field), RESAMPLES, seed=SEED)


def _stratified_reps(values: np.ndarray, scenes: list[str], rng: np.random.Generator) -> np.ndarray:
    """(R,) bootstrap replicates of the mean of per-scene means, episodes resampled within scenes."""
    labels = np.asarray(scenes)
    names = sorted(set(scenes))
    reps = np.zeros(RESAMPLES)
    for s in names:
        v = values[labels == s]
        reps += v[rng.integers(0, v.size, size=(RESAMPLES, v.size))].mean(axis=1)
    return reps / len(names)


def unpaired_difference(a: ResultSet, b: ResultSet, field: str = "success") -> metrics.Estimate:
    """mean(A) − mean(B) over different episodes (each the mean of per-scene means), with the
    percentile CI of the difference of independent scene-stratified bootstrap replicates."""
    va, vb = _values(a, field), _values(b, field)
    mean_of = lambda v, sc: float(np.mean([v[np.asarray(sc) == s].mean() for s in sorted(set(sc))]))  # noqa: E731
    rng = np.random.default_rng(SEED)
    d = _stratified_reps(va, a.scenes, rng) - _stratified_reps(vb, b.scenes, rng)
    lo, hi = np.quantile(d, [0.025, 0.975])
    return metrics.Estimate(mean_of(va, a.scenes) - mean_of(vb, b.scenes), float(lo), float(hi),
                            len(va) + len(vb))


def _scene_lines(bench, sources: dict) -> list[str]:
    m = bench.manifest
    lines = ["| scene | source world (repository @ commit) | triangles | episodes easy / medium / hard | "
             "geodesic L median [m] | L max [m] |", "|---|---|---|---|---|---|"]
    for name in bench.scene_names:
        infos = m.episodes_of(name)
        src = sources[name]
        kp = [sum(i.difficulty == d for i in infos) for d in ("easy", "medium", "hard")]
        L = np.array([i.geodesic_length for i in infos])
        lines.append(f"| {name} | `{src['world']}` ({src['repository'].rsplit('/', 1)[-1]} @ {src['commit'][:7]}) "
                     f"| {bench.scene(name).num_triangles:,} | {len(infos)}: {' / '.join(map(str, kp))} "
                     f"| {np.median(L):.1f} | {L.max():.1f} |")
    lines.append("")
    for name in bench.scene_names:
        src = sources[name]
        notes = list(src.get("notes", []))
        if "skipped_models" in src:
            notes.append(f"{len(src['skipped_models']['models'])} models skipped: {src['skipped_models']['why']}")
        if src.get("absent_files"):
            notes.append(f"{len(src['absent_files'])} files absent from the imported snapshot (see sources.json)")
        lines += [f"- {name}: " + "; ".join(notes) + "."] if notes else []
    return lines


def _results_lines(res: dict[str, ResultSet], names: list[str]) -> list[str]:
    head = "| agent | episodes | mSR [95% CI] | mSPL [95% CI] | " + " | ".join(f"SR {s}" for s in names) + \
        " | collisions / episode |"
    lines = [head, "|---" * (5 + len(names)) + "|"]
    for a, r in res.items():
        s = _summary(r)
        per = " | ".join(f"{100 * s[n]['success'].mean:.1f}" for n in names)
        lines.append(f"| {a} | {len(r.records)} | {_pct(s[metrics.OVERALL]['success'])} | "
                     f"{_pct(s[metrics.OVERALL]['spl'])} | {per} | {_values(r, 'collisions').mean():.2f} |")
    lines += ["", "| agent | " + " | ".join(TERMINATIONS) + " |", "|---" * (1 + len(TERMINATIONS)) + "|"]
    for a, r in res.items():
        lines.append(f"| {a} | " + " | ".join(str(sum(x.termination == t for x in r.records)) for t in TERMINATIONS)
                     + " |")
    return lines


def _paired_lines(res: dict[str, ResultSet]) -> list[str]:
    lines = []
    for a, b in PAIRS:
        sr, spl = _paired(res[a], res[b], "success"), _paired(res[a], res[b], "spl")
        lines.append(f"- SR: {a} − {b} = {_signed(sr)} SR points: {_words(a, b, sr, 'SR')}; "
                     f"SPL: {a} − {b} = {_signed(spl)} SPL points")
    return lines


def _gap_lines(res: dict[str, ResultSet], proc: dict[str, ResultSet]) -> list[str]:
    lines = ["| agent | procedural mSR [95% CI] (episodes) | real mSR [95% CI] (episodes) | "
             "real − procedural, unpaired [95% CI] |", "|---|---|---|---|"]
    for a in res:
        p, r = _summary(proc[a])[metrics.OVERALL]["success"], _summary(res[a])[metrics.OVERALL]["success"]
        d = unpaired_difference(res[a], proc[a])
        lines.append(f"| {a} | {_pct(p)} ({len(proc[a].records)}) | {_pct(r)} ({len(res[a].records)}) | "
                     f"{_signed(d)} SR points |")
    lines.append("")
    for a in res:
        d = unpaired_difference(res[a], proc[a])
        verb = "gains" if d.lo > 0 else "loses" if d.hi < 0 else "neither gains nor loses (the CI holds 0)"
        lines.append(f"- {a} {verb}" + (f" {abs(100 * d.mean):.1f} SR points from procedural to real"
                                         if d.lo > 0 or d.hi < 0 else "") + f": real − procedural = {_signed(d)}.")
    ref = "reactive-depth"
    lines += ["", f"The gap mixes transfer with difficulty: the blind straight-to-goal baseline's SR changes too. "
              f"Against {ref} on the same episodes of each benchmark (paired, as above): "
              f"procedural {POLICY} − {ref} = {_signed(_paired(proc[POLICY], proc[ref], 'success'))} SR points, "
              f"real {POLICY} − {ref} = {_signed(_paired(res[POLICY], res[ref], 'success'))} SR points."]
    return lines


def _oracle_lines(res: dict[str, ResultSet]) -> list[str]:
    r = res[ORACLE]
    sr = _summary(r)[metrics.OVERALL]["success"]
    met = "met" if sr.mean >= ORACLE_BAR else "NOT met"
    lines = [f"Bar: the oracle reaches ≥ {100 * ORACLE_BAR:.0f} % SR. The oracle's mSR is {_pct(sr)} %: **{met}**."]
    fails = [x for x in r.records if not x.success]
    if fails:
        lines += ["", "The oracle's failed episodes:", "", "| scene | episode | difficulty | L [m] | termination | "
                  "failure | final distance [m] | collisions |", "|---|---|---|---|---|---|---|---|"]
        lines += [f"| {x.scene} | {x.episode_id} | {x.difficulty} | {x.geodesic_length:.1f} | {x.termination} | "
                  f"{x.failure or '–'} | {x.final_distance:.2f} | {x.collisions} |" for x in fails]
    return lines


def diagnose_turns(bench) -> dict:
    """Per episode, the angle [deg] between the start yaw and the heading of the expert's own path at the
    start (towards its waypoint ~0.5 m ahead, as NavEnv orients random starts): what the oracle must turn
    in place first. The benchmark's yaws follow the sampler's pure geodesic path, which for the expert's
    clearance cost may leave the other way round an obstacle."""
    from navol.nav.expert import Expert, ExpertConfig
    from navol.nav.walkable import WalkableMap

    m, expert, out = bench.manifest, Expert(ExpertConfig()), {}
    for s in bench.scene_names:
        wmap = WalkableMap.build(bench.scene(s), 0, m.agent_radius, m.agent_height)
        e = bench.episodes[s]
        starts = np.stack([e.start[:, 0], e.start[:, 1], e.yaw], 1)
        lab = expert.query(starts, e.goal[:, :2], [expert.field(wmap, g) for g in e.goal[:, :2]], wmap)
        turn = np.degrees(np.arctan2(lab.waypoints[:, 1, 1], lab.waypoints[:, 1, 0]))
        out[s] = {str(i): round(float(t), 1) if ok else None for i, (t, ok) in enumerate(zip(turn, lab.valid))}
    return out


def _turn_lines(res: dict[str, ResultSet], turns: dict | None, path: Path) -> list[str]:
    """The oracle's failures against the turn each episode's start needs (``turns`` from --diagnose)."""
    if turns is None:
        return [f"(no `{_shown(path)}`: run `python benchmarks/real_scenes.py --diagnose` for the start turns)"]
    from navol.sim.robot import RobotConfig
    from navol.sim.termination import TerminationConfig

    rob, term = RobotConfig(), TerminationConfig()
    window = term.stuck_steps * rob.control_dt
    limit = np.degrees(rob.w_max * window)
    angle = {(s, int(i)): abs(t) for s, d in turns.items() for i, t in d.items() if t is not None}
    failed = sorted(x.key for x in res[ORACLE].records if not x.success)
    ok = [angle[x.key] for x in res[ORACLE].records if x.success and x.key in angle]
    lines = [f"Why (`{_shown(path)}`, from `--diagnose`): the start yaw of a benchmark episode follows the "
             "sampler's pure geodesic path (± the yaw offset), while the oracle follows the expert's clearance-cost "
             "path, which may leave the other way round an obstacle, so the oracle first turns in place. The base "
             f"turns at most {rob.w_max} rad/s: a turn of {limit:.0f}° takes the whole stuck window "
             f"({term.stuck_steps} steps × {rob.control_dt} s = {window:.1f} s without moving "
             f"{term.stuck_distance} m), "
             "more with its acceleration, and the episode ends as stuck."]
    if not failed:
        return []
    if all(k in angle for k in failed):
        fa = [angle[k] for k in failed]
        lines[0] += (f" The oracle's {len(failed)} failures start {min(fa):.0f}–{max(fa):.0f}° away from the "
                     f"expert's heading; of the {len(ok)} episodes it succeeded on, the largest start turn is "
                     f"{max(ok):.0f}°, and {sum(t >= min(fa) for t in ok)} turn {min(fa):.0f}° or more: "
                     + ("the start turn separates its failures from its successes." if min(fa) > max(ok) else
                        "the start turn does not explain every failure."))
    lines[0] += (" Every pair has a valid expert plan from its start (checked at build time). NavEnv orients its "
                 "random training starts by the expert's own path for this reason; the benchmark build does not "
                 "(nor did navol-procedural-v1's).")
    return lines + [""] + [f"- {s} #{i}: start turn {turns[s][str(i)]:+.1f}°" for s, i in failed]


def _drawn(res: dict[str, ResultSet], scene: str) -> list:
    """The episodes drawn for ``scene``: the first (lowest id) of each difficulty."""
    recs = sorted((x for x in res[POLICY].records if x.scene == scene), key=lambda x: x.episode_id)
    out = []
    for d in ("easy", "medium", "hard"):
        out += [x for x in recs if x.difficulty == d][:1]
    return out


def _outcome(x) -> str:
    return "success" if x.success else f"{x.termination}" + (f" ({x.failure})" if x.failure else "")


def _picture_lines(res: dict[str, ResultSet], names: list[str]) -> list[str]:
    oracle = {x.key: x for x in res[ORACLE].records}
    lines = []
    for s in names:
        eps = _drawn(res, s)
        lines += [f"![{s}]({PICTURE_DIR}/{s}.png)", "",
                  f"{s}: episodes " + "; ".join(f"#{x.episode_id} ({x.difficulty}, L {x.geodesic_length:.1f} m): "
                                                f"{POLICY} {_outcome(x)}, oracle {_outcome(oracle[x.key])}"
                                                for x in eps) + ".", ""]
    return lines


def draw_pictures(bench, res: dict[str, ResultSet], results: Path, out_dir: Path) -> None:
    """One PNG per scene: a panel per drawn episode, cpu-small-v1's recorded path (orange) and the
    oracle's (dashed blue) over the benchmark agent's walkable map."""
    from PIL import Image

    from navol.nav.walkable import WalkableMap
    from navol.viz.topdown import TopdownLayers, topdown_image

    paths = {}
    for a in (POLICY, ORACLE):
        src = results / f"{a}.json"
        if not src.is_file():
            raise SystemExit(f"{src}: no trajectories of {a} for the pictures (evaluate with --keep-trajectories "
                             "true), or run with --no-pictures")
        paths[a] = {x.key: x.trajectory for x in read_records(src).records}
    out_dir.mkdir(parents=True, exist_ok=True)
    m = bench.manifest
    for s in bench.scene_names:
        wmap = WalkableMap.build(bench.scene(s), 0, m.agent_radius, m.agent_height)
        panels = []
        for x in _drawn(res, s):
            pol, ora = (np.asarray(paths[a][x.key] or [(x.start_x, x.start_y)]) for a in (POLICY, ORACLE))
            title = (f"{s} #{x.episode_id} ({x.difficulty}, L {x.geodesic_length:.1f} m)\norange {POLICY}: "
                     f"{_outcome(x)}; dashed oracle")
            layers = TopdownLayers(expert_path=ora, executed=pol, start=np.array([x.start_x, x.start_y]),
                                   goal=np.array([x.goal_x, x.goal_y]), title=title)
            panels.append(topdown_image(wmap, layers, size_px=420))
        Image.fromarray(np.concatenate(panels, axis=1)).save(out_dir / f"{s}.png", optimize=True)


def _meta(path: Path) -> dict:
    """The ``meta`` of a JSON records file (the CSV does not hold it); {} without the file."""
    return json.loads(path.read_text()).get("meta", {}) if path.is_file() else {}


def render(bench, sources: dict, res: dict[str, ResultSet], proc: dict[str, ResultSet], args) -> str:
    """The whole doc as text."""
    turns_path = args.results / TURNS_FILE
    turns = json.loads(turns_path.read_text()) if turns_path.is_file() else None
    m = bench.manifest
    cam = m.camera
    names = bench.scene_names
    meta = _meta(args.results / f"{POLICY}.json")
    ev = meta.get("eval", {})
    base = (f"OMP_NUM_THREADS=1 navol bench eval --benchmark {_shown(args.benchmark)} --workers 1 --render-threads 1 "
            f"--num-envs {ev.get('num_envs', '?')} --out {_shown(args.results)}")
    cmd = (f"`{base} --agent oracle`, `{base} --agent policy:checkpoints/{POLICY} --name {POLICY}` and "
           f"`{base} --agent straight --agent reactive`")
    lines = ["# Real scenes: navol-real-v1", "",
             f"<!-- written by `python benchmarks/real_scenes.py` from {_shown(args.results)}, "
             f"{_shown(args.procedural)} and {_shown(args.benchmark)}; do not edit -->", "",
             f"`{_shown(args.benchmark)}`: {len(names)} real interiors (the AWS RoboMaker Gazebo worlds, MIT-0, "
             f"imported with `navol scenes import`; sources and license in its README) × their fixed start–goal "
             f"pairs, {len(bench)} episodes. Agent radius {m.agent_radius} m, height {m.agent_height} m; camera "
             f"{cam['width']} × {cam['height']} px, HFOV {cam['hfov_deg']}°, {cam['mount_height']} m above the "
             "floor, "
             f"pitch {cam['pitch_deg']}°; success: stopped (< {m.stop_speed} m/s) within {m.success_radius} m; "
             f"time limit {m.max_episode_seconds:.0f} s — all as benchmarks/navol-procedural-v1, the benchmark "
             f"{POLICY} was measured on.", ""]
    lines += _scene_lines(bench, sources)
    lines += ["", "## Results", "",
              f"Records: `{_shown(args.results)}/<agent>.csv` (and `.json` with the paths of {ORACLE} and {POLICY}), "
              f"from {cmd}. {POLICY} runs with its "
              f"checkpoint's inference settings ({json.dumps(meta.get('agent_settings', {}))}). "
              "mSR / mSPL: mean over scenes of per-scene means, in %, 95 % bootstrap CI stratified by scene.", ""]
    lines += _results_lines(res, names)
    lines += ["", "### The oracle", ""] + _oracle_lines(res) + [""] + _turn_lines(res, turns, turns_path)
    lines += ["", "### Paired differences (same episodes)", "",
              "`navol.bench.metrics.paired_difference`: per-episode differences matched by (scene, episode), "
              f"mean of per-scene means, paired bootstrap stratified by scene ({RESAMPLES} resamples, seed {SEED}).",
              ""] + _paired_lines(res)
    lines += ["", "## Procedural to real", "",
              f"The same agents on all episodes of benchmarks/navol-procedural-v1 (`{_shown(args.procedural)}/"
              "<agent>.csv`) against navol-real-v1. The episodes differ, so the difference is **unpaired**: each "
              "record set is resampled on its own (stratified by scene) and the CI is that of the difference of "
              "the two mSR.", ""] + _gap_lines(res, proc)
    lines += ["", "## Pictures", "",
              f"Top-down walkable maps for the benchmark agent (white: free for its centre, grey: walkable but too "
              f"close to an obstacle, dark: obstacle). Per scene the first episode of each difficulty: {POLICY}'s "
              "recorded path in orange, the oracle's recorded path dashed blue (its legend says \"expert path\": the "
              "oracle is the privileged expert, MPC-tracked), start (blue dot), goal (star).", ""]
    lines += _picture_lines(res, names)
    return "\n".join(lines).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--benchmark", type=Path, default=ROOT / "benchmarks" / "navol-real-v1")
    ap.add_argument("--results", type=Path, default=ROOT / "results" / "real-v1")
    ap.add_argument("--procedural", type=Path, default=ROOT / "results" / "cpu-small-v1" / "eval")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "real_scenes.md")
    ap.add_argument("--no-pictures", action="store_true", help="write the text only (the pictures are kept)")
    ap.add_argument("--diagnose", action="store_true",
                    help=f"first compute the start turn of every episode into RESULTS/{TURNS_FILE} (slow)")
    args = ap.parse_args(argv)
    from navol.bench.benchmark import Benchmark

    bench = Benchmark(args.benchmark, scene_source="file")
    sources = json.loads((args.benchmark / "sources.json").read_text())["scenes"]
    res, proc = load_results(args.results), load_results(args.procedural)
    if args.diagnose:
        (args.results / TURNS_FILE).write_text(json.dumps(diagnose_turns(bench), indent=1) + "\n")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(render(bench, sources, res, proc, args))
    if not args.no_pictures:
        draw_pictures(bench, res, args.results, args.out.parent / PICTURE_DIR)
    print(f"wrote {args.out}" + ("" if args.no_pictures else f" and {args.out.parent / PICTURE_DIR}/*.png"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
