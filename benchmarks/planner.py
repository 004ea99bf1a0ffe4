"""Planner benchmark: speed of the expert's parts and optimality against an exact reference.

    .venv/bin/python benchmarks/planner.py [--pairs 30] [--seeds 2] [--repeats 9] [--quick]

Prints, as medians over repeats (the CPU is shared with other work: absolute
numbers are noisy; ratios against a baseline measured in the same process are
given where one exists):

* map build (ray cast) and ``with_agent`` (new height bin / cached) on a 20 m x 20 m
  level at 0.05 m; goal-field time (geodesic and clearance costs) against a bare
  ``skfmm.distance`` call on the same grid (the baseline);
* ``Expert.query`` for 256 agents with 256 distinct goal fields in one call (goal
  <= 50 ms), both costs;
* path optimality: for random start-goal pairs in every procedural style, the raw
  keypoint path length (geodesic cost) over the exact shortest path computed
  independently: free space as shapely polygons straight from the mesh (triangles
  clipped to the agent's body slab, projected, unioned, inflated by the radius; the
  floor eroded by it), then a reduced visibility graph (bitangent edges between
  reflex vertices) searched with networkx. Goal: median within 1 %, worst within 3 %.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time

import numpy as np

from navol.nav import (EpisodeSampler, EpisodeSamplerConfig, Expert, ExpertConfig, GoalField,
                       WalkableMap, WalkableMapConfig, geodesic_distance, raw_paths)
from navol.nav.path import polyline_lengths
from navol.scenes import Level, Material, MeshBuilder

RADIUS, HEIGHT = 0.2, 1.0


CPU_TIMES: list[float] = []  # process CPU time of the last timeit call's repeats


def timeit(fn, repeats: int) -> float:
    """Median wall time [s] of ``fn()`` over ``repeats`` calls (after one warm-up); the
    median process CPU time goes to :data:`CPU_TIMES` (a load-independent cross-check for
    single-threaded parts on a shared machine)."""
    fn()
    ts, cs = [], []
    for _ in range(repeats):
        c = time.process_time()
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
        cs.append(time.process_time() - c)
    CPU_TIMES[:] = [statistics.median(cs)]
    return statistics.median(ts)


def cpu() -> str:
    """' (cpu X ms)' for the last timeit call."""
    return f" (cpu {CPU_TIMES[0] * 1e3:.1f} ms)"


def room20(seed: int = 0):
    """A closed 20 m x 20 m room with 40 random boxes (0.3-1.5 m sides, 0.5-2 m tall)."""
    floor, wall, box = Material("floor", kind="floor"), Material("wall", kind="wall"), Material("box")
    rng = np.random.default_rng(seed)
    b = MeshBuilder()
    s, t = 20.0, 0.1
    b.add_box((0, 0, -0.05), (s, s, 0), floor)
    for lo, hi in (((0, 0, 0), (s, t, 2.5)), ((0, s - t, 0), (s, s, 2.5)), ((0, 0, 0), (t, s, 2.5)),
                   ((s - t, 0, 0), (s, s, 2.5))):
        b.add_box(lo, hi, wall)
    for _ in range(40):
        x, y = rng.uniform(1, 18, 2)
        sx, sy = rng.uniform(0.3, 1.5, 2)
        b.add_box((x, y, 0), (x + sx, y + sy, rng.uniform(0.5, 2.0)), box)
    return b.build([Level("0", 0.0, -0.05, 2.5, (0, 0, s, s))], {"name": "room20"})


# ------------------------------------------------------------------- speed
def bench_speed(repeats: int, n_agents: int = 256) -> None:
    import skfmm

    scene = room20()
    cfg = WalkableMapConfig()
    t_build = timeit(lambda: WalkableMap.build(scene, 0, RADIUS, HEIGHT, cfg), max(3, repeats // 3))
    c_build = cpu()
    wmap = WalkableMap.build(scene, 0, RADIUS, HEIGHT, cfg)
    heights = iter(0.3 + cfg.height_bin * np.arange(10 * (repeats + 2)))  # a new height bin every call
    t_new_bin = timeit(lambda: wmap.with_agent(0.25, next(heights)), repeats)
    c_new = cpu()
    t_cached = timeit(lambda: wmap.with_agent(0.3, HEIGHT), repeats)
    c_cached = cpu()
    print(f"map: {wmap.shape[0]} x {wmap.shape[1]} cells at {wmap.resolution} m, {scene.num_triangles} triangles")
    print(f"  build (ray cast + EDT + islands)       {t_build * 1e3:8.1f} ms{c_build}")
    print(f"  with_agent, new height bin (EDT)       {t_new_bin * 1e3:8.2f} ms{c_new}")
    print(f"  with_agent, cached bin (threshold+cc)  {t_cached * 1e3:8.2f} ms{c_cached}")

    rng = np.random.default_rng(0)
    free = np.argwhere(wmap.free & (wmap.islands == 0))
    pick = lambda k: wmap.grid_to_world(free[rng.integers(len(free), size=k)][:, ::-1])
    goals = pick(n_agents)
    phi = np.ma.MaskedArray(np.hypot(*(wmap.grid_to_world(np.stack(np.meshgrid(
        np.arange(wmap.shape[1]), np.arange(wmap.shape[0])), -1)) - goals[0]).transpose(2, 0, 1)) - 0.05,
        ~wmap.free)
    t_base = timeit(lambda: skfmm.distance(phi, dx=wmap.resolution), repeats)
    print(f"goal field (baseline: bare skfmm.distance on the full grid {t_base * 1e3:.1f} ms{cpu()})")
    gi = iter(range(10 ** 6))
    for cost in ("geodesic", "clearance"):
        t = timeit(lambda: GoalField.compute(wmap, goals[next(gi) % n_agents], cost), repeats)
        print(f"  {cost:9s} field                       {t * 1e3:8.1f} ms{cpu()}  ({t / t_base:.2f} x baseline)"
              f"  goal <= 30 ms: {'yes' if t <= 0.030 else 'no'}")
    from navol.nav.goal_field import descent_directions

    f0 = GoalField.compute(wmap, goals[0])
    t = timeit(lambda: descent_directions(f0.values), repeats)
    print(f"  descent codes of a field (once per field, on first query) {t * 1e3:5.1f} ms{cpu()}")
    bench_query(wmap, goals, pick, rng, repeats, n_agents)


def bench_query(wmap, goals, pick, rng, repeats: int, n_agents: int) -> None:
    """Expert.query for n_agents agents with distinct fields, both costs."""
    for cost in ("geodesic", "clearance"):
        ex = Expert(ExpertConfig(cost=cost))
        spare_goals = pick(n_agents)
        pool = [ex.field(wmap, g) for g in np.concatenate([goals, spare_goals])]
        fields = pool[:n_agents]
        cur_goals = goals.copy()
        poses = np.concatenate([pick(n_agents), rng.uniform(-math.pi, math.pi, (n_agents, 1))], 1)
        t0, c0 = time.perf_counter(), time.process_time()
        ex.query(poses, cur_goals, fields, wmap)
        t_first, c_first = time.perf_counter() - t0, time.process_time() - c0
        t = timeit(lambda: ex.query(poses, cur_goals, fields, wmap), repeats)
        c_q = cpu()
        lab = ex.query(poses, cur_goals, fields, wmap)
        step = iter(range(10 ** 6))

        def one_reset():  # one env starts a new episode per call, as in a running simulator
            k = next(step)
            i = k % n_agents
            fields[i] = pool[(n_agents + k) % len(pool)]
            cur_goals[i] = fields[i].requested_goal
            ex.query(poses, cur_goals, fields, wmap)

        t_reset = timeit(one_reset, repeats)
        print(f"Expert.query, {n_agents} agents, {cost:9s}   {t * 1e3:8.1f} ms{c_q}  (first call incl. bank fill "
              f"{t_first * 1e3:.0f} ms, cpu {c_first * 1e3:.0f} ms; with one new field per call {t_reset * 1e3:.1f} ms; valid "
              f"{lab.valid.mean() * 100:.1f} %)  goal <= 50 ms: {'yes' if t <= 0.050 else 'no'}")


# ----------------------------------------------------------- exact reference
def _clip_slab(tri: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a 3D triangle (3, 3) to lo <= z <= hi; (M, 3) polygon."""
    poly = list(tri)
    for bound, keep_above in ((lo, True), (hi, False)):
        out = []
        for a, b in zip(poly, poly[1:] + poly[:1]):
            ina = a[2] >= bound if keep_above else a[2] <= bound
            inb = b[2] >= bound if keep_above else b[2] <= bound
            if ina:
                out.append(a)
            if ina != inb:
                t = (bound - a[2]) / (b[2] - a[2])
                out.append(a + t * (b - a))
        poly = out
        if not poly:
            break
    return np.array(poly).reshape(-1, 3)


def reference_free_space(scene, level: int, radius: float, height: float, cfg: WalkableMapConfig):
    """Free space as a shapely geometry, straight from the mesh (no ray casting, no grid)."""
    import shapely

    lv = scene.levels[level]
    faces = scene.faces if len(scene.levels) == 1 else scene.faces[scene.face_level == level]
    tris = scene.vertices[faces].astype(np.float64)
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    nz = n[:, 2] / np.maximum(np.linalg.norm(n, axis=1), 1e-12)
    z = tris[:, :, 2]
    floor_tri = (nz >= math.cos(math.radians(cfg.max_slope_deg))) & (np.abs(z - lv.floor_z).max(1) <= cfg.max_step_height)
    floor = shapely.union_all([shapely.Polygon(t[:, :2]) for t in tris[floor_tri]]).buffer(0)
    lo, hi = lv.floor_z + cfg.max_step_height, lv.floor_z + height
    parts = []
    for t in tris[(z.max(1) > lo) & (z.min(1) < hi)]:
        p = _clip_slab(list(t), lo, hi)
        if len(p):
            parts.append(shapely.convex_hull(shapely.MultiPoint(p[:, :2])))
    obstacles = shapely.union_all(parts)
    free = floor.buffer(-radius, quad_segs=8).difference(obstacles.buffer(radius, quad_segs=8))
    return shapely.make_valid(free)


class VisibilityGraph:
    """Reduced visibility graph of a free-space geometry: reflex vertices, bitangent edges."""

    def __init__(self, free):
        import networkx as nx
        import shapely
        from shapely.geometry.polygon import orient

        self.free = free
        self.cover = free.buffer(1e-6)
        shapely.prepare(self.cover)
        polys = [orient(p, 1.0) for p in getattr(free, "geoms", [free]) if p.geom_type == "Polygon"]
        pts, prev, nxt = [], [], []
        for p in polys:
            for ring in [p.exterior, *p.interiors]:
                c = np.asarray(ring.coords)[:-1]
                if len(c) < 3:
                    continue
                a, b = np.roll(c, 1, 0), np.roll(c, -1, 0)
                cross = (c[:, 0] - a[:, 0]) * (b[:, 1] - c[:, 1]) - (c[:, 1] - a[:, 1]) * (b[:, 0] - c[:, 0])
                reflex = cross < -1e-12  # free space on the left: a right turn is a reflex corner of free space
                pts.append(c[reflex])
                prev.append(a[reflex])
                nxt.append(b[reflex])
        self.v = np.concatenate(pts)
        self.prev = np.concatenate(prev)
        self.next = np.concatenate(nxt)
        self.graph = nx.Graph()
        self.graph.add_nodes_from(range(len(self.v)))
        self._edges()

    @staticmethod
    def _side(o, d, p):
        return np.sign((d[..., 0]) * (p[..., 1] - o[..., 1]) - (d[..., 1]) * (p[..., 0] - o[..., 0]))

    def _tangent(self, i: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The line from vertex i toward target does not enter the obstacle at i."""
        o = self.v[i]
        d = target - o
        sp = self._side(o, d, self.prev[i])
        sn = self._side(o, d, self.next[i])
        return (sp * sn >= 0)

    def _edges(self) -> None:
        import shapely

        n = len(self.v)
        ii, jj = np.triu_indices(n, 1)
        ok = self._tangent(ii, self.v[jj]) & self._tangent(jj, self.v[ii])
        ii, jj = ii[ok], jj[ok]
        lines = shapely.linestrings(np.stack([self.v[ii], self.v[jj]], 1))
        vis = shapely.covers(self.cover, lines)
        w = np.hypot(*(self.v[ii] - self.v[jj]).T)
        self.graph.add_weighted_edges_from(zip(ii[vis].tolist(), jj[vis].tolist(), w[vis].tolist()))

    def covers_point(self, p) -> bool:
        import shapely

        return bool(shapely.covers(self.free, shapely.Point(p)))

    def shortest(self, s: np.ndarray, g: np.ndarray) -> float:
        """Exact shortest-path length [m] from s to g (inf if none)."""
        import networkx as nx
        import shapely

        if shapely.covers(self.cover, shapely.LineString([s, g])):
            return float(np.hypot(*(g - s)))
        gr = self.graph.copy()
        idx = np.arange(len(self.v))
        for name, p in (("s", s), ("g", g)):
            ok = self._tangent(idx, p)
            cand = idx[ok]
            lines = shapely.linestrings(np.stack([np.broadcast_to(p, (len(cand), 2)), self.v[cand]], 1))
            vis = cand[shapely.covers(self.cover, lines)]
            gr.add_weighted_edges_from((name, int(k), float(np.hypot(*(self.v[k] - p)))) for k in vis)
        try:
            return float(nx.dijkstra_path_length(gr, "s", "g"))
        except (nx.NetworkXNoPath, nx.NodeNotFound):
            return math.inf


def bench_optimality(styles, seeds: int, pairs: int) -> bool:
    from navol.scenes.procedural import ProceduralConfig, generate_scene

    cfg = WalkableMapConfig()
    smp = EpisodeSamplerConfig(min_geodesic=2.0, max_geodesic=40.0, min_keypoints=2, starts_per_goal=16)
    all_ok = True
    print(f"path optimality vs exact visibility-graph reference (radius {RADIUS} m, height {HEIGHT} m)")
    for style in styles:
        ratios, fast_ratios, fmm_ratios, corners = [], [], [], []
        t_ref = 0.0
        for seed in range(seeds):
            scene = generate_scene(ProceduralConfig(style=style, seed=seed))
            wmap = WalkableMap.build(scene, 0, RADIUS, HEIGHT, cfg)
            t0 = time.perf_counter()
            vg = VisibilityGraph(reference_free_space(scene, 0, RADIUS, HEIGHT, cfg))
            t_ref += time.perf_counter() - t0
            eps = EpisodeSampler(smp).sample(wmap, np.random.default_rng(100 + seed), 2 * pairs)
            used = 0
            for e in eps:
                s, g = e.start[:2], e.goal
                if not (vg.covers_point(s) and vg.covers_point(g)):
                    continue  # a point the grid calls free but the exact inflation does not (boundary cells)
                exact = vg.shortest(s, g)
                if not math.isfinite(exact):
                    continue
                mine = geodesic_distance(wmap, s, g)
                field = GoalField.compute(wmap, g)
                fmm = float(field.distance_at(s[None])[0])
                fast, _ = raw_paths(wmap, field, s[None], 2 * exact + 1, ExpertConfig().los_step, exact=False)
                ratios.append(mine / exact)
                fast_ratios.append(float(polyline_lengths(fast)[0]) / exact)
                fmm_ratios.append(fmm / exact)
                corners.append(e.num_keypoints - 2)
                used += 1
                if used >= pairs:
                    break
        r = np.array(ratios)
        f = np.array(fmm_ratios)
        fr = np.array(fast_ratios)
        ok = len(r) >= 20 and abs(np.median(r) - 1) <= 0.01 and np.abs(r - 1).max() <= 0.03
        all_ok &= ok
        q = np.percentile(r, [0, 5, 50, 95, 100])
        print(f"  {style:9s} n={len(r):3d}  keypoint path (exact pull) / exact: min {q[0]:.4f}  p5 {q[1]:.4f}  "
              f"median {q[2]:.4f}  p95 {q[3]:.4f}  max {q[4]:.4f}  goal met: {'yes' if ok else 'no'}")
        print(f"  {'':9s}        fast pull (Expert default) / exact: median {np.median(fr):.4f}  max {fr.max():.4f};"
              f"  FMM value / exact: median {np.median(f):.4f}  max {f.max():.4f};  corners median "
              f"{int(np.median(corners))};  reference build {t_ref / seeds:.1f} s/scene")
    return all_ok


def bench_closed_loop(episodes: int, num_envs: int = 8, max_steps: int = 20000) -> None:
    """The expert driven in closed loop (NavEnv + MPC + diff-drive robot,
    rendering off) on procedural scenes, per planning cost: success rate and SPL."""
    from navol.scenes.procedural import ProceduralConfig, generate_scene
    from navol.sim.agent import ExpertAgent
    from navol.sim.env import NavEnv, NavEnvConfig

    scenes = [generate_scene(ProceduralConfig(style=st, seed=s)) for st in ("home", "office", "cluttered")
              for s in (0, 1)]
    print(f"closed loop: expert-driven NavEnv, {num_envs} envs, {len(scenes)} scenes, {episodes} episodes per cost")
    for cost in ("geodesic", "clearance"):
        env = NavEnv.from_scenes(scenes, NavEnvConfig(num_envs=num_envs, render=False,
                                                      expert=ExpertConfig(cost=cost)))
        agent = ExpertAgent(env)
        obs = env.reset(seed=0)
        succ, spls, coll, t0, steps = [], [], [], time.perf_counter(), 0
        while len(succ) < episodes and steps < max_steps:
            obs, _, term, trunc, info = env.step(agent.act(obs))
            steps += 1
            done = np.flatnonzero(term | trunc)
            succ += info["episode"]["success"][done].tolist()
            spls += info["episode"]["spl"][done].tolist()
            coll += info["episode"]["collisions"][done].tolist()
        sr = 100 * np.mean(succ) if succ else float("nan")
        print(f"  {cost:9s} SR {sr:5.1f} %  SPL {np.mean(spls) if spls else float('nan'):.3f}  "
              f"episodes with a collision {100 * np.mean(np.array(coll) > 0) if coll else float('nan'):.1f} %  "
              f"({len(succ)} episodes, {steps} steps, {time.perf_counter() - t0:.0f} s)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=15, help="pairs per scene")
    ap.add_argument("--seeds", type=int, default=2, help="scenes per style")
    ap.add_argument("--repeats", type=int, default=9, help="timing repeats (median)")
    ap.add_argument("--skip-speed", action="store_true")
    ap.add_argument("--skip-optimality", action="store_true")
    ap.add_argument("--closed-loop", type=int, default=0, metavar="EPISODES",
                    help="also drive the expert in NavEnv for this many episodes per cost (needs navol.sim)")
    args = ap.parse_args(argv)
    print(f"planner benchmark (python {sys.version.split()[0]}, numpy {np.__version__}); shared CPU: "
          f"absolute times are noisy, medians of {args.repeats} repeats")
    if not args.skip_speed:
        bench_speed(args.repeats)
    if not args.skip_optimality:
        from navol.scenes.procedural import STYLES

        bench_optimality(STYLES, args.seeds, args.pairs)
    if args.closed_loop:
        bench_closed_loop(args.closed_loop)
    return 0


if __name__ == "__main__":
    sys.exit(main())
