"""Simulator benchmarks: renderer throughput vs Embree's raw cast, env steps/s, closed-loop expert.

Run: ``.venv/bin/python benchmarks/sim.py [render|env|expert|warp|all] [--quick]``.
Prints medians of repeats; ratios are measured in the same process (render and the
raw cast of the very same rays alternate), because the 2-core machine is shared and
absolute numbers are noisy.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def _median_ms(fn, repeats: int) -> float:
    """Median wall time of ``fn()`` [ms] over ``repeats`` calls (no warm-up)."""
    from navol.policy.latency import median_time
    return median_time(fn, repeats, warmup=0) * 1e3


def bench_scene(style: str = "home", seed: int = 0):
    """A generated scene when the procedural generator is available, else a furnished room."""
    try:
        from navol.scenes.procedural import ProceduralConfig, generate_scene

        return generate_scene(ProceduralConfig(style=style, seed=seed))
    except ImportError:
        return furnished_room(seed)


def furnished_room(seed: int = 0, size: float = 10.0, n_boxes: int = 14):
    """Fallback scene: a walled room with a partition (doorway) and random furniture."""
    from navol.scenes import Level, Material, MeshBuilder

    rng = np.random.default_rng(seed)
    floor = Material("floor", (150, 130, 110), "wood", (120, 100, 80), 0.3, kind="floor")
    wall = Material("wall", (200, 200, 190), "stripes", (180, 180, 170), 0.4, kind="wall")
    mats = [Material("box", (60, 90, 160), "checker", (30, 40, 90), 0.2, kind="furniture"),
            Material("sofa", (140, 60, 50), "noise", (100, 40, 30), 0.3, kind="furniture"),
            Material("shelf", (90, 120, 80), "grid", (40, 60, 30), 0.25, kind="furniture")]
    b = MeshBuilder()
    b.add_box((0, 0, -0.05), (size, size, 0.0), floor)
    for lo, hi in [((0, 0, 0), (size, 0.1, 2.5)), ((0, size - 0.1, 0), (size, size, 2.5)),
                   ((0, 0, 0), (0.1, size, 2.5)), ((size - 0.1, 0, 0), (size, size, 2.5)),
                   ((size / 2, 0, 0), (size / 2 + 0.1, size / 2 - 0.6, 2.5)),
                   ((size / 2, size / 2 + 0.6, 0), (size / 2 + 0.1, size, 2.5))]:
        b.add_box(lo, hi, wall)
    for i in range(n_boxes):
        c = rng.uniform(1.0, size - 1.0, 2)
        half = rng.uniform(0.15, 0.5, 2)
        if i % 3 == 2:
            b.add_cylinder(c, float(half[0]), 0.0, float(rng.uniform(0.4, 1.2)), mats[i % 3], segments=16)
        else:
            b.add_box((*(c - half), 0.0), (*(c + half), float(rng.uniform(0.3, 1.5))), mats[i % 3])
    return b.build([Level("0", 0.0, -0.05, 2.5, (0.0, 0.0, size, size))], {"name": f"furnished-{seed}"})


def random_cameras(scene, n: int, rng: np.random.Generator):
    """n camera poses inside level 0 of ``scene`` at 0.25-1.25 m, pitch -30..0 deg."""
    from navol.sim.camera import mount_poses

    lv = scene.levels[0]
    x0, y0, x1, y1 = lv.bounds
    poses = np.stack([rng.uniform(x0 + 0.5, x1 - 0.5, n), rng.uniform(y0 + 0.5, y1 - 0.5, n),
                      rng.uniform(-np.pi, np.pi, n)], 1)
    return mount_poses(poses, lv.floor_z, rng.uniform(0.25, 1.25, n), np.radians(rng.uniform(-30, 0, n)))


def run_render(repeats: int, backend: str = "embree", sizes=(96, 128), cams=(64, 256)) -> None:
    from navol.sim.camera import Intrinsics
    from navol.sim.renderer import Renderer, RendererConfig
    from navol.sim.shading import Lighting

    from navol.scenes.raycaster import RayCaster

    scene = bench_scene()
    rng = np.random.default_rng(0)
    r = Renderer(scene, RendererConfig(backend=backend))
    raw_caster = RayCaster.from_scene(scene)  # Embree, all cores, one call: the ceiling
    print(f"scene: {scene.num_triangles} triangles; backend {backend}; medians of {repeats}")
    print(f"{'size':>5} {'cams':>5} {'render ms':>10} {'img/s':>8} {'raw cast ms':>12} {'raw img/s':>10} {'ratio':>6}")
    for size in sizes:
        intr = Intrinsics.from_hfov(size, size)
        for n in cams:
            cp = random_cameras(scene, n, rng)
            lv = np.zeros(n, np.int64)
            light = Lighting.sample(rng, n)
            rc = r.cast(cp, intr, lv)
            o = np.repeat(rc.origins, rc.dirs.shape[1], axis=0)
            d = rc.dirs.reshape(-1, 3)
            tf = r.ray_limits(rc.origins, rc.dirs, lv).reshape(-1)
            r.render(cp, intr, lv, light)
            ren, raw = [], []
            for _ in range(repeats):
                ren.append(_median_ms(lambda: r.render(cp, intr, lv, light), 1))
                if backend == "embree":
                    raw.append(_median_ms(lambda: raw_caster.cast(o, d, tf), 1))
            tr = float(np.median(ren))
            if raw:
                tc = float(np.median(raw))
                print(f"{size:>5} {n:>5} {tr:>10.1f} {n / tr * 1e3:>8.0f} {tc:>12.1f} {n / tc * 1e3:>10.0f} "
                      f"{tr / tc:>6.2f}")
            else:
                print(f"{size:>5} {n:>5} {tr:>10.1f} {n / tr * 1e3:>8.0f}")


def generated_scenes(per_style: int, styles=("home", "office", "cluttered"), seed0: int = 0):
    """``per_style`` procedural scenes of every style (seeds seed0, seed0 + 1, ...)."""
    from navol.scenes.procedural import ProceduralConfig, generate_scene

    return [generate_scene(ProceduralConfig(style=st, seed=seed0 + k)) for st in styles for k in range(per_style)]


def run_env(sizes=(64, 256), repeats: int = 20, image: int = 96) -> None:
    """Full env steps/s (render + expert labels + MPC + robot + resets) driven by the expert."""
    import dataclasses

    from navol.sim.agent import ExpertAgent
    from navol.sim.camera import CameraConfig
    from navol.sim.env import NavEnv, NavEnvConfig

    scenes = generated_scenes(2)
    print(f"env: {len(scenes)} generated scenes stacked, {image}x{image} RGB-D, expert agent; "
          f"median step time over {repeats} steps after 5 warm-up steps")
    print(f"{'N':>5} {'step ms':>8} {'env-steps/s':>12} {'render':>7} {'expert':>7} {'mpc':>6} {'robot':>6}")
    for n in sizes:
        cfg = dataclasses.replace(NavEnvConfig(num_envs=n), camera=CameraConfig(width=image, height=image))
        env = NavEnv.from_scenes(scenes, cfg)
        env.reset(0)
        agent = ExpertAgent(env)
        parts = _instrument(env)
        for _ in range(5):
            env.step(agent.act(env.last_obs))
        for v in parts.values():
            v.clear()
        ts = []
        for _ in range(repeats):
            ts.append(_median_ms(lambda: env.step(agent.act(env.last_obs)), 1))
        t = float(np.median(ts))
        share = {k: float(np.median(v)) for k, v in parts.items()}
        print(f"{n:>5} {t:>8.1f} {n / t * 1e3:>12.0f} {share['render']:>7.1f} {share['expert']:>7.1f} "
              f"{share['mpc']:>6.1f} {share['robot']:>6.1f}")
        env.close()


def run_triangles(counts=(1, 4, 12), n: int = 64, size: int = 96, repeats: int = 7) -> None:
    """Render time vs triangle count: 1, 4, 12 generated scenes stacked, cameras spread over levels."""
    from navol.scenes.compound import stack_scenes
    from navol.scenes.raycaster import RayCaster
    from navol.sim.camera import Intrinsics, mount_poses
    from navol.sim.renderer import Renderer
    from navol.sim.shading import Lighting

    intr = Intrinsics.from_hfov(size, size)
    rng = np.random.default_rng(0)
    print(f"render vs triangles: {n} cameras, {size}x{size}, medians of {repeats}")
    print(f"{'scenes':>6} {'triangles':>9} {'render ms':>10} {'raw cast ms':>12} {'ratio':>6}")
    for k in counts:
        scenes = generated_scenes(max(1, k // 3 + (k % 3 > 0)))[:k]
        scene = scenes[0] if k == 1 else stack_scenes(scenes)
        r, raw = Renderer(scene), RayCaster.from_scene(scene)
        lv = np.arange(n) % len(scene.levels)
        b = np.array([scene.levels[i].bounds for i in lv])
        poses = np.stack([rng.uniform(b[:, 0] + 1, b[:, 2] - 1), rng.uniform(b[:, 1] + 1, b[:, 3] - 1),
                          rng.uniform(-np.pi, np.pi, n)], 1)
        floor = np.array([scene.levels[i].floor_z for i in lv])
        cp = mount_poses(poses, floor, rng.uniform(0.25, 1.25, n), np.radians(rng.uniform(-30, 0, n)))
        light = Lighting.sample(rng, n)
        rc = r.cast(cp, intr, lv)
        o, d = np.repeat(rc.origins, rc.dirs.shape[1], axis=0), rc.dirs.reshape(-1, 3)
        tf = r.ray_limits(rc.origins, rc.dirs, lv).reshape(-1)
        ren = [_median_ms(lambda: r.render(cp, intr, lv, light), 1) for _ in range(repeats)]
        cas = [_median_ms(lambda: raw.cast(o, d, tf), 1) for _ in range(repeats)]
        tr, tc = float(np.median(ren)), float(np.median(cas))
        print(f"{k:>6} {scene.num_triangles:>9} {tr:>10.1f} {tc:>12.1f} {tr / tc:>6.2f}")


def _instrument(env) -> dict:
    """Wrap the env's parts to record their times [ms] per call."""
    parts = {"render": [], "expert": [], "mpc": [], "robot": []}

    def wrap(obj, name, key):
        fn = getattr(obj, name)

        def timed(*a, **k):
            t0 = time.perf_counter()
            out = fn(*a, **k)
            parts[key].append((time.perf_counter() - t0) * 1e3)
            return out
        setattr(obj, name, timed)
    wrap(env.renderer, "render", "render")
    wrap(env.expert, "query", "expert")
    wrap(env.tracker, "track", "mpc")
    wrap(env.robot, "step", "robot")
    return parts


def run_expert(costs=("clearance", "geodesic"), per_style: int = 4, envs_per_scene: int = 3,
               episodes_per_env: int = 14, seed: int = 0) -> None:
    """Closed loop: the expert's trajectories tracked by the MPC, no rendering, fixed episodes per env."""
    import dataclasses

    from navol.nav.expert import ExpertConfig
    from navol.sim.agent import ExpertAgent
    from navol.sim.env import NavEnv, NavEnvConfig

    scenes = generated_scenes(per_style)
    styles = [sc.metadata.get("style", sc.metadata.get("name", "?")) for sc in scenes]
    n = len(scenes) * envs_per_scene
    for cost in costs:
        cfg = NavEnvConfig(num_envs=n, render=False, expert=ExpertConfig(cost=cost))
        env = NavEnv.from_scenes(scenes, cfg)
        t0 = time.perf_counter()
        env.reset(seed)
        agent = ExpertAgent(env)
        done_count = np.zeros(n, np.int64)
        recs = []
        steps = 0
        while (done_count < episodes_per_env).any():
            _, _, term, trunc, info = env.step(agent.act(env.last_obs))
            steps += n
            ep = info["episode"]
            for e in np.flatnonzero(term | trunc):
                if done_count[e] < episodes_per_env:
                    recs.append((styles[env.level[e] if len(scenes) > 1 else 0], ep["reason"][e], ep["success"][e],
                                 ep["spl"][e], ep["collisions"][e], ep["geodesic_length"][e]))
                done_count[e] += 1
                if len(recs) % 100 == 0 and done_count[e] <= episodes_per_env:
                    _print_closed_loop(f"{cost} (partial)", recs, steps, time.perf_counter() - t0)
                    sys.stdout.flush()
        dt = time.perf_counter() - t0
        _print_closed_loop(cost, recs, steps, dt)
        env.close()


def _print_closed_loop(cost: str, recs: list, steps: int, dt: float) -> None:
    arr = np.array([(r[2], r[1] == "stuck", r[1] == "timeout", r[3], r[4] > 0, r[4], r[5]) for r in recs], float)
    st = np.array([r[0] for r in recs])
    print(f"expert cost={cost}: {len(recs)} episodes, {steps} env-steps in {dt:.0f} s "
          f"({steps / dt:.0f} env-steps/s without rendering)")
    print(f"  {'style':>10} {'episodes':>8} {'success':>8} {'stuck':>6} {'timeout':>8} {'SPL':>6} "
          f"{'w/ coll.':>8} {'coll/ep':>8} {'L mean':>7}")
    for name in ["all"] + sorted(set(st.tolist())):
        a = arr if name == "all" else arr[st == name]
        print(f"  {name:>10} {len(a):>8} {a[:, 0].mean():>8.3f} {a[:, 1].mean():>6.3f} {a[:, 2].mean():>8.3f} "
              f"{a[:, 3].mean():>6.3f} {a[:, 4].mean():>8.3f} {a[:, 5].mean():>8.2f} {a[:, 6].mean():>7.1f}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("what", nargs="?", default="all", choices=["render", "triangles", "env", "expert", "warp", "all"])
    p.add_argument("--repeats", type=int, default=9)
    p.add_argument("--quick", action="store_true", help="small sizes (a smoke run)")
    p.add_argument("--costs", default="clearance,geodesic", help="expert costs compared in closed loop")
    p.add_argument("--envs", default="64,256", help="env counts of the env benchmark")
    a = p.parse_args(argv)
    if a.what in ("render", "all"):
        run_render(a.repeats, sizes=(96,) if a.quick else (96, 128), cams=(16,) if a.quick else (64, 256))
    if a.what in ("triangles", "all"):
        run_triangles((1, 3) if a.quick else (1, 4, 12), n=8 if a.quick else 64, repeats=3 if a.quick else 7)
    if a.what in ("warp", "all"):
        run_render(max(3, a.repeats // 3), backend="warp", sizes=(96,), cams=(16,) if a.quick else (64,))
    if a.what in ("env", "all"):
        run_env((8,) if a.quick else tuple(int(x) for x in a.envs.split(",")), repeats=5 if a.quick else 20)
    if a.what in ("expert", "all"):
        if a.quick:
            run_expert(tuple(a.costs.split(",")), per_style=1, envs_per_scene=2, episodes_per_env=1)
        else:
            run_expert(tuple(a.costs.split(",")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
