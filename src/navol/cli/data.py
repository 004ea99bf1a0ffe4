"""``navol data``: expert datasets for offline pretraining.

Sub-verbs::

    navol data collect --out DIR [--preset cpu-small|paper] (+ every other CollectConfig field,
                       e.g. --num-envs 16 --num-steps 500 --scenes.num-scenes 10 --env.camera.width 64)
    navol data info DIR

The expert drives through the training scene pool with the same randomisation
as online training; the dataset is ``.npz`` shards plus ``manifest.json``.
"""

from __future__ import annotations

import argparse
import json

from navol.config import add_config_args, apply_overrides


def cmd_collect(args: argparse.Namespace) -> int:
    """Collect an expert dataset."""
    from navol.train.collect import collect_dataset
    from navol.train.config import collect_preset
    from navol.train.env_setup import env_factory, env_manifest
    from navol.train.scene_rotation import generate_scenes

    over = {k[4:]: v for k, v in vars(args).items() if k.startswith("cfg:")}
    cfg = apply_overrides(collect_preset(over.pop("preset", "cpu-small")), over)
    if cfg.torch_threads > 0:
        import torch
        torch.set_num_threads(cfg.torch_threads)
    path = collect_dataset(cfg, env_factory(cfg), args.out, env_manifest,
                           lambda specs: generate_scenes(specs, cfg.scenes.size, cfg.scenes.clutter), progress=not args.no_progress)
    m = json.loads(path.read_text())
    c = m["counts"]
    print(f"{args.out}: {c['samples']} samples in {c['shards']} shards, {c['episodes_finished']} finished "
          f"episodes (expert SR {c['expert_success_rate']:.3f}), {len(m['scenes'])} scenes, {m['seconds']:.1f} s")
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    """Print a dataset's manifest summary, once every shard is checked against it (the images memory-mapped:
    their headers are read, not their pixels)."""
    from navol.train.dataset import ExpertDataset
    ds = ExpertDataset(args.dir, mmap=True)
    m = ds.manifest
    print(json.dumps({"counts": m["counts"], "scenes": m["scenes"], "camera": m.get("camera"),
                      "fields": m["fields"]}, indent=1))
    return 0


def register(subparsers) -> None:
    """Add ``navol data collect`` and ``navol data info``."""
    from navol.train.config import CollectConfig

    p = subparsers.add_parser("data", help="expert datasets for offline pretraining", description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="data_verb", metavar="SUBVERB")
    c = sub.add_parser("collect", help="drive the expert through training scenes and write a dataset")
    c.add_argument("--out", required=True, help="new dataset directory")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_config_args(c, CollectConfig)
    c.set_defaults(func=cmd_collect)
    i = sub.add_parser("info", help="summary of a dataset's manifest")
    i.add_argument("dir")
    i.set_defaults(func=cmd_info)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])
