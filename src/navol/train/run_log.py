"""What a training run logs as it goes: scalars (:class:`MetricsLogger`) and wall time per phase (:class:`PhaseTimer`).

Scalars named like ``train/loss`` go to TensorBoard (``<run>/tb/``), to
``<run>/metrics.jsonl`` (one JSON line per logged step, easy to plot without
TensorBoard) and, for the chosen keys, to the console log. Only rank 0 writes;
other ranks get a logger that does nothing. The phase timer's ``time/<phase>``
scalars are logged with the others.
"""

from __future__ import annotations

import contextlib
import json
import logging
import time
from collections.abc import Iterator
from pathlib import Path

logger = logging.getLogger(__name__)

__all__ = ["MetricsLogger", "PhaseTimer"]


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
