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
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts) * 1e3)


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

    scene = bench_scene()
    rng = np.random.default_rng(0)
    r = Renderer(scene, RendererConfig(backend=backend))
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
                if r._caster is not None:
                    raw.append(_median_ms(lambda: r._caster.cast(o, d, tf), 1))
            tr = float(np.median(ren))
            if raw:
                tc = float(np.median(raw))
                print(f"{size:>5} {n:>5} {tr:>10.1f} {n / tr * 1e3:>8.0f} {tc:>12.1f} {n / tc * 1e3:>10.0f} "
                      f"{tr / tc:>6.2f}")
            else:
                print(f"{size:>5} {n:>5} {tr:>10.1f} {n / tr * 1e3:>8.0f}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("what", nargs="?", default="all", choices=["render", "env", "expert", "warp", "all"])
    p.add_argument("--repeats", type=int, default=9)
    p.add_argument("--quick", action="store_true")
    a = p.parse_args(argv)
    if a.what in ("render", "all"):
        run_render(a.repeats)
    if a.what in ("warp", "all"):
        run_render(max(3, a.repeats // 3), backend="warp", sizes=(96,), cams=(64,))
    return 0


if __name__ == "__main__":
    sys.exit(main())
