"""Profile of one env step and one evaluation step, per component, per call and per env-step.

Components (medians of ``--repeats`` calls, at N parallel envs, 64 x 64 images):

* ``render`` (ray generation + Embree cast + shading, the env's call), next to the raw
  Embree cast of the very same rays (all cores, one call: the ceiling) and ``shading``
  alone (the shader on that cast);
* ``expert labels`` (``Expert.query`` of N agents), ``goal fields`` (the fast-marching
  fields of one new episode; per env-step: amortised over ``--episode-steps``),
  ``geodesic lookup`` (the per-step distance of N agents);
* ``MPC`` (``MPCTracker.track`` of N plans), ``collision`` (``DiffDriveRobot.step``: the
  sub-stepped unicycle against the walkable maps);
* the whole ``env.step`` of a training env (labels and geodesic distance on, randomised
  episodes) and of an evaluation env (the shipped benchmark, no labels, no fields), both
  driven by a trivial straight-to-goal agent; ``Python overhead`` = the training step minus
  its parts above;
* the ``cpu-small`` policy (untrained; only speed is measured): ``encode``, ``sample`` at
  1 and at 8 samples, ``critic`` of 8 samples, ``plan`` at 1 sample and at its defaults;
  an evaluation step = evaluation ``env.step`` + ``plan``.

Then env-steps/s vs N (the sizes above) and vs scene triangles (the same scene with each
triangle split into 4, ``--subdivide`` times: same geometry, same views, more triangles),
plotted to ``--plot``; ``--docs`` rewrites the table section of docs/sim.md.

The CPU this runs on may be shared: the header records the load average; compare only
numbers of one run.

    .venv/bin/python benchmarks/profile_step.py                       # N = 16, 64, 256
    .venv/bin/python benchmarks/profile_step.py --quick               # smoke test (tiny sizes)
    .venv/bin/python benchmarks/profile_step.py --docs docs/sim.md --plot docs/profile_step.png
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
BEGIN, END = "<!-- profile_step: begin -->", "<!-- profile_step: end -->"


def _ms(fn, repeats: int) -> float:
    """Median wall time of ``fn()`` [ms] over ``repeats`` calls (after one warm-up call)."""
    from navol.policy.latency import median_time
    return median_time(fn, repeats, warmup=1) * 1e3


def subdivided(scene, times: int):
    """``scene`` with every triangle split into 4 at its edge midpoints, ``times`` times."""
    from navol.scenes.scene import Scene

    v, f = scene.vertices.astype(np.float64), scene.faces
    mat, col, lev = scene.face_material, scene.face_colors, scene.face_level
    for _ in range(times):
        a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
        v = np.concatenate([a, b, c, ab, bc, ca])  # 6 vertices per old face, not shared
        m = len(f)
        ia, ib, ic, iab, ibc, ica = (np.arange(m) + k * m for k in range(6))
        f = np.concatenate([np.stack(t, 1) for t in ((ia, iab, ica), (iab, ib, ibc), (ica, ibc, ic),
                                                     (iab, ibc, ica))])
        mat, col, lev = (np.tile(x, (4,) + (1,) * (x.ndim - 1)) for x in (mat, col, lev))
    return Scene(v.astype(np.float32), f.astype(np.int32), mat, col, lev, list(scene.materials),
                 list(scene.levels), dict(scene.metadata))


def _straight(obs) -> np.ndarray:
    from navol.sim.agent import straight_line

    return straight_line(obs["goal"])


def _warm(env, steps: int) -> None:
    """Step ``env`` with the straight agent."""
    obs = env.last_obs
    for _ in range(steps):
        obs = env.step(_straight(obs))[0]


def env_components(env, repeats: int, raw_caster) -> dict[str, float]:
    """Per-call [ms] of the parts of one step of ``env`` at its current state (state restored)."""
    from navol.nav.goal_field import GoalField

    obs = env.last_obs
    trajs = _straight(obs)
    cams = env.camera_poses(shake=False)
    k = env.intrinsics
    out = {"render": _ms(lambda: env.renderer.render(cams, k, env.level, env.light, env.tint), repeats)}
    rc = env.renderer.cast(cams, k, env.level)
    o, d = np.repeat(rc.origins, rc.dirs.shape[1], axis=0), rc.dirs.reshape(-1, 3)
    tf = env.renderer.ray_limits(rc.origins, rc.dirs, env.level).reshape(-1)
    out["raw Embree cast"] = _ms(lambda: raw_caster.cast(o, d, tf), repeats)
    out["shading"] = _ms(lambda: env.renderer.shader.shade(rc.origins, rc.dirs, rc.t, rc.face, env.light, env.tint),
                         repeats)
    poses, fields, wmaps = env.robot.poses.copy(), env.fields, env.wmaps
    out["expert labels"] = _ms(lambda: env.expert.query(poses, env.goal, fields, wmaps), repeats)
    e = 0
    out["goal fields"] = _ms(lambda: (env.expert.field(wmaps[e], env.goal[e]),
                                      GoalField.compute(wmaps[e], env.goal[e], "geodesic")), repeats)
    out["geodesic lookup"] = _ms(lambda: env._geodesic_now(poses[:, :2]), repeats)
    u = env.tracker._u.copy()

    def mpc():
        env.tracker._u[:] = u
        return env.tracker.track(trajs)

    out["MPC"] = _ms(mpc, repeats)
    cmds = mpc()
    vel = env.robot.vel.copy()

    def collide():
        env.robot.poses[:], env.robot.vel[:] = poses, vel
        return env.robot.step(cmds)

    out["collision"] = _ms(collide, repeats)
    collide()
    env.robot.poses[:], env.robot.vel[:], env.tracker._u[:] = poses, vel, u
    return out


def env_step_ms(env, repeats: int) -> float:
    """Median [ms] of a whole ``env.step`` driven by the straight agent (the env advances)."""
    box = {"obs": env.last_obs}

    def step():
        box["obs"] = env.step(_straight(box["obs"]))[0]

    return _ms(step, repeats)


def policy_components(policy, obs, repeats: int) -> dict[str, float]:
    """Per-call [ms] of the policy's parts on ``obs`` (untrained weights: speed only)."""
    import torch

    g = torch.Generator().manual_seed(0)
    policy.reset()
    with torch.no_grad():
        tokens = policy.encode(obs)
        goal = policy.goal_features(obs)
        trajs = policy.sample(tokens, goal, 8, generator=g)
        return {"policy encode": _ms(lambda: policy.encode(obs), repeats),
                "policy sample (1)": _ms(lambda: policy.sample(tokens, goal, 1, generator=g), repeats),
                "policy sample (8)": _ms(lambda: policy.sample(tokens, goal, 8, generator=g), repeats),
                "policy critic (8)": _ms(lambda: policy.critic(tokens, trajs), repeats),
                "policy plan (1 sample)": _ms(lambda: policy.plan(obs, num_samples=1, rank=False, generator=g),
                                              repeats),
                "policy plan (defaults)": _ms(lambda: policy.plan(obs, generator=g), repeats)}


def profile_n(n: int, args, bench, scenes, raw_caster, policy) -> dict:
    """Every figure at N = ``n``."""
    from navol.bench.evaluator import EvalConfig, Evaluator
    from navol.sim.camera import CameraConfig
    from navol.sim.env import NavEnv, NavEnvConfig

    w = args.width
    train = NavEnv.from_scenes(scenes, NavEnvConfig(num_envs=n, camera=CameraConfig(width=w, height=w)))
    train.reset(0)
    _warm(train, args.warm)
    resets = 1.0 / args.episode_steps
    row = env_components(train, args.repeats, raw_caster)
    row["env.step (training)"] = env_step_ms(train, args.repeats)
    train.close()
    ev = Evaluator(bench, EvalConfig(num_envs=n, width=w, height=w))
    env = ev.env_for(min(n, len(ev.queue)), privileged=False)
    env.reset(0)
    _warm(env, args.warm)
    row["env.step (evaluation)"] = env_step_ms(env, args.repeats)
    if policy is not None:
        row.update(policy_components(policy, env.last_obs, max(1, args.repeats // 2)))
        row["evaluation step (1 sample)"] = row["env.step (evaluation)"] + row["policy plan (1 sample)"]
        row["evaluation step (defaults)"] = row["env.step (evaluation)"] + row["policy plan (defaults)"]
    ev.close()
    parts = ("render", "expert labels", "geodesic lookup", "MPC", "collision")
    row["Python overhead"] = row["env.step (training)"] - sum(row[p] for p in parts) - row["goal fields"] * resets * n
    return {"n": n, "resets_per_env_step": resets, "ms": row}


def triangles_sweep(args, scene) -> list[dict]:
    """env-steps/s of the evaluation-like env (no labels) and render vs raw cast per subdivision."""
    from navol.scenes.raycaster import RayCaster
    from navol.sim.camera import CameraConfig
    from navol.sim.env import NavEnv, NavEnvConfig

    out = []
    n = args.triangle_envs
    for k in args.subdivide:
        s = subdivided(scene, k)
        env = NavEnv(s, NavEnvConfig(num_envs=n, camera=CameraConfig(width=args.width, height=args.width),
                                     expert_labels=False, track_geodesic=False))
        env.reset(0)
        _warm(env, 2)
        raw = RayCaster.from_scene(s)
        comp = env_components(env, args.repeats, raw)
        step = env_step_ms(env, args.repeats)
        out.append({"triangles": int(s.num_triangles), "env_step_ms": step, "render_ms": comp["render"],
                    "raw_cast_ms": comp["raw Embree cast"], "env_steps_per_s": 1e3 * n / step})
        raw.close()
        env.close()
    return out


def table(rows: list[dict]) -> list[str]:
    """Markdown lines: component x N, ms per call and µs per env-step."""
    ns = [r["n"] for r in rows]
    head = "| component | " + " | ".join(f"N={n} ms/call | µs/env-step" for n in ns) + " |"
    lines = [head, "|---|" + "---:|---:|" * len(ns)]
    for comp in rows[0]["ms"]:
        cells = []
        for r in rows:
            ms = r["ms"][comp]
            per = ms * r["resets_per_env_step"] if comp == "goal fields" else ms / r["n"]
            cells.append(f"{ms:.2f} | {1e3 * per:.0f}")
        label = comp + (" (per episode)" if comp == "goal fields" else "")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines.append("| env-steps/s, evaluation env, trivial agent | "
                 + " | ".join(f"{1e3 * r['n'] / r['ms']['env.step (evaluation)']:.0f} | " for r in rows) + " |")
    lines.append("| env step / raw Embree cast | "
                 + " | ".join(f"{r['ms']['env.step (evaluation)'] / r['ms']['raw Embree cast']:.2f} | " for r in rows)
                 + " |")
    if "evaluation step (1 sample)" in rows[0]["ms"]:
        for key in ("evaluation step (1 sample)", "evaluation step (defaults)"):
            lines.append(f"| env-steps/s, {key} | "
                         + " | ".join(f"{1e3 * r['n'] / r['ms'][key]:.0f} | " for r in rows) + " |")
    return lines


def triangle_table(sweep: list[dict], n: int) -> list[str]:
    lines = [f"| triangles | env.step ms (N={n}) | render ms | raw cast ms | env-steps/s |", "|---:|---:|---:|---:|---:|"]
    for s in sweep:
        lines.append(f"| {s['triangles']:,} | {s['env_step_ms']:.1f} | {s['render_ms']:.1f} | {s['raw_cast_ms']:.1f} "
                     f"| {s['env_steps_per_s']:.0f} |")
    return lines


def plot(rows: list[dict], sweep: list[dict], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    ns = [r["n"] for r in rows]
    for key, label in (("env.step (evaluation)", "evaluation env, trivial agent"),
                       ("env.step (training)", "training env (labels), trivial agent"),
                       ("evaluation step (1 sample)", "evaluation step, cpu-small policy, 1 sample")):
        if key in rows[0]["ms"]:
            a.plot(ns, [1e3 * r["n"] / r["ms"][key] for r in rows], "o-", label=label)
    a.set_xscale("log", base=2)
    a.set_xlabel("parallel envs N")
    a.set_ylabel("env-steps/s")
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    if sweep:
        t = [s["triangles"] for s in sweep]
        b.plot(t, [s["env_steps_per_s"] for s in sweep], "o-", label="evaluation env, trivial agent")
        b.set_xscale("log")
        b.set_xlabel("scene triangles")
        b.set_ylabel("env-steps/s")
        b.legend(fontsize=8)
        b.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def report_lines(args, rows: list[dict], sweep: list[dict], triangles: int, num_scenes: int) -> list[str]:
    """The Markdown block: where and how it was measured, the component table, the sweep."""
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    cmd = "python benchmarks/profile_step.py " + " ".join(sys.argv[1:])
    return [f"Written by `{cmd}` on {time.strftime('%Y-%m-%d')}: {os.cpu_count()} CPUs "
            f"({platform.processor() or platform.machine()}), load average {load:.1f} at the end, "
            f"{args.width}x{args.width} px, medians of {args.repeats}, "
            f"{triangles:,} triangles ({num_scenes} benchmark scenes stacked).", "",
            *table(rows), "", f"Cost vs scene triangles (the stacked scenes subdivided, N = {args.triangle_envs}):",
            "", *triangle_table(sweep, args.triangle_envs)]


def write_docs(path: str, lines: list[str]) -> None:
    p = Path(path)
    text = p.read_text()
    block = "\n".join([BEGIN, *lines, END])
    if BEGIN in text and END in text:
        text = text[:text.index(BEGIN)] + block + text[text.index(END) + len(END):]
    else:
        text = text.rstrip("\n") + "\n\n" + block + "\n"
    p.write_text(text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="16,64,256", help="N values [default: 16,64,256]")
    ap.add_argument("--width", type=int, default=64, help="image width = height [px] [default: 64]")
    ap.add_argument("--repeats", type=int, default=5, help="calls per median [default: 5]")
    ap.add_argument("--warm", type=int, default=20, help="warm-up env steps before measuring [default: 20]")
    ap.add_argument("--episode-steps", type=float, default=100.0,
                    help="mean episode length [steps] the per-episode goal fields are amortised over [default: 100]")
    ap.add_argument("--subdivide", default="0,1,2", help="triangle splits (x4 each) of the stacked benchmark scenes "
                                                         "in the sweep [default: 0,1,2: 24 k, 96 k, 385 k]")
    ap.add_argument("--triangle-envs", type=int, default=64, help="N of the triangle sweep [default: 64]")
    ap.add_argument("--no-policy", action="store_true", help="skip the policy parts")
    ap.add_argument("--quick", action="store_true", help="smoke test: N = 4, 8; 2 repeats; sweep 0, 1 at N = 8")
    ap.add_argument("--benchmark", default=str(HERE / "navol-procedural-v1"))
    ap.add_argument("--docs", default=None, help="rewrite the profile section of this Markdown file")
    ap.add_argument("--plot", default=None, help="write the scaling plot (PNG) here")
    ap.add_argument("--json", default=None, help="write every figure as JSON here")
    args = ap.parse_args()
    if args.quick:
        args.sizes, args.repeats, args.warm, args.subdivide, args.triangle_envs = "4,8", 2, 3, "0,1", 8
    args.sizes = [int(x) for x in args.sizes.split(",")]
    args.subdivide = [int(x) for x in args.subdivide.split(",") if x != ""]

    from navol.bench.benchmark import Benchmark
    from navol.scenes.raycaster import RayCaster
    from navol.scenes.compound import stack_scenes

    bench = Benchmark(args.benchmark, scene_source="file")
    scenes = [bench.scene(s) for s in bench.scene_names]
    stacked = stack_scenes(scenes, 10.0)
    raw = RayCaster.from_scene(stacked)
    policy = None
    if not args.no_policy:
        from navol.policy.policy import NavPolicy
        from navol.policy.presets import policy_config
        import torch

        torch.manual_seed(0)
        policy = NavPolicy(policy_config("cpu-small")).eval()
    rows = []
    for n in args.sizes:
        rows.append(profile_n(n, args, bench, scenes, raw, policy))
        print(f"N = {n} done", file=sys.stderr)
    raw.close()
    sweep = triangles_sweep(args, stacked) if args.subdivide else []
    lines = report_lines(args, rows, sweep, stacked.num_triangles, len(scenes))
    print("\n".join(lines))
    if args.docs:
        write_docs(args.docs, lines)
    if args.plot:
        plot(rows, sweep, args.plot)
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "triangles": sweep, "args": vars(args)}, indent=1,
                                              default=str))


if __name__ == "__main__":
    main()
