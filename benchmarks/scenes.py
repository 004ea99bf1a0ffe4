"""Scene asset benchmark: procedural generation, GLB import and repair.

Prints two tables:

1. per style and size: median generation time over ``--repeats`` seeds, and the
   median triangle / material counts of the generated scenes;
2. a ~100k-triangle GLB written by this script (generated scenes placed side
   by side, exported with trimesh): the raw trimesh read (the baseline, same
   process), ``load_mesh_file`` (read + colour/material conversion), and
   ``repair_scene`` (merge, degenerate/duplicate removal, winding, floor), with
   ratios to the raw read.

Usage: ``.venv/bin/python benchmarks/scenes.py [--repeats 3] [--sizes 0.6 1.0 1.5] [--triangles 100000]``.
Timings are medians (wall clock, and process CPU time for the import steps); on a
shared machine wall time is inflated by contention, so compare ratios and CPU time.
"""

from __future__ import annotations

import argparse
import logging
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _median_time(fn, repeats: int) -> tuple[float, float, object]:
    """Median wall time [s], median process CPU time [s] and the last result of ``fn()``."""
    times, cpu, out = [], [], None
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return statistics.median(times), statistics.median(cpu), out


def generation_table(styles, sizes, repeats: int):
    """Yield median generation time and counts per (style, size) over seeds 0..repeats-1.

    A seed the generator rejects (SceneError) is counted in ``failed`` and left out of the medians.
    """
    from navol.errors import SceneError
    from navol.scenes.procedural import ProceduralConfig, generate_scene

    for style in styles:
        for size in sizes:
            times, tris, mats, ext, failed = [], [], [], [], 0
            for seed in range(repeats):
                cfg = ProceduralConfig(style=style, seed=seed, size=size)
                t = time.perf_counter()
                try:
                    s = generate_scene(cfg)
                except SceneError:
                    failed += 1
                    continue
                times.append(time.perf_counter() - t)
                tris.append(s.num_triangles)
                mats.append(len(s.materials))
                b = s.bounds
                ext.append(float(max(b[1][0] - b[0][0], b[1][1] - b[0][1])))
            med = (lambda xs: statistics.median(xs) if xs else float("nan"))
            yield {"style": style, "size": size, "gen_ms": 1e3 * med(times), "triangles": med(tris),
                   "materials": med(mats), "extent_m": med(ext), "failed": failed}


def _big_scene(target: int):
    """Generated scenes on a square grid (2 m apart) until at least ``target`` triangles; z-up."""
    from navol.scenes.procedural import ProceduralConfig, generate_scene
    from navol.scenes.scene import Scene

    scenes, total, seed = [], 0, 0
    while total < target:
        s = generate_scene(ProceduralConfig(style="office", seed=seed, size=1.5, clutter=2.0))
        scenes.append(s)
        total += s.num_triangles
        seed += 1
    cols = int(np.ceil(np.sqrt(len(scenes))))
    cell = max(float(np.ptp(s.vertices[:, :2], axis=0).max()) for s in scenes) + 2.0
    verts = []
    for i, s in enumerate(scenes):
        v = s.vertices.astype(np.float64) - [*s.vertices[:, :2].min(0), 0.0]
        verts.append(v + [cell * (i % cols), cell * (i // cols), 0.0])
    nv = np.cumsum([0] + [len(v) for v in verts])
    return Scene(np.concatenate(verts), np.concatenate([s.faces + o for s, o in zip(scenes, nv)]),
                 np.zeros(total, np.int32), np.concatenate([s.face_colors for s in scenes]),
                 np.zeros(total, np.int16), scenes[0].materials[:1], scenes[0].levels)


def _export_glb_y_up(scene, path: Path) -> None:
    """Write ``scene`` as a y-up GLB (the glTF convention) with per-vertex colours from face colours."""
    import trimesh

    v = scene.vertices.astype(np.float64)
    m = trimesh.Trimesh(np.stack([v[:, 0], v[:, 2], -v[:, 1]], 1), scene.faces, process=False)
    rgba = np.concatenate([scene.face_colors, np.full((scene.num_triangles, 1), 255, np.uint8)], 1)
    m.visual.face_colors = rgba
    m.export(str(path))


def import_table(target: int, repeats: int) -> list[dict]:
    """Raw trimesh read vs load_mesh_file vs repair_scene on a ~target-triangle GLB."""
    import trimesh

    from navol.scenes.importers import load_mesh_file
    from navol.scenes.repair import repair_scene

    big = _big_scene(target)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "big.glb"
        _export_glb_y_up(big, path)
        mb = path.stat().st_size / 1e6
        t_raw, c_raw, _ = _median_time(lambda: trimesh.load_scene(str(path), process=False), repeats)
        t_imp, c_imp, scene = _median_time(lambda: load_mesh_file(path), repeats)
        t_rep, c_rep, (_, rep) = _median_time(lambda: repair_scene(scene, str(path)), repeats)
    row = (lambda step, t, c, n: {"step": step, "ms": 1e3 * t, "cpu_ms": 1e3 * c, "ratio": t / t_raw,
                                  "triangles": n})
    return [
        row(f"trimesh.load_scene (baseline), {mb:.1f} MB", t_raw, c_raw, scene.num_triangles),
        row("load_mesh_file (read + colours/materials, z-up)", t_imp, c_imp, scene.num_triangles),
        row(f"repair_scene (merged {rep.merged_vertices} v, flipped {rep.flipped_faces} f)", t_rep, c_rep,
            rep.faces_out),
    ]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="seeds per (style, size) and repeats of each import step")
    ap.add_argument("--styles", nargs="+", default=["home", "office", "cluttered"])
    ap.add_argument("--sizes", nargs="+", type=float, default=[0.6, 1.0, 1.5, 2.0])
    ap.add_argument("--triangles", type=int, default=100_000, help="triangles of the import-benchmark GLB")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    print(f"# generation: median over seeds 0..{args.repeats - 1}")
    print(f"{'style':<10} {'size':>5} {'gen ms':>9} {'triangles':>10} {'materials':>9} {'extent m':>9} {'failed':>6}")
    for r in generation_table(args.styles, args.sizes, args.repeats):
        print(f"{r['style']:<10} {r['size']:>5.2f} {r['gen_ms']:>9.1f} {r['triangles']:>10.0f} "
              f"{r['materials']:>9.0f} {r['extent_m']:>9.1f} {r['failed']:>6d}", flush=True)
    print(f"\n# import of a ~{args.triangles} triangle GLB: median of {args.repeats}")
    print(f"{'step':<58} {'wall ms':>9} {'cpu ms':>9} {'x raw':>7} {'triangles':>10}")
    for r in import_table(args.triangles, args.repeats):
        print(f"{r['step']:<58} {r['ms']:>9.1f} {r['cpu_ms']:>9.1f} {r['ratio']:>7.2f} {r['triangles']:>10d}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
