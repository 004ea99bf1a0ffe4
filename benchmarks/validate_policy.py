"""Closed-loop validation of checkpoints on fixed *training-pool* episodes (model selection).

    python benchmarks/validate_policy.py CKPT [CKPT ...] --envs 64 --out results/cpu-small-v1/validation.json

Runs ``navol.train.diagnostics.closed_loop_validation`` (one episode per env, the same
episodes for every checkpoint: env reset seed ``--seed``) in the scene pool and env of
the cpu-small recipe (``benchmarks/recipe_cpu_small_v1.py``: 40 procedural training
scenes, the first 8 of the schedule, randomised cameras and agents, time cap
``--max-time``). The benchmark's held-out scenes are never touched, so choosing a
checkpoint on these numbers is not tuning on the test set.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoints", nargs="+", help="checkpoint dirs; CKPT@key=value,... overrides inference "
                    "settings as `navol bench eval --agent policy:CKPT@...` does (e.g. @stay_radius=0)")
    ap.add_argument("--envs", type=int, default=64, help="validation episodes (one per env)")
    ap.add_argument("--seed", type=int, default=424243, help="env reset seed of the validation episodes")
    ap.add_argument("--max-time", type=float, default=60.0, help="episode time cap [s]")
    ap.add_argument("--samples", type=int, default=1, help="samples per step (1 = no ranking)")
    ap.add_argument("--embodiment", choices=("randomized", "fixed"), default="randomized",
                    help="randomised robot size and camera height/pitch (the recipe's data), or the defaults")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    import torch
    torch.set_num_threads(1)
    from navol.policy import load_checkpoint
    from navol.sim.env import NavEnv
    from navol.train.config import SceneSetConfig, online_preset
    from navol.train.diagnostics import DiagnosticsConfig, closed_loop_validation
    from navol.train.distributed import DistContext
    from navol.train.env_setup import env_negative_safety
    from navol.train.scene_rotation import SceneSchedule, generate_scenes

    cfg = online_preset("cpu-small")
    scenes_cfg = SceneSetConfig(num_scenes=40, rotate_every=4, scenes_per_build=8)
    term = dataclasses.replace(cfg.env.termination, max_time=args.max_time)
    fixed = args.embodiment == "fixed"
    rand = dataclasses.replace(cfg.env.randomize, yaw_offset_deg=90.0, **({"agent_size": False, "camera_height": False,
                                                                           "camera_pitch": False} if fixed else {}))
    env_cfg = dataclasses.replace(cfg.env, termination=term, randomize=rand)
    scenes = generate_scenes(SceneSchedule(scenes_cfg, DistContext(), cfg.seed).specs())
    make_env = lambda n: NavEnv.from_scenes(scenes, dataclasses.replace(env_cfg, num_envs=n))  # noqa: E731
    dcfg = DiagnosticsConfig(val_envs=args.envs, val_seed=args.seed, val_max_time=args.max_time,
                             val_samples=args.samples)
    out = {}
    from navol.bench.registry import inference_overrides
    for ck in args.checkpoints:
        path, _, opts = ck.partition("@")
        policy, _ = load_checkpoint(path)
        if opts:
            policy.cfg = dataclasses.replace(policy.cfg, inference=inference_overrides(policy.cfg.inference, opts))
        out[ck] = closed_loop_validation(policy, make_env, dcfg, env_negative_safety)
        logging.info("%s: %s", ck, out[ck])
    Path(args.out).write_text(json.dumps({"episodes": args.envs, "seed": args.seed, "max_time": args.max_time,
                                          "embodiment": args.embodiment, "results": out}, indent=2, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
