"""A training run's resumable part, kept beside the stage's committed results.

A training stage's run directory lives in the scratch work directory, which a fresh clone (the next
session's machine) does not have. While the training step runs, the runner copies the run's newest
checkpoint (with its optimizer and RNG state, ``training_state/``), the checkpoint before it (model and
config only: what a snapshot evaluation reads) and the run's ``config.json`` and ``metrics.jsonl`` to
``<results>/<stage>/resume/``. Committed, that folder lets a fresh clone continue the run where the
copy was taken instead of starting it over: the runner puts it back as the run directory when the
run directory has no checkpoint. Once the stage is done it is removed (its final checkpoint is kept
in the stage's results as usual), or, while a snapshot evaluation of the stage is still to run, kept
without optimizer state for that evaluation (``StageRunner._settle_carry``).

A copy is written to a hidden sibling and swapped in whole (:func:`navol.atomic.replace_dir`), so a
kill during the copy leaves the previous copy intact.
"""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

from navol.atomic import replace_dir, temp_sibling
from navol.train.run_checkpoints import list_checkpoints

logger = logging.getLogger(__name__)

__all__ = ["CARRY", "save_carry", "restore_carry", "carry_iteration"]

#: the folder, inside a stage's results directory, that holds the copy
CARRY = "resume"

_RUN_FILES = ("config.json", "metrics.jsonl")


def carry_iteration(carry: Path) -> int | None:
    """The step of the newest checkpoint in ``carry`` (None when it holds none)."""
    found = list_checkpoints(Path(carry) / "checkpoints")
    return found[-1][0] if found else None


def save_carry(run: Path, carry: Path) -> bool:
    """Copy ``run``'s newest checkpoint (whole), the one before it (without ``training_state/``) and its
    config and metrics to ``carry``, unless ``carry`` already holds that newest checkpoint; True when copied.

    run: a training run directory (``config.json``, ``checkpoints/iter-NNNNNN/``); carry: the copy's folder.
    """
    run, carry = Path(run), Path(carry)
    cks = list_checkpoints(run / "checkpoints")  # read only: the trainer may be writing beside it
    if not cks or not (run / "config.json").is_file() or carry_iteration(carry) == cks[-1][0]:
        return False
    carry.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_sibling(carry)
    try:
        (tmp / "checkpoints").mkdir(parents=True)
        for i, (_, ck) in enumerate(cks[-2:][::-1]):
            ignore = None if i == 0 else shutil.ignore_patterns("training_state")
            shutil.copytree(ck, tmp / "checkpoints" / ck.name, ignore=ignore)
        for name in _RUN_FILES:
            if (run / name).is_file():
                shutil.copy(run / name, tmp / name)
        (tmp / "README").write_text(_readme(run, cks[-1][1].name))
        replace_dir(tmp, carry)
    except (FileNotFoundError, shutil.Error):  # the trainer pruned one while it was copied: the next beat
        shutil.rmtree(tmp, ignore_errors=True)
        return False
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    logger.info("kept %s of %s in %s", cks[-1][1].name, run, carry)
    return True


def restore_carry(carry: Path, run: Path) -> bool:
    """Put ``carry`` back as ``run`` when ``run`` has no checkpoint and ``carry`` has one; True when restored.

    Whatever ``run`` held (a run killed before its first checkpoint) is replaced.
    """
    carry, run = Path(carry), Path(run)
    if carry_iteration(carry) is None or any((run / "checkpoints").glob("iter-*")):
        return False
    run.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_sibling(run)
    shutil.copytree(carry, tmp, ignore=shutil.ignore_patterns("README"))
    replace_dir(tmp, run)
    logger.info("restored %s from %s (step %d)", run, carry, carry_iteration(carry))
    return True


def _readme(run: Path, newest: str) -> str:
    return json.dumps({"what": "a copy of a training run killed or still running, to resume it on a fresh clone",
                       "run": str(run), "newest": newest}, indent=2) + "\n"
