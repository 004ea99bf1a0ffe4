"""Compute accounting of an experiment: what every step of a stage cost, in core-minutes.

Each step of a stage leaves ``steps/<step>.json`` in the stage's results directory once it is
finished: its command, its wall seconds summed over the processes that ran it (a killed and
resumed run is charged for the killed process up to its last heartbeat), its CPU seconds (the
command's process and its children, every thread), and the cores it ran on. A step's charge is
its **CPU time** in core-minutes (plus that of killed attempts up to their last heartbeat), so an
arm pays for what it really ran, however loaded the machine was, and an arm that uses a dataset
pays for collecting it. Attempts are logged in ``steps/<step>.attempts.jsonl``: a start line, a
heartbeat line every ``HEARTBEAT_S`` seconds with the CPU seconds the command's process tree has
used so far (``cpu_s``), then an end line. A killed attempt whose heartbeats carry no CPU time
(logged before they did, or where /proc is not readable) is charged its wall time instead.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from navol.atomic import write_atomic
from navol.errors import InputError
from navol.jsonfile import read_json

__all__ = ["StepRecord", "step_record", "write_step_record", "log_attempt", "unfinished_seconds", "unfinished_charge",
           "finished_seconds", "has_attempts", "charge", "charged_minutes", "stage_charged_minutes", "HEARTBEAT_S"]

#: seconds between the heartbeat lines of a running attempt (a killed attempt is charged up to its last)
HEARTBEAT_S = 30.0

StepRecord = dict


def _steps(stage_dir: Path) -> Path:
    return Path(stage_dir) / "steps"


def step_record(stage_dir: Path, step: str) -> StepRecord | None:
    """The finished step's record, or None while it is not finished."""
    p = _steps(stage_dir) / f"{step}.json"
    return read_json(p, InputError, "step record") if p.is_file() else None


def log_attempt(stage_dir: Path, step: str, event: str, **fields) -> None:
    """Append an attempt event ('start', 'beat' or 'end', with wall/cpu seconds at 'end')."""
    p = _steps(stage_dir) / f"{step}.attempts.jsonl"
    p.parent.mkdir(parents=True, exist_ok=True)
    with open(p, "a") as fh:
        fh.write(json.dumps({"event": event, "time": time.time(), **fields}) + "\n")


def _attempts(stage_dir: Path, step: str) -> list[dict]:
    p = _steps(stage_dir) / f"{step}.attempts.jsonl"
    if not p.is_file():
        return []
    return [json.loads(x) for x in p.read_text().splitlines() if x.strip()]


def _unfinished(stage_dir: Path, step: str) -> dict[str, float]:
    """Wall and charged seconds of the attempts that never ended (killed with the runner), each up to
    its last heartbeat: ``kept_*`` where a later attempt continued its work (a resumed run),
    ``lost_*`` where an 'abandon' event says its output was gone and the step started over. The
    charge of an attempt is the CPU time of its last heartbeat, or its wall time when that has none."""
    acc = {"kept_wall": 0.0, "kept_charge": 0.0, "lost_wall": 0.0, "lost_charge": 0.0}
    start = last = cpu = None

    def close():
        acc["kept_wall"] += last - start
        acc["kept_charge"] += cpu if cpu is not None else last - start

    for ev in _attempts(stage_dir, step):
        if ev["event"] in ("start", "abandon") and start is not None:
            close()
            start = None
        if ev["event"] == "abandon":
            for k in ("wall", "charge"):
                acc[f"lost_{k}"], acc[f"kept_{k}"] = acc[f"lost_{k}"] + acc[f"kept_{k}"], 0.0
        elif ev["event"] == "start":
            start = last = ev["time"]
            cpu = None
        elif ev["event"] == "beat" and start is not None:
            last = ev["time"]
            cpu = float(ev["cpu_s"]) if ev.get("cpu_s") is not None else cpu
        elif ev["event"] == "end":
            start = None
    if start is not None:
        close()
    return acc


def unfinished_seconds(stage_dir: Path, step: str) -> tuple[float, float]:
    """(kept, lost) wall seconds of attempts that never ended (see :func:`_unfinished`)."""
    acc = _unfinished(stage_dir, step)
    return acc["kept_wall"], acc["lost_wall"]


def unfinished_charge(stage_dir: Path, step: str) -> tuple[float, float]:
    """(kept, lost) charged seconds of attempts that never ended: CPU seconds up to the last heartbeat
    (wall seconds for an attempt whose heartbeats carry none)."""
    acc = _unfinished(stage_dir, step)
    return acc["kept_charge"], acc["lost_charge"]


def finished_seconds(stage_dir: Path, step: str) -> tuple[float, float]:
    """(wall, cpu) seconds of the attempts that ended (successfully or not) since the last 'abandon'."""
    wall = cpu = 0.0
    for ev in _attempts(stage_dir, step):
        if ev["event"] == "abandon":
            wall = cpu = 0.0
        elif ev["event"] == "end":
            wall += float(ev.get("wall_s", 0.0))
            cpu += float(ev.get("cpu_s", 0.0))
    return wall, cpu


def has_attempts(stage_dir: Path, step: str) -> bool:
    return bool(_attempts(stage_dir, step))


def write_step_record(stage_dir: Path, step: str, argv: list[str], cores: int, wall_s: float, cpu_s: float,
                      extra: dict | None = None) -> StepRecord:
    rec = {"step": step, "command": "navol " + " ".join(argv), "cores": int(cores), "wall_s": round(wall_s, 1),
           "cpu_s": round(cpu_s, 1), **(extra or {})}
    rec["core_minutes"] = round(charge(rec), 2)
    write_atomic(_steps(stage_dir) / f"{step}.json", json.dumps(rec, indent=2) + "\n")
    return rec


def charge(rec: StepRecord) -> float:
    """Core-minutes a step record is charged: its CPU time plus ``killed_attempt_s``, the charge of
    its killed attempts (:func:`unfinished_charge`)."""
    if float(rec.get("cpu_s", 0.0)) > 0:
        return (float(rec["cpu_s"]) + float(rec.get("killed_attempt_s", 0.0))) / 60.0
    return float(rec["wall_s"]) * int(rec.get("cores", 1)) / 60.0


def charged_minutes(records: list[StepRecord]) -> float:
    """Core-minutes charged for ``records`` (their sum, :func:`charge`)."""
    return float(sum(charge(r) for r in records))


def stage_charged_minutes(stage_dir: Path) -> float:
    """Core-minutes charged to a stage so far (its finished steps)."""
    d = _steps(stage_dir)
    if not d.is_dir():
        return 0.0
    return charged_minutes([read_json(p, InputError, "step record") for p in sorted(d.glob("*.json"))])
