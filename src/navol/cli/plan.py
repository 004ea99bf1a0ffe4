"""``navol plan``: plan one path with the privileged expert and draw it.

    navol plan SCENE --start X Y --goal X Y --out path.png [--level 0] [--radius 0.2] [--height 1.0]
               [--expert.cost geodesic] [--expert.postprocess.spline false] [--map.resolution 0.05] ...

SCENE is a scene file (``.npz`` or anything ``navol scenes import`` reads) or
``procedural:STYLE:SEED`` for a generated scene. The picture shows the map (free
space, walkable space too close to obstacles, obstacles), the raw keypoint path
(string-pulled shortest path) and the post-processed path; the figures are
printed to stdout.
"""

from __future__ import annotations

import argparse
import json
import logging
import math

from navol.cli.argtypes import finite_float, positive_float
from navol.config import add_config_args, apply_overrides

logger = logging.getLogger(__name__)


def load_scene_arg(spec: str):
    """A Scene from a file path or ``procedural:STYLE:SEED``."""
    from navol.errors import SceneError

    if spec.startswith("procedural:"):
        parts = spec.split(":")
        if len(parts) != 3 or not parts[2].isdigit():
            raise SceneError(spec, "procedural scenes are written procedural:STYLE:SEED, e.g. procedural:home:3")
        from navol.scenes.procedural import ProceduralConfig, generate_scene

        return generate_scene(ProceduralConfig(style=parts[1], seed=int(parts[2])))
    if spec.endswith(".npz"):
        from navol.scenes.scene import Scene

        return Scene.load(spec)
    from navol.scenes.loader import load_scene_any

    return load_scene_any(spec)


def level_arg(text: str) -> int | str:
    """A level given on the command line: an index if numeric, else a name."""
    return int(text) if str(text).lstrip("-").isdigit() else text


def _overrides(args: argparse.Namespace, prefix: str) -> dict[str, str]:
    return {k[4 + len(prefix):]: v for k, v in vars(args).items() if k.startswith("cfg:" + prefix)}


def cmd_plan(args: argparse.Namespace) -> int:
    """Plan start -> goal on one level, draw the result, print the figures."""
    import numpy as np

    from navol.nav import RAW, Expert, ExpertConfig, WalkableMap, WalkableMapConfig, geodesic_distance
    from navol.nav.path import polyline_lengths

    scene = load_scene_arg(args.scene)
    map_cfg = apply_overrides(WalkableMapConfig(), _overrides(args, "map."))
    ex_cfg = apply_overrides(ExpertConfig(), _overrides(args, "expert."))
    wmap = WalkableMap.build(scene, level_arg(args.level), args.radius, args.height, map_cfg)
    expert = Expert(ex_cfg)
    start = np.array([[args.start[0], args.start[1], 0.0]])
    goal = np.array(args.goal, float)
    field = expert.field(wmap, goal)
    d = geodesic_distance(wmap, start[0, :2], goal, ex_cfg.goal_field)
    num = int(math.ceil(1.3 * d / ex_cfg.spacing)) + 4 if np.isfinite(d) else ex_cfg.num_waypoints
    plan = expert.plan(start, [field], wmap, num_waypoints=num)
    raw_plan = expert.plan(start, [field], wmap, num_waypoints=num, postprocess=RAW)
    raw = plan.raw
    n_raw = int(raw.count[0])
    result = {
        "scene": wmap.name, "valid": bool(plan.ok[0]), "reason": plan.reason[0], "cost": field.cost,
        "geodesic_m": round(d, 3) if np.isfinite(d) else None,
        "raw_length_m": round(float(polyline_lengths(raw)[0]), 3), "raw_keypoints": n_raw,
        "corners": int(raw.corners(0.3)[0]),
        "processed_min_clearance_m": round(float(wmap.clearance_at(plan.xy[0]).min()), 3),
        "raw_min_clearance_m": round(float(wmap.clearance_at(raw_plan.xy[0]).min()), 3),
        "out": args.out,
    }
    _draw(wmap, raw.points[0, :n_raw], plan.xy[0], start[0, :2], field.goal, args.out, result)
    print(json.dumps(result, indent=2))
    return 0 if plan.ok[0] else 1


def _draw(wmap, raw_pts, proc_pts, start, goal, out: str, info: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    img = np.ones(wmap.shape + (3,))
    img[~wmap.walkable] = (0.25, 0.25, 0.28)
    img[wmap.walkable & ~wmap.free] = (0.75, 0.75, 0.8)
    fig, ax = plt.subplots(figsize=(7, 7 * wmap.shape[0] / max(wmap.shape[1], 1) + 0.5))
    ax.imshow(img, origin="lower", extent=wmap.extent, interpolation="nearest")
    ax.plot(raw_pts[:, 0], raw_pts[:, 1], "-o", color="tab:red", ms=4, lw=1.2, label="raw keypoint path")
    ax.plot(proc_pts[:, 0], proc_pts[:, 1], ".-", color="tab:blue", ms=3, lw=1.0, label="processed path")
    ax.plot(*start, "g^", ms=10, label="start")
    ax.plot(*goal, "r*", ms=13, label="goal")
    ax.set_title(f"{info['scene']}  cost={info['cost']}  L={info['geodesic_m']} m  corners={info['corners']}",
                 fontsize=9)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


def register(subparsers) -> None:
    """Add the ``plan`` verb."""
    from navol.nav.expert import ExpertConfig
    from navol.nav.walkable import WalkableMapConfig

    p = subparsers.add_parser("plan", help="plan a path with the privileged expert and draw it (PNG)",
                              description=__doc__.splitlines()[0])
    p.add_argument("scene", help="scene file or procedural:STYLE:SEED")
    p.add_argument("--start", nargs=2, type=finite_float, required=True, metavar=("X", "Y"), help="start, world [m]")
    p.add_argument("--goal", nargs=2, type=finite_float, required=True, metavar=("X", "Y"), help="goal, world [m]")
    p.add_argument("--out", required=True, help="output picture (.png)")
    p.add_argument("--level", default="0", help="level index or name")
    p.add_argument("--radius", type=positive_float, default=0.2, help="agent radius [m]")
    p.add_argument("--height", type=positive_float, default=1.0, help="agent height [m]")
    add_config_args(p, ExpertConfig, prefix="expert.")
    add_config_args(p, WalkableMapConfig, prefix="map.")
    p.set_defaults(func=cmd_plan)
