"""A training run's directory: its name, its ``config.json`` and resuming its metrics file.

A run directory is ``<run_root>/<kind>-<preset>-s<seed>-<YYYYmmdd-HHMMSS>/`` and
holds ``config.json`` (the resolved config), ``checkpoints/`` (see
:mod:`navol.train.run_checkpoints`), ``tb/`` (TensorBoard event files) and
``metrics.jsonl`` (one JSON line per logged step, easy to plot without
TensorBoard; written by :class:`navol.train.run_log.MetricsLogger`). Only rank 0 writes.
"""

from __future__ import annotations

import json
import logging
import os
import time
from pathlib import Path
from typing import Any

from navol.atomic import write_atomic
from navol.config import dumps, from_dict
from navol.errors import ConfigError
from navol.jsonfile import read_json

logger = logging.getLogger(__name__)

__all__ = ["create_run_dir", "run_name", "write_config", "read_config", "truncate_metrics"]


def run_name(kind: str, preset: str, seed: int, when: float | None = None) -> str:
    """``<kind>-<preset>-s<seed>-<UTC YYYYmmdd-HHMMSS>``."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime(when if when is not None else time.time()))
    return f"{kind}-{preset}-s{seed}-{stamp}"


def create_run_dir(root: str | os.PathLike, kind: str, cfg: Any, name: str | None = None) -> Path:
    """Create a fresh run directory under ``root`` and write ``config.json`` (the resolved cfg)."""
    base = Path(root) / (name or run_name(kind, getattr(cfg, "preset", "custom"), getattr(cfg, "seed", 0)))
    path, k = base, 1
    while path.exists():  # two runs started in the same second
        path = base.with_name(f"{base.name}-{k}")
        k += 1
    path.mkdir(parents=True)
    write_config(path, kind, cfg)
    return path


def write_config(path: Path, kind: str, cfg: Any) -> None:
    """Write ``{"kind": kind, "config": cfg}`` to ``path/config.json`` atomically."""
    write_atomic(path / "config.json",
                 json.dumps({"kind": kind, "config": json.loads(dumps(cfg))}, indent=2, sort_keys=True))


def read_config(path: str | os.PathLike, cls: type, kind: str) -> Any:
    """Load the config a run directory was started with (kind must match)."""
    f = Path(path) / "config.json"
    if not f.is_file():
        raise ConfigError(f"{path}: not a run directory (config.json missing)")
    data = read_json(f, ConfigError)
    if not isinstance(data, dict) or not isinstance(data.get("config"), dict):
        raise ConfigError(f"{f}: not a run config (expected {{\"kind\": ..., \"config\": {{...}}}})")
    if data.get("kind") != kind:
        raise ConfigError(f"{f}: a {data.get('kind')!r} run, not a {kind!r} run")
    try:
        return from_dict(cls, data["config"])
    except ConfigError as e:
        raise ConfigError(f"{f}: {e}") from None


def truncate_metrics(run_dir: str | os.PathLike, last_step: int) -> int:
    """Drop the ``metrics.jsonl`` rows logged after ``last_step``; returns how many were dropped.

    A run resumed from the checkpoint of step S repeats the steps after S that
    the interrupted run had already logged; without this the file would hold
    those steps twice. Unparseable lines (a line cut by a kill) are dropped too.
    The file is rewritten atomically.
    """
    f = Path(run_dir) / "metrics.jsonl"
    if not f.is_file():
        return 0
    kept, dropped = [], 0
    for line in f.read_text().splitlines():
        try:
            step = int(json.loads(line)["step"])
        except (ValueError, KeyError, TypeError):
            dropped += 1
            continue
        if step <= last_step:
            kept.append(line)
        else:
            dropped += 1
    if dropped:
        write_atomic(f, "".join(k + "\n" for k in kept))
        logger.info("%s: dropped %d rows logged after step %d (they are re-run)", f, dropped, last_step)
    return dropped
