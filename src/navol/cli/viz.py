"""``navol viz``: pictures and videos of policy episodes.

``navol viz episode --checkpoint DIR --scene SCENE --episode EPISODE --out DIR`` runs
one episode in a single-env NavEnv and writes ``topdown.png`` (map, expert path,
executed path, start, goal, collisions), ``camera_{first,mid,last}.png`` (sampled
trajectories projected into the ego image, coloured by critic value),
``episode.mp4`` and ``episode.json``.

SCENE: ``STYLE:SEED[:SIZE]`` (procedural) or a ``.npz`` scene file. EPISODE:
``random`` (sampled with ``--seed``), ``SX,SY,YAW,GX,GY`` (world [m, rad]) or
``FILE.npy:INDEX`` (a NavOL (N, 7) or NavDP (N, 5) episode file). Every NavEnvConfig
field is a flag (``--camera.width 96``, ``--randomize.camera-pitch false``).
"""

from __future__ import annotations

import argparse
import logging

from navol.cli.argtypes import nonneg_int, positive_float, positive_int

log = logging.getLogger(__name__)


def register(subparsers) -> None:
    """Add ``navol viz`` and ``navol viz episode``."""
    from navol.config import add_config_args
    from navol.sim.env import NavEnvConfig

    p = subparsers.add_parser("viz", help="pictures and videos of policy episodes", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="viz_verb", metavar="VIZ_VERB")
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])
    e = sub.add_parser("episode", help="run one episode and write top-down map, camera overlays, mp4",
                       description=__doc__.splitlines()[2])
    e.add_argument("--checkpoint", required=True, help="policy checkpoint directory")
    e.add_argument("--scene", required=True, help="STYLE:SEED[:SIZE] or a .npz scene file")
    e.add_argument("--episode", default="random", help="random | SX,SY,YAW,GX,GY | FILE.npy:INDEX [random]")
    e.add_argument("--level", type=nonneg_int, default=0, help="scene level of a given episode [0]")
    e.add_argument("--out", required=True, help="output directory")
    e.add_argument("--seed", type=nonneg_int, default=0, help="env and sampling seed [0]")
    e.add_argument("--max-steps", type=positive_int, default=400, help="longest episode recorded [400]")
    e.add_argument("--samples", type=positive_int, default=None, help="trajectories sampled per step [checkpoint's]")
    e.add_argument("--sampler", choices=("ddpm", "ddim"), default=None, help="sampler [checkpoint's]")
    e.add_argument("--steps", type=positive_int, default=None, help="denoising steps [checkpoint's]")
    e.add_argument("--fps", type=positive_float, default=1 / 0.15, help="video frame rate [real time: 6.67]")
    e.add_argument("--scale", type=positive_int, default=4, help="camera image upscaling in the pictures [4]")
    e.add_argument("--no-video", action="store_true", help="skip the mp4")
    e.add_argument("--torch-threads", type=nonneg_int, default=1,
                   help="torch threads (1 is far faster on a shared CPU; 0 = torch's default) [1]")
    add_config_args(e, NavEnvConfig)
    e.set_defaults(func=cmd_episode)


def parse_episode(text: str, level: int):
    """``random`` -> None; ``SX,SY,YAW,GX,GY`` or ``FILE.npy:INDEX`` -> a FixedEpisode."""
    from navol.errors import InputError
    from navol.sim.env import FixedEpisode

    if text == "random":
        return None
    if ".npy:" in text:
        from navol.bench.episodes import load_episodes

        path, _, idx = text.rpartition(":")
        eps = load_episodes(path)
        try:
            i = int(idx)
            s, g, yaw = eps.start[i], eps.goal[i], eps.yaw[i]
        except (ValueError, IndexError):
            raise InputError(f"--episode: index {idx!r} not in 0..{len(eps) - 1} of {path}") from None
        return FixedEpisode(level, (float(s[0]), float(s[1]), float(yaw)), (float(g[0]), float(g[1])))
    try:
        sx, sy, yaw, gx, gy = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"--episode: expected random, SX,SY,YAW,GX,GY or FILE.npy:INDEX, got {text!r}") from None
    return FixedEpisode(level, (sx, sy, yaw), (gx, gy))


def cmd_episode(args: argparse.Namespace) -> int:
    """Record one episode and write its pictures; prints the result and the files."""
    import dataclasses
    import json

    import torch

    from navol.bench.build import parse_scene_arg
    from navol.config import config_from_args
    from navol.policy.checkpoint import load_checkpoint
    from navol.sim.env import NavEnv, NavEnvConfig
    from navol.viz.episode import record_episode, write_episode

    if args.torch_threads:
        torch.set_num_threads(args.torch_threads)
    cfg = dataclasses.replace(config_from_args(NavEnvConfig, args), num_envs=1, expert_labels=False)
    episode = parse_episode(args.episode, args.level)
    if episode is not None:
        cfg = dataclasses.replace(cfg, randomize=dataclasses.replace(cfg.randomize, start_goal=False))
    scene = parse_scene_arg(args.scene).load()
    env = NavEnv(scene, cfg, episodes=None if episode is None else [episode])
    policy, _ = load_checkpoint(args.checkpoint)
    policy.eval()
    overrides = {k: v for k, v in (("sampler", args.sampler), ("steps", args.steps)) if v is not None}
    rec = record_episode(env, policy, seed=args.seed, max_steps=args.max_steps, num_samples=args.samples,
                         **overrides)
    files = write_episode(rec, env.wmaps[0], args.out, fps=args.fps, scale=args.scale, video=not args.no_video,
                          meta={"checkpoint": str(args.checkpoint), "scene": args.scene, "episode": args.episode,
                                "seed": args.seed})
    print(json.dumps({"result": rec.result, "files": {k: str(v) for k, v in files.items()}}, indent=2, default=str))
    return 0
