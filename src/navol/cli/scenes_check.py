"""``navol scenes check``: is a scene usable for navigation at a given agent size?

    navol scenes check SCENE [--radius 0.2] [--height 1.0] [--level all] [--episodes 3] [--json]

For every level (or the one named): walkable and free area, islands and the
largest island, and whether the expert's episode sampler finds ``--episodes``
start-goal pairs with its default constraints (geodesic >= 2 m, >= 5 keypoints;
override with ``--sampler.*``). A level is usable when the largest island has at
least ``--min-area`` m^2 and those pairs are found. Exit code 0 when every
checked level is usable, 1 otherwise. SCENE is a scene file or
``procedural:STYLE:SEED``. Every unusable level names its cause: no floor found,
floor area too small, too little headroom, walkable area too small for the agent
radius, too small for the pair constraints (longest geodesic < min_geodesic), or
the sampler's own failure.
"""

from __future__ import annotations

import argparse
import json
import logging

from navol.cli.argtypes import nonneg_float, nonneg_int, positive_float
from navol.config import add_config_args, apply_overrides

logger = logging.getLogger(__name__)


#: Causes of an unusable level, in the order they are tested (the JSON ``cause`` field).
CAUSES = ("no_floor", "floor_area", "headroom", "agent_radius", "pair_constraints", "sampler")


def _cause(wmap, min_area: float, sampler_cfg) -> tuple[str, str] | None:
    """(cause, message) of the first size problem of a built map, or None when it is big enough."""
    from navol.nav.sampler import island_span

    cell = wmap.resolution ** 2
    floor = float(wmap.floor_ok.sum()) * cell
    walk = float(wmap.walkable.sum()) * cell
    largest = float(wmap.island_areas().max()) if wmap.num_islands else 0.0
    if floor < min_area:
        return "floor_area", (f"floor area too small: {floor:.1f} m^2 of floor surface near z = {wmap.floor_z:g} m "
                              f"< {min_area:g} m^2 (wrong floor height, or a partial floor)")
    if walk < min_area:
        return "headroom", (f"too little headroom: {floor:.1f} m^2 of floor, but only {walk:.1f} m^2 with "
                            f"{wmap.agent_height:g} m clear above it (a ceiling or overhang lower than the agent)")
    if largest < min_area:
        return "agent_radius", (f"walkable area too small for agent radius {wmap.agent_radius:g} m: largest island "
                                f"{largest:.1f} m^2 < {min_area:g} m^2 ({walk:.1f} m^2 walkable, "
                                f"{wmap.free_area():.1f} m^2 free in {wmap.num_islands} islands)")
    span = island_span(wmap)
    if span < sampler_cfg.min_geodesic:
        return "pair_constraints", (f"too small for the pair constraints: the longest geodesic on one island is "
                                    f"{span:.2f} m < min_geodesic {sampler_cfg.min_geodesic:g} m")
    return None


def check_level(scene, level, radius: float, height: float, episodes: int, min_area: float, seed: int,
                map_cfg, sampler_cfg) -> dict:
    """JSON-able usability report of one level; an unusable one has ``cause`` (one of
    :data:`CAUSES`) and ``problem`` (what was measured against what)."""
    import numpy as np

    from navol.errors import PlanningError, SceneError
    from navol.nav import EpisodeSampler, WalkableMap

    try:
        wmap = WalkableMap.build(scene, level, radius, height, map_cfg)
    except SceneError as e:
        return {"level": str(level), "usable": False, "cause": "no_floor", "problem": f"no floor found: {e.problem}"}
    report = wmap.summary()
    report["level"] = str(level)
    report["floor_z"] = wmap.floor_z
    report["floor_area_m2"] = round(float(wmap.floor_ok.sum()) * wmap.resolution ** 2, 3)
    found = 0
    bad = _cause(wmap, min_area, sampler_cfg)
    if bad is None and episodes > 0:
        try:
            found = len(EpisodeSampler(sampler_cfg).sample(wmap, np.random.default_rng(seed), episodes))
        except PlanningError as e:
            bad = ("sampler", f"start-goal pairs not found: {e}")
    report["episodes_found"] = found
    report["usable"] = bad is None
    if bad is not None:
        report["cause"], report["problem"] = bad
    return report


def cmd_check(args: argparse.Namespace) -> int:
    """Check every (or one) level of a scene; print the reports."""
    from navol.cli.plan import level_arg, load_scene_arg
    from navol.nav import EpisodeSamplerConfig, WalkableMapConfig

    scene = load_scene_arg(args.scene)
    over = {k[4:]: v for k, v in vars(args).items() if k.startswith("cfg:")}
    map_cfg = apply_overrides(WalkableMapConfig(), {k[4:]: v for k, v in over.items() if k.startswith("map.")})
    smp_cfg = apply_overrides(EpisodeSamplerConfig(),
                              {k[8:]: v for k, v in over.items() if k.startswith("sampler.")})
    levels = range(len(scene.levels)) if args.level == "all" else [scene.level_index(level_arg(args.level))]
    reports = [check_level(scene, i, args.radius, args.height, args.episodes, args.min_area, args.seed,
                           map_cfg, smp_cfg) for i in levels]
    for r, i in zip(reports, levels):
        r["level"] = scene.levels[i].name
    ok = all(r["usable"] for r in reports)
    if args.json:
        print(json.dumps({"scene": args.scene, "radius": args.radius, "height": args.height, "usable": ok,
                          "levels": reports}, indent=2))
    else:
        print(f"{args.scene}: agent radius {args.radius} m, height {args.height} m")
        for r in reports:
            if "free_area_m2" in r:
                print(f"  level {r['level']} (floor z = {r['floor_z']:.3f} m): floor {r['floor_area_m2']:.1f} m^2, "
                      f"walkable {r['walkable_area_m2']:.1f} m^2, free {r['free_area_m2']:.1f} "
                      f"m^2, {r['islands']} islands (largest {r['largest_island_m2']:.1f} m^2), "
                      f"{r['episodes_found']} episodes found -> usable: {'yes' if r['usable'] else 'no'}")
            else:
                print(f"  level {r['level']}: usable: no")
            if r.get("problem"):
                print(f"    cause ({r['cause']}): {r['problem']}")
        print(f"usable: {'yes' if ok else 'no'}")
    return 0 if ok else 1


def register(scenes_subparsers) -> None:
    """Add ``check`` to the ``navol scenes`` sub-verbs."""
    from navol.nav.sampler import EpisodeSamplerConfig
    from navol.nav.walkable import WalkableMapConfig

    p = scenes_subparsers.add_parser("check", help="walkable area, islands and usability at an agent size",
                                     description=__doc__.splitlines()[0])
    p.add_argument("scene", help="scene file or procedural:STYLE:SEED")
    p.add_argument("--radius", type=positive_float, default=0.2, help="agent radius [m]")
    p.add_argument("--height", type=positive_float, default=1.0, help="agent height [m]")
    p.add_argument("--level", default="all", help="level index or name, or 'all'")
    p.add_argument("--episodes", type=nonneg_int, default=3, help="start-goal pairs the sampler must find (0: skip)")
    p.add_argument("--min-area", type=nonneg_float, default=4.0, help="least area of the largest island [m^2]")
    p.add_argument("--seed", type=nonneg_int, default=0, help="seed of the sampling test")
    p.add_argument("--json", action="store_true", help="machine-readable JSON output")
    add_config_args(p, WalkableMapConfig, prefix="map.")
    add_config_args(p, EpisodeSamplerConfig, prefix="sampler.")
    p.set_defaults(func=cmd_check)
