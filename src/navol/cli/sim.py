"""``navol sim``: drive the batched simulator and look at what it renders.

    navol sim run --scenes procedural:home:0 procedural:office:1 --num-envs 64 --steps 200 --agent expert
    navol sim snapshot --scene procedural:home:0 --out snaps/ [--views 4] [--camera-preset anchor]

``run`` stacks the scenes into one compound asset, spreads the envs over their
levels, drives them with the expert (or the straight-line agent) and prints
env-steps/s and the finished episodes' success, SPL and collisions. ``snapshot``
saves RGB and depth PNGs of a few randomised views (depth colour-mapped for
people, plus 16-bit millimetre PNGs). Every ``NavEnvConfig`` field is a flag
(``--camera.width 128``, ``--renderer.backend warp``, ``--randomize.lighting false``).
"""

from __future__ import annotations

import argparse
import json
import time

from navol.cli.argtypes import nonneg_int, positive_int
from navol.config import add_config_args, config_from_args


def _env_config(args: argparse.Namespace):
    from navol.sim.env import NavEnvConfig

    return config_from_args(NavEnvConfig, args, NavEnvConfig.preset(args.preset))


def cmd_run(args: argparse.Namespace) -> int:
    """Drive N envs for --steps steps; print throughput and episode results."""
    import numpy as np

    from navol.cli.plan import load_scene_arg
    from navol.sim.agent import ExpertAgent, StraightLineAgent
    from navol.sim.env import NavEnv

    cfg = _env_config(args)
    scenes = [load_scene_arg(s) for s in args.scenes]
    t0 = time.perf_counter()
    env = NavEnv.from_scenes(scenes, cfg)
    env.reset(args.seed)
    t_reset = time.perf_counter() - t0
    agent = ExpertAgent(env) if args.agent == "expert" else StraightLineAgent()
    succ, spl, coll, reasons = [], [], [], {"arrive": 0, "stuck": 0, "timeout": 0}
    t0 = time.perf_counter()
    for _ in range(args.steps):
        _, _, term, trunc, info = env.step(agent.act(env.last_obs))
        ep = info["episode"]
        for e in np.flatnonzero(term | trunc):
            succ.append(bool(ep["success"][e]))
            spl.append(float(ep["spl"][e]))
            coll.append(int(ep["collisions"][e]))
            reasons[str(ep["reason"][e])] += 1
    dt = time.perf_counter() - t0
    result = {"envs": cfg.num_envs, "levels": len(env.scene.levels), "triangles": env.scene.num_triangles,
              "image": [cfg.camera.width, cfg.camera.height], "agent": args.agent, "steps": args.steps,
              "env_steps_per_s": round(cfg.num_envs * args.steps / dt, 1), "seconds": round(dt, 2),
              "build_and_reset_s": round(t_reset, 2), "episodes": len(succ),
              "success": round(float(np.mean(succ)), 3) if succ else None,
              "spl": round(float(np.mean(spl)), 3) if spl else None,
              "collisions_per_episode": round(float(np.mean(coll)), 2) if coll else None, "reasons": reasons}
    env.close()
    print(json.dumps(result, indent=2) if args.json else
          "\n".join(f"{k}: {v}" for k, v in result.items()))
    return 0


def cmd_snapshot(args: argparse.Namespace) -> int:
    """Render a few randomised views; write RGB, colour-mapped depth and 16-bit depth PNGs."""
    import dataclasses
    from pathlib import Path

    import numpy as np
    from PIL import Image

    from navol.cli.plan import load_scene_arg
    from navol.sim.camera import CameraConfig
    from navol.sim.env import NavEnv

    cfg = _env_config(args)
    if args.camera_preset:
        cam = CameraConfig.preset(args.camera_preset)
        cfg = dataclasses.replace(cfg, camera=dataclasses.replace(
            cam, mount_height=cfg.camera.mount_height, pitch_deg=cfg.camera.pitch_deg))
    cfg = dataclasses.replace(cfg, num_envs=args.views, expert_labels=False)
    env = NavEnv(load_scene_arg(args.scene), cfg)
    obs = env.reset(args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    import matplotlib

    cmap = matplotlib.colormaps["turbo"]
    files = []
    for k in range(args.views):
        d = obs["depth"][k]
        vis = (cmap(np.clip(d / cfg.renderer.max_depth, 0, 1))[..., :3] * 255).astype(np.uint8)
        vis[d == 0] = 0
        names = (f"view{k}_rgb.png", f"view{k}_depth.png", f"view{k}_depth_mm.png")
        Image.fromarray(obs["rgb"][k]).save(out / names[0])
        Image.fromarray(vis).save(out / names[1])
        Image.fromarray(np.clip(d * 1000.0, 0, 65535).astype(np.uint16)).save(out / names[2])
        files += names
        info = env.last_info
        print(f"view {k}: pose {np.round(info['pose'][k], 2).tolist()} camera height "
              f"{info['camera_height'][k]:.2f} m pitch {np.degrees(info['camera_pitch'][k]):.1f} deg; "
              f"depth valid {float((d > 0).mean()):.2f}, range [{d[d > 0].min() if (d > 0).any() else 0:.2f}, "
              f"{d.max():.2f}] m")
    env.close()
    print(f"wrote {len(files)} images to {out}")
    return 0


def register(subparsers) -> None:
    """Add ``navol sim run`` and ``navol sim snapshot``."""
    from navol.sim.env import NavEnvConfig

    p = subparsers.add_parser("sim", help="drive the batched simulator; snapshots of its cameras",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="sim_cmd", metavar="CMD", required=True)
    r = sub.add_parser("run", help="drive envs with the expert or straight-line agent; print steps/s")
    r.add_argument("--scenes", nargs="+", required=True,
                   help="scene files (.npz, meshes) or procedural:STYLE:SEED; stacked into one asset")
    r.add_argument("--steps", type=positive_int, default=200, help="env steps to run")
    r.add_argument("--agent", choices=["expert", "straight"], default="expert")
    r.add_argument("--seed", type=nonneg_int, default=0)
    r.add_argument("--preset", default="cpu-small", choices=["cpu-small", "paper"])
    r.add_argument("--json", action="store_true", help="print JSON")
    add_config_args(r, NavEnvConfig)
    r.set_defaults(func=cmd_run)
    s = sub.add_parser("snapshot", help="save RGB and depth PNGs of randomised views of a scene")
    s.add_argument("--scene", required=True, help="scene file or procedural:STYLE:SEED")
    s.add_argument("--out", required=True, help="output directory")
    s.add_argument("--views", type=positive_int, default=4, help="number of views (random start poses)")
    s.add_argument("--seed", type=nonneg_int, default=0)
    s.add_argument("--preset", default="cpu-small", choices=["cpu-small", "paper"])
    s.add_argument("--camera-preset", default="anchor",
                   help="camera resolution preset (anchor, cpu-64, cpu-96, cpu-128, paper-224; '' = flags)")
    add_config_args(s, NavEnvConfig)
    s.set_defaults(func=cmd_snapshot)
