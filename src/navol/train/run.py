"""A training run's directory, its metrics logger and its phase timer.

A run directory is ``<run_root>/<kind>-<preset>-s<seed>-<YYYYmmdd-HHMMSS>/`` and
holds ``config.json`` (the resolved config), ``checkpoints/`` (see
:mod:`navol.train.checkpoint`), ``tb/`` (TensorBoard event files) and
``metrics.jsonl`` (one JSON line per logged step, easy to plot without
TensorBoard). Only rank 0 writes; other ranks get a logger that does nothing.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from navol.config import dumps
from navol.atomic import write_atomic
from navol.errors import ConfigError

logger = logging.getLogger(__name__)

__all__ = ["create_run_dir", "run_name", "read_config", "truncate_metrics", "MetricsLogger", "PhaseTimer"]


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
    from navol.config import from_dict
    f = Path(path) / "config.json"
    if not f.is_file():
        raise ConfigError(f"{path}: not a run directory (config.json missing)")
    try:
        data = json.loads(f.read_text())
    except (ValueError, UnicodeDecodeError) as e:
        raise ConfigError(f"{f}: not valid JSON ({e})") from None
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


class MetricsLogger:
    """Scalars to TensorBoard (``tb/``), ``metrics.jsonl`` and the console; no-op if disabled."""

    def __init__(self, run_dir: Path | None, enabled: bool = True, console_keys: tuple[str, ...] = ()):
        self.enabled = enabled and run_dir is not None
        self.console_keys = console_keys
        self._tb = None
        self._jsonl = None
        if self.enabled:
            from torch.utils.tensorboard import SummaryWriter
            self._tb = SummaryWriter(log_dir=str(Path(run_dir) / "tb"))
            self._jsonl = open(Path(run_dir) / "metrics.jsonl", "a", buffering=1)

    def log(self, step: int, scalars: dict[str, float]) -> None:
        """Write ``scalars`` (names like ``train/loss``) at global ``step``."""
        if not self.enabled:
            return
        for k, v in scalars.items():
            self._tb.add_scalar(k, float(v), step)
        self._jsonl.write(json.dumps({"step": step, **{k: float(v) for k, v in scalars.items()}}) + "\n")
        shown = [f"{k.split('/')[-1]}={scalars[k]:.4g}" for k in self.console_keys if k in scalars]
        if shown:
            logger.info("step %d: %s", step, " ".join(shown))

    def flush(self) -> None:
        """Flush the TensorBoard writer and the JSONL file."""
        if self.enabled:
            self._tb.flush()
            self._jsonl.flush()

    def close(self) -> None:
        """Close the writers."""
        if self.enabled:
            self._tb.close()
            self._jsonl.close()
            self.enabled = False


class PhaseTimer:
    """Wall time per named phase; ``with timer("rollout"): ...`` accumulates seconds."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    @contextlib.contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - t0

    def pop(self) -> dict[str, float]:
        """The accumulated ``time/<phase>`` scalars, then reset."""
        out = {f"time/{k}": v for k, v in self.seconds.items()}
        self.seconds = {}
        return out
