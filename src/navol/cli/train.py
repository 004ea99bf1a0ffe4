"""``navol train``: offline pretraining and the NavOL online imitation loop.

Sub-verbs::

    navol train online  [--preset cpu-small|paper] [--init scratch|CKPT] [--resume RUN_DIR]
                        [--run-name NAME] (+ every OnlineConfig field, e.g. --rho 1 --scenes.num-scenes 10)
    navol train offline --data DATASET [--preset ...] [--init scratch|CKPT] [--resume RUN_DIR]
                        (+ every OfflineConfig field)

Both run under torchrun unchanged (``torchrun --nproc_per_node=P -m navol.cli
train online ...``): DDP, rank 0 logs and
checkpoints. A run directory ``<run_root>/<kind>-<preset>-s<seed>-<time>``
holds config.json, checkpoints/, tb/ (TensorBoard) and metrics.jsonl. A new
run that fails before its first iteration (bad ``--init``, dataset, config)
(and logs nothing) leaves no run directory behind; ``--resume`` continues from the newest readable
checkpoint and drops the metrics rows the interrupted run logged after it.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import shutil
from pathlib import Path

from navol.config import add_config_args, apply_overrides

logger = logging.getLogger(__name__)


def _overrides(args: argparse.Namespace) -> dict[str, str]:
    return {k[4:]: v for k, v in vars(args).items() if k.startswith("cfg:")}


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--resume", metavar="RUN_DIR", default=None,
                   help="continue the run in RUN_DIR from its latest checkpoint (flags given override its config)")
    p.add_argument("--run-name", default=None, help="name of the new run directory under run_root")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def _resolve(args, kind: str, cls, preset_fn):
    """(config, run_dir or None, checkpoint or None) for a new or resumed run."""
    from navol.policy.checkpoint import load_checkpoint
    from navol.train.run_checkpoints import CheckpointManager
    from navol.train.run_dir import read_config
    if args.resume:
        run_dir = Path(args.resume)
        cfg = apply_overrides(read_config(run_dir, cls, kind), _overrides(args))
        return cfg, run_dir, CheckpointManager(run_dir / "checkpoints").latest_loadable(load_checkpoint)
    over = _overrides(args)
    return apply_overrides(preset_fn(over.pop("preset", "cpu-small")), over), None, None


def _threads(cfg) -> None:
    if cfg.torch_threads > 0:
        import torch
        torch.set_num_threads(cfg.torch_threads)


def _shared_run_dir(ctx, cfg, kind: str, run_dir, name, ckpt=None):
    """Rank 0 creates the run directory (unless resuming); every rank learns its path.

    When resuming, rank 0 drops the metrics rows logged after ``ckpt`` (all of them without one).
    """
    from navol.train.run_checkpoints import CheckpointManager
    from navol.train.run_dir import create_run_dir, truncate_metrics, write_config
    if ctx.is_main:
        if run_dir is None:
            run_dir = create_run_dir(cfg.run_root, kind, cfg, name=name)
        else:
            write_config(run_dir, kind, cfg)
            truncate_metrics(run_dir, CheckpointManager.iteration_of(ckpt) if ckpt is not None else 0)
    if ctx.distributed:
        import torch.distributed as dist
        box = [str(run_dir) if run_dir is not None else None]
        dist.broadcast_object_list(box, src=0)
        run_dir = Path(box[0])
    return Path(run_dir)


def _has_progress(run_dir: Path) -> bool:
    """True once a run directory holds a checkpoint or a logged metrics row."""
    metrics = run_dir / "metrics.jsonl"
    return any((run_dir / "checkpoints").glob("iter-*")) or (metrics.is_file() and metrics.stat().st_size > 0)


@contextlib.contextmanager
def _removed_on_failure(run_dir: Path, fresh: bool, is_main: bool):
    """Remove a run directory this command just created if the run fails before logging anything."""
    try:
        yield
    except BaseException:
        if fresh and is_main and run_dir.is_dir() and not _has_progress(run_dir):
            shutil.rmtree(run_dir, ignore_errors=True)
            logger.info("removed %s: the run failed before its first logged step", run_dir)
        raise


def cmd_online(args: argparse.Namespace) -> int:
    """Run (or resume) NavOL online imitation."""
    from navol.train.config import OnlineConfig, online_preset
    from navol.train.distributed import init_distributed, shutdown
    from navol.train.env_setup import env_factory
    from navol.train.policy_init import init_policy, seed_torch
    from navol.train.online import OnlineTrainer

    cfg, run_dir, ckpt = _resolve(args, "online", OnlineConfig, online_preset)
    _threads(cfg)
    ctx = init_distributed(cfg.device)
    try:
        init = str(ckpt) if ckpt is not None else cfg.init
        policy = init_policy(init, cfg.policy_preset, cfg.finetune_encoder, cfg.image_size, cfg.seed)
        seed_torch(cfg.seed)  # a resumed run restores the state saved with its checkpoint
        fresh = run_dir is None
        run_dir = _shared_run_dir(ctx, cfg, "online", run_dir, args.run_name, ckpt)
        with _removed_on_failure(run_dir, fresh, ctx.is_main):
            trainer = OnlineTrainer(cfg, policy, env_factory(cfg), ctx, run_dir, progress=not args.no_progress)
            if ckpt is not None:
                trainer.resume(ckpt)
            elif args.resume and ctx.is_main:
                logger.info("%s: no checkpoint yet, starting the run from iteration 0", run_dir)
            last = trainer.run()
        if ctx.is_main:
            shown = {k: round(v, 4) for k, v in last.items() if k.split("/")[0] in ("train", "rollout")}
            print(f"run {run_dir}: {trainer.iteration} iterations; " +
                  ", ".join(f"{k}={v}" for k, v in sorted(shown.items())))
    finally:
        shutdown(ctx)
    return 0


def cmd_offline(args: argparse.Namespace) -> int:
    """Pretrain a policy offline on a collected expert dataset."""
    from navol.errors import ConfigError
    from navol.train.config import OfflineConfig, offline_preset
    from navol.train.dataset import ExpertDataset
    from navol.train.distributed import init_distributed, shutdown
    from navol.train.policy_init import init_policy, seed_torch
    from navol.train.offline import OfflineTrainer

    cfg, run_dir, ckpt = _resolve(args, "offline", OfflineConfig, offline_preset)
    if not cfg.data:
        raise ConfigError("OfflineConfig.data: give the dataset directory with --data DIR")
    _threads(cfg)
    ctx = init_distributed(cfg.device)
    try:
        data = ExpertDataset.open(cfg.data, cfg.data_depth_dtype, cfg.data_mmap)
        init = str(ckpt) if ckpt is not None else cfg.init
        policy = init_policy(init, cfg.policy_preset, cfg.finetune_encoder, cfg.image_size, cfg.seed,
                             _aux_target(cfg, data, "rays"), _network(cfg), _aux_target(cfg, data, "ctg"))
        seed_torch(cfg.seed)  # a resumed run restores the state saved with its checkpoint
        fresh = run_dir is None
        run_dir = _shared_run_dir(ctx, cfg, "offline", run_dir, args.run_name, ckpt)
        with _removed_on_failure(run_dir, fresh, ctx.is_main):
            trainer = OfflineTrainer(cfg, policy, data, ctx, run_dir, progress=not args.no_progress)
            if ckpt is not None:
                trainer.resume(ckpt)
            last = trainer.run()
        if ctx.is_main:
            final = trainer.ckpt.latest() if trainer.ckpt else None
            print(f"run {run_dir}: {trainer.step_count} steps on {len(data)} samples; checkpoint {final}; " +
                  ", ".join(f"{k}={v:.4g}" for k, v in sorted(last.items())))
    finally:
        shutdown(ctx)
    return 0


def _network(cfg) -> dict[str, int]:
    """The network overrides of a policy built from scratch (frame memory, token patch), 0 = the preset's."""
    from navol.errors import ConfigError
    from navol.train.policy_init import NETWORK_OVERRIDES
    network = {name: getattr(cfg, name) for name in NETWORK_OVERRIDES}
    field = next((name for name, value in network.items() if value), None)
    if field is not None and cfg.init != "scratch":
        raise ConfigError(f"OfflineConfig.{field}: only for a policy built from scratch; a checkpoint "
                          f"({cfg.init}) keeps its own network")
    return network


def _aux_target(cfg, data, key: str):
    """The head config of a policy built from scratch with ``--aux-<key>``: the dataset's ``key`` target
    (``navol.train.dataset.AUX_TARGETS``: clearance rays, cost-to-go probes); None without the flag."""
    from navol.errors import ConfigError
    from navol.train.dataset import AUX_TARGETS
    what, flag = AUX_TARGETS[key].what, AUX_TARGETS[key].flag
    if not getattr(cfg, f"aux_{key}"):
        return None
    if cfg.init != "scratch":
        raise ConfigError(f"OfflineConfig.aux_{key}: only for a policy built from scratch; a checkpoint "
                          f"({cfg.init}) keeps its own head for {what}, or none")
    target = data.target_config(key)
    if target is None:  # the field is stored only when the collection had rays / bearings
        raise ConfigError(f"OfflineConfig.aux_{key}: {data.path} has no {what}; collect it with "
                          f"navol data collect {flag}")
    return target


def register(subparsers) -> None:
    """Add ``navol train online`` and ``navol train offline``."""
    from navol.train.config import OfflineConfig, OnlineConfig

    p = subparsers.add_parser("train", help="offline pretraining and online imitation (NavOL)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="train_verb", metavar="SUBVERB")
    on = sub.add_parser("online", help="NavOL online imitation: rollout + update iterations")
    _add_common(on)
    add_config_args(on, OnlineConfig)
    on.set_defaults(func=cmd_online)
    off = sub.add_parser("offline", help="NavDP-style offline pretraining on an expert dataset")
    _add_common(off)
    add_config_args(off, OfflineConfig)
    off.set_defaults(func=cmd_offline)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])
