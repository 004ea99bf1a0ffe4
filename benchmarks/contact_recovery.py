"""Can the robot get away from a wall by following the expert's label? (diagnosis for cpu-small-v2)

    python benchmarks/contact_recovery.py --scenes 6 --starts 32 --max-bearing-deg 180 100 \
        --out results/diagnostics/contact_recovery.json

Most of cpu-small-v1's failures end pressed against an obstacle (`navol.bench.failures`). A
policy can only learn to get away from a wall if the labels it imitates, given from such
states, are ones the tracker can execute. This script starts the robot in *contact states* of
training scenes (procedural seeds below the benchmark's reserved range): a free cell whose
clearance is within ``--margin`` of the agent radius, heading at the nearest obstacle (± 30°),
with a goal at least 3 m away on the same island. From each it runs the privileged expert's label
as the action (the oracle), with the benchmark's robot, tracker and stuck rule, and reports:

* ``escaped``: share of starts that end more than 0.5 m from the start without being stuck;
* ``stuck`` / ``arrived`` shares and the blocked moves of the first 30 steps;
* ``behind``: share of first labels whose point 0.5 m along the path lies behind the robot
  (|bearing| > 90°): those need the tracker to turn in place first; the stuck share split by
  that, and by whether turning in place to face the label (at the robot's ``w_max``) would take
  longer than the stuck window (a robot that turns in place does not move, so the rule would end
  the episode before the turn is done; the tracker probe below shows it does not even start);
* the same for starts in open floor (clearance ≥ 0.6 m) as the reference;
* ``tracker_turn``: how far the MPC tracker turns a standing robot in the stuck window toward a
  plan at each bearing (:func:`tracker_turn_response`);
* with several ``--max-bearing-deg`` (the expert's label limit, :mod:`navol.nav.bearing_limit`),
  every limit on the same starts, and the paired differences (escaped, stuck) of each against
  the first, with 95 % bootstrap CIs over starts.

Everything runs without rendering (the expert does not look at images). Paired by construction:
contact and open starts share scenes and goals.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from navol.nav.bearing_limit import label_bearing
from navol.nav.expert import ExpertConfig
from navol.nav.walkable import WalkableMap
from navol.scenes.procedural import ProceduralConfig, generate_scene
from navol.sim.env import FixedEpisode, NavEnv, NavEnvConfig
from navol.sim.randomization import RandomizationConfig
from navol.sim.robot import RobotConfig
from navol.sim.termination import TerminationConfig

STYLES = ("home", "office", "cluttered")


def _starts(wmap, rng, n: int, lo: float, hi: float, facing_wall: bool) -> np.ndarray | None:
    cells = np.argwhere(wmap.free & (wmap.clearance >= lo) & (wmap.clearance <= hi))
    if len(cells) < n:
        return None
    pick = cells[rng.choice(len(cells), n, replace=False)]
    xy = _cells_to_xy(wmap, pick)
    yaw = wmap.obstacle_direction(xy) if facing_wall else rng.uniform(-np.pi, np.pi, n)
    yaw = yaw + np.deg2rad(rng.uniform(-30, 30, n))
    return np.column_stack([xy, yaw])


def _cells_to_xy(wmap, rc: np.ndarray) -> np.ndarray:
    """(M, 2) (row, col) cells -> (M, 2) world xy of their centres [m]."""
    return wmap.grid_to_world(rc[:, ::-1])


def _goals(wmap, rng, starts: np.ndarray, min_dist: float = 3.0) -> np.ndarray:
    free = np.argwhere(wmap.free)
    xy_free = _cells_to_xy(wmap, free)
    isl_free = wmap.island_at(xy_free)
    out = []
    for s in starts:
        isl = wmap.island_at(s[None, :2])[0]
        ok = (isl_free == isl) & (np.hypot(*(xy_free - s[:2]).T) >= min_dist) & (wmap.clearance_at(xy_free) > 0.5)
        idx = np.flatnonzero(ok)
        out.append(xy_free[rng.choice(idx)] if len(idx) else [np.nan, np.nan])
    return np.asarray(out)


def _run(scene, episodes, steps: int, max_bearing_deg: float = 180.0) -> dict:
    rand = RandomizationConfig(start_goal=False, yaw_offset=False, camera_height=False, camera_pitch=False,
                               agent_size=False, lighting=False, palette=False)
    cfg = NavEnvConfig(num_envs=len(episodes), randomize=rand, render=False, expert_labels=True,
                       expert=ExpertConfig(max_bearing_deg=max_bearing_deg))
    env = NavEnv(scene, cfg, episodes=episodes)
    env.reset(0)
    info = env.last_info
    # the label's bearing 0.5 m along (goals are >= 3 m away, so every label is longer than that)
    bearing = np.degrees(np.abs(label_bearing(np.asarray(info["expert"]["waypoints"]))))
    behind = bearing > 90.0
    start = np.asarray(info["pose"])[:, :2].copy()
    done = np.zeros(len(episodes), bool)
    reason = np.full(len(episodes), "", dtype="<U8")
    blocked = np.zeros(len(episodes))
    far = np.zeros(len(episodes), bool)
    last = np.asarray(info["expert"]["waypoints"], np.float32)
    for t in range(steps):
        valid = np.asarray(info["expert"]["valid"], bool)
        last[valid] = np.asarray(info["expert"]["waypoints"], np.float32)[valid]
        _obs, _r, term, trunc, info = env.step(last.copy())
        ended = (term | trunc) & ~done
        pose = np.where(ended[:, None], info["episode"]["final_pose"][:, :2], info["pose"][:, :2])
        far |= ~done & (np.hypot(*(pose - start).T) > 0.5)
        if t < 30:
            blocked += np.asarray(info["collided"], float) * ~done
        reason[ended] = np.asarray(info["episode"]["reason"])[ended]
        done |= term | trunc
        if done.all():
            break
    reason[~done] = "running"
    return {"escaped": far & (reason != "stuck"), "stuck": reason == "stuck", "arrived": reason == "arrive",
            "blocked30": blocked, "behind": behind, "bearing_deg": bearing}


def tracker_turn_response(bearings_deg=range(0, 181, 15), steps: int = 30) -> list[dict]:
    """How far the benchmark's MPC tracker turns a robot standing still, in ``steps`` control steps,
    toward a straight 2.4 m plan that starts at each bearing [deg] (0 = straight ahead). The robot
    turns on the spot in this probe (positions are held; the plan is re-expressed in the turned base
    frame each step), which is what a diff-drive base facing a wall can do."""
    from navol.sim.controller import turn_in_place

    dt = RobotConfig().control_dt
    out = []
    for b in bearings_deg:
        a = np.deg2rad(b)
        s = np.linspace(0.1, 2.4, 24)
        plan = np.stack([s * np.cos(a), s * np.sin(a), np.full(24, a)], -1)
        yaw, mean_v = turn_in_place(plan, steps, dt)
        out.append({"bearing_deg": int(b), "turned_deg": float(np.degrees(yaw)), "mean_v": mean_v})
    return out


def _summary(rs: list[dict]) -> dict:
    """Shares over the starts of one kind; the splits use the *planned* label's bearing."""
    cat = {k: np.concatenate([r[k] for r in rs]) for k in rs[0]}
    out = {"starts": int(len(cat["escaped"])), **{k: float(np.mean(cat[k])) for k in ("escaped", "stuck", "arrived")},
           "behind": float(np.mean(cat["planned_behind"])), "blocked_first_30_steps": float(np.mean(cat["blocked30"]))}
    turn_s = np.deg2rad(cat["planned_bearing_deg"]) / RobotConfig().w_max  # time to face the label in place [s]
    window = TerminationConfig().stuck_steps * RobotConfig().control_dt
    for name, sel in (("label_within_90deg", cat["planned_bearing_deg"] <= 90),
                      ("label_behind", cat["planned_bearing_deg"] > 90),
                      ("turn_longer_than_stuck_window", turn_s > window)):
        out[f"stuck_if_{name}"] = float(np.mean(cat["stuck"][sel])) if sel.any() else float("nan")
        out[f"share_{name}"] = float(np.mean(sel))
    return out


def _paired(first: list[dict], other: list[dict]) -> dict:
    """other − first per start (same starts and goals), escaped and stuck shares: mean and 95 % CI."""
    from navol.bench.metrics import bootstrap_mean

    out = {}
    for key in ("escaped", "stuck"):
        d = np.concatenate([np.asarray(b[key], float) - np.asarray(a[key], float) for a, b in zip(first, other)])
        e = bootstrap_mean(d, label=f"paired {key} differences")
        out[key] = {"mean": e.mean, "lo": e.lo, "hi": e.hi, "n": e.n}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", type=int, default=4, help="training scenes (procedural seeds 0..N-1, styles cycled)")
    ap.add_argument("--starts", type=int, default=32, help="contact starts per scene (and as many open ones)")
    ap.add_argument("--margin", type=float, default=0.03, help="contact: clearance within this of the radius [m]")
    ap.add_argument("--steps", type=int, default=120, help="control steps per start (0.15 s each)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-bearing-deg", type=float, nargs="+", default=[180.0],
                    help="the expert's label bearing limits to run, on the same starts (ExpertConfig.max_bearing_deg; "
                         "180 = labels as planned; the first is the reference of the paired differences) [180]")
    ap.add_argument("--out", default="results/diagnostics/contact_recovery.json")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    radius = RandomizationConfig().agent_radius
    limits = list(args.max_bearing_deg)
    rows = {lim: {"contact": [], "open": []} for lim in limits}
    t0 = time.perf_counter()
    for i in range(args.scenes):
        scene = generate_scene(ProceduralConfig(style=STYLES[i % 3], seed=i))
        wmap = WalkableMap.build(scene, 0, radius, RandomizationConfig().agent_height)
        contact = _starts(wmap, rng, args.starts, radius, radius + args.margin, True)
        open_ = _starts(wmap, rng, args.starts, 0.6, np.inf, False)
        if contact is None or open_ is None:
            continue
        for kind, st in (("contact", contact), ("open", open_)):
            goals = _goals(wmap, rng, st)
            keep = np.isfinite(goals[:, 0])
            eps = [FixedEpisode(0, tuple(map(float, s)), tuple(map(float, g))) for s, g in zip(st[keep], goals[keep])]
            planned = None
            for lim in limits:
                res = _run(scene, eps, args.steps, lim)
                if planned is None:  # the splits use the label as planned (before any limit)
                    planned = (_run(scene, eps, 0, 180.0) if lim < 180.0 else res)
                res["planned_behind"], res["planned_bearing_deg"] = planned["behind"], planned["bearing_deg"]
                rows[lim][kind].append({k: np.asarray(v).tolist() for k, v in res.items()})
        print(f"scene {i}: done ({time.perf_counter() - t0:.0f} s)", flush=True)
    settings = []
    for lim in limits:
        summary = {kind: _summary(rs) for kind, rs in rows[lim].items() if rs}
        settings.append({"max_bearing_deg": lim, "summary": summary})
        for kind, x in summary.items():
            print(f"max_bearing {lim:g} {kind}", json.dumps(x))
    paired = {f"{lim:g}-{limits[0]:g}": {kind: _paired(rows[limits[0]][kind], rows[lim][kind])
                                          for kind in ("contact", "open") if rows[lim][kind]}
              for lim in limits[1:]}
    for name, p in paired.items():
        print(f"paired {name}:", json.dumps(p))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    turn = tracker_turn_response()
    print("tracker:", ", ".join(f"{r['bearing_deg']}° -> {r['turned_deg']:.0f}°" for r in turn))
    out.write_text(json.dumps({"args": vars(args), "summary": settings[0]["summary"], "settings": settings,
                               "paired": paired, "tracker_turn": turn, "seconds": time.perf_counter() - t0},
                              indent=1) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
