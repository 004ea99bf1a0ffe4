"""Per-episode evaluation records and their CSV / JSON files.

One :class:`EpisodeRecord` per evaluated episode. :func:`score_episode` turns
the raw outcome of an episode (final pose and speed, executed path,
termination reason) into a record with the metrics of
:mod:`navol.bench.metrics`, so every agent is scored by the same code.

Files: CSV (one row per episode, fixed column order, no trajectories) and
JSON (``{"format_version", "agent", "benchmark", "meta", "records": [...]}``,
records carry the executed xy path for failure plots). Both round-trip
exactly (floats are written with ``repr``).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from navol.bench import metrics
from navol.bench.failures import FAILURE_MODES
from navol.bench.manifest import DIFFICULTIES
from navol.atomic import write_atomic
from navol.errors import InputError
from navol.jsonfile import read_json

__all__ = ["RECORDS_FORMAT_VERSION", "TERMINATIONS", "EpisodeRecord", "ResultSet", "score_episode",
           "write_records", "read_records", "CSV_COLUMNS"]

RECORDS_FORMAT_VERSION = 1
#: Termination reasons (as the simulator reports them); ``stuck`` is always a failure.
TERMINATIONS = ("arrive", "stuck", "timeout", "collision", "error")


@dataclass(frozen=True)
class EpisodeRecord:
    """The outcome of one benchmark episode.

    scene, episode_id: which episode; difficulty: ``easy|medium|hard``;
    keypoints: corners of the raw shortest path; start_x, start_y, goal_x,
    goal_y: episode start and goal [m], world frame; success: bool (see
    :func:`navol.bench.metrics.is_success`); spl: geodesic SPL (Anderson et
    al. 2018); spl_euclidean: the anchors' Euclidean SPL (labelled, not
    standard); geodesic_length: L [m]; euclidean_length: start-goal distance
    [m]; path_length: P [m] travelled; final_distance: planar distance to the
    goal at the end [m]; collisions: count of blocked moves; termination: one
    of :data:`TERMINATIONS`; steps: control steps taken; sim_time: simulated
    seconds; wall_time: wall-clock seconds spent on the episode (amortised
    over parallel envs; not compared by ``==``); failure: why a failed episode failed
    (:func:`navol.bench.failures.classify_failure`: pressed, oscillating, turning, stopped or
    timeout; "" for a success, and in files written before failures were classified);
    trajectory: executed (x, y) world path [m] (JSON only).
    """

    scene: str
    episode_id: int
    difficulty: str
    keypoints: int
    start_x: float
    start_y: float
    goal_x: float
    goal_y: float
    success: bool
    spl: float
    spl_euclidean: float
    geodesic_length: float
    euclidean_length: float
    path_length: float
    final_distance: float
    collisions: int
    termination: str
    steps: int
    sim_time: float
    wall_time: float = field(compare=False)
    failure: str = ""
    trajectory: tuple[tuple[float, float], ...] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        where = f"EpisodeRecord {self.scene}/{self.episode_id}"
        if self.termination not in TERMINATIONS:
            raise InputError(f"{where}: termination must be one of {TERMINATIONS}, got {self.termination!r}")
        if self.difficulty not in DIFFICULTIES:
            raise InputError(f"{where}: difficulty must be one of {DIFFICULTIES}, got {self.difficulty!r}")
        if not isinstance(self.success, (bool, np.bool_)):
            raise InputError(f"{where}: success must be True or False, got {self.success!r}")
        for name in _INT_FIELDS:
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 0:
                raise InputError(f"{where}: {name} must be an integer >= 0, got {v!r}")
        for name, lo, hi in _FLOAT_RANGES:
            v = getattr(self, name)
            ok = isinstance(v, (int, float, np.floating)) and not isinstance(v, bool) and np.isfinite(v)
            if not ok or (lo is not None and v < lo) or (hi is not None and v > hi):
                span = f"[{lo}, {hi}]" if hi is not None else (f">= {lo}" if lo is not None else "finite")
                raise InputError(f"{where}: {name} must be a finite number {span}, got {v!r}")
        if self.failure not in FAILURE_LABELS or (self.success and self.failure):
            raise InputError(f"{where}: failure must be one of {FAILURE_LABELS} (\"\" for a success), "
                             f"got {self.failure!r}")
        if not self.success and (self.spl > 0 or self.spl_euclidean > 0):
            raise InputError(f"{where}: a failed episode has SPL 0, got spl {self.spl!r}, "
                             f"spl_euclidean {self.spl_euclidean!r}")

    @property
    def key(self) -> tuple[str, int]:
        """``(scene, episode_id)``: how records of two agents are paired."""
        return (self.scene, self.episode_id)


_INT_FIELDS = ("episode_id", "keypoints", "collisions", "steps")
#: (field, lowest, highest) of every float field; None = unbounded (finite is always required).
_FLOAT_RANGES = (("start_x", None, None), ("start_y", None, None), ("goal_x", None, None), ("goal_y", None, None),
                 ("spl", 0.0, 1.0), ("spl_euclidean", 0.0, 1.0), ("geodesic_length", 0.0, None),
                 ("euclidean_length", 0.0, None), ("path_length", 0.0, None), ("final_distance", 0.0, None),
                 ("sim_time", 0.0, None), ("wall_time", 0.0, None))

#: CSV columns, in order (every field but the trajectory).
CSV_COLUMNS = tuple(f.name for f in dataclasses.fields(EpisodeRecord) if f.name != "trajectory")
_TYPES = {"episode_id": int, "keypoints": int, "collisions": int, "steps": int, "scene": str,
          "difficulty": str, "termination": str, "failure": str}
#: columns that files written by earlier versions lack, with the value they read as
_OPTIONAL = {"failure": ""}
#: the values of EpisodeRecord.failure
FAILURE_LABELS = ("", "timeout") + FAILURE_MODES


def score_episode(scene: str, episode_id: int, difficulty: str, keypoints: int, start_xy: np.ndarray,
                  goal_xy: np.ndarray, geodesic_length: float, path_xy: np.ndarray, final_speed: float,
                  termination: str, collisions: int, steps: int, sim_time: float, wall_time: float,
                  success_radius: float = metrics.DEFAULT_SUCCESS_RADIUS,
                  stop_speed: float = metrics.DEFAULT_STOP_SPEED, keep_trajectory: bool = True,
                  travelled_length: float | None = None) -> EpisodeRecord:
    """Score one finished episode with :mod:`navol.bench.metrics`.

    start_xy, goal_xy: (2,) world [m]; geodesic_length: L [m] from the
    manifest; path_xy: (T, 2) executed world positions [m], first = start,
    last = final; final_speed: planar speed at the end [m/s]; termination:
    the env's reason (``stuck`` is a failure); travelled_length: P [m] when
    the simulator measured it more finely than ``path_xy`` (sub-steps), else
    the polyline length of ``path_xy``. Returns an :class:`EpisodeRecord`.
    """
    path_xy = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
    start = np.asarray(start_xy, np.float64).reshape(1, 2)
    goal = np.asarray(goal_xy, np.float64).reshape(1, 2)
    final = path_xy[-1:] if len(path_xy) else start
    succ = metrics.is_success(final, goal, final_speed, stuck=termination == "stuck", radius=success_radius,
                              stop_speed=stop_speed)
    P = np.array([metrics.path_length(path_xy) if travelled_length is None else float(travelled_length)])
    L = np.array([float(geodesic_length)])
    traj = tuple((float(x), float(y)) for x, y in path_xy) if keep_trajectory else None
    return EpisodeRecord(
        scene=scene, episode_id=int(episode_id), difficulty=difficulty, keypoints=int(keypoints),
        start_x=float(start[0, 0]), start_y=float(start[0, 1]), goal_x=float(goal[0, 0]),
        goal_y=float(goal[0, 1]), success=bool(succ[0]), spl=float(metrics.spl(succ, L, P)[0]),
        spl_euclidean=float(metrics.euclidean_spl(succ, start, goal, P)[0]), geodesic_length=float(L[0]),
        euclidean_length=float(metrics.planar_distance(start, goal)[0]), path_length=float(P[0]),
        final_distance=float(metrics.planar_distance(final, goal)[0]), collisions=int(collisions),
        termination=termination, steps=int(steps), sim_time=float(sim_time), wall_time=float(wall_time),
        trajectory=traj)


@dataclass
class ResultSet:
    """One agent's records on one benchmark.

    agent: agent label (table row); benchmark: benchmark name; records: list
    of :class:`EpisodeRecord`; meta: JSON-able run facts (agent config, seed,
    throughput, ...); source: the file it was read from ("" in memory), named in errors.
    """

    agent: str
    benchmark: str
    records: list[EpisodeRecord]
    meta: dict[str, Any] = field(default_factory=dict)
    source: str = field(default="", compare=False)

    def column(self, name: str) -> np.ndarray:
        """(N,) array of one record field (success as float 0/1)."""
        vals = [getattr(r, name) for r in self.records]
        return np.asarray(vals, dtype=np.float64 if name in ("success",) else None)

    @property
    def scenes(self) -> list[str]:
        """(N,) scene name of each record."""
        return [r.scene for r in self.records]

    @property
    def keys(self) -> list[tuple[str, int]]:
        """(N,) ``(scene, episode_id)`` of each record."""
        return [r.key for r in self.records]

    def summary(self, num_resamples: int = 2000, seed: int = 0) -> dict[str, dict[str, metrics.Estimate]]:
        """Per-scene and overall SR / SPL / Euclidean SPL with bootstrap 95 % CIs (fractions, not %)."""
        if not self.records:
            raise InputError(f"results of agent {self.agent!r} hold no records")
        return metrics.aggregate(self.scenes, {"success": self.column("success"), "spl": self.column("spl"),
                                               "spl_euclidean": self.column("spl_euclidean")},
                                 num_resamples=num_resamples, seed=seed,
                                 source=f"agent {self.agent!r}" + (f" ({self.source})" if self.source else ""))


# ------------------------------------------------------------------- files
def _atomic_write(path: Path, text: str) -> None:
    write_atomic(path, text)


def _csv_text(results: ResultSet) -> str:
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(("agent", "benchmark") + CSV_COLUMNS)
    for r in results.records:
        row = [getattr(r, c) for c in CSV_COLUMNS]
        w.writerow([results.agent, results.benchmark] + [repr(v) if isinstance(v, float) else v for v in row])
    return buf.getvalue()


def _json_text(results: ResultSet) -> str:
    recs = []
    for r in results.records:
        d = dataclasses.asdict(r)
        d["trajectory"] = None if r.trajectory is None else [list(p) for p in r.trajectory]
        recs.append(d)
    return json.dumps({"format_version": RECORDS_FORMAT_VERSION, "agent": results.agent,
                       "benchmark": results.benchmark, "meta": results.meta, "records": recs}) + "\n"


def write_records(path: str | os.PathLike, results: ResultSet) -> Path:
    """Write ``results`` to ``.csv`` or ``.json`` (by suffix), atomically; returns the path."""
    path = Path(path)
    if path.suffix == ".csv":
        _atomic_write(path, _csv_text(results))
    elif path.suffix == ".json":
        _atomic_write(path, _json_text(results))
    else:
        raise InputError(f"{path}: results files end in .csv or .json")
    return path


def _record_from_strings(row: dict[str, str], source: str, line: int) -> EpisodeRecord:
    kw: dict[str, Any] = {}
    for c in CSV_COLUMNS:
        if (c not in row or row[c] is None) and c in _OPTIONAL:
            kw[c] = _OPTIONAL[c]
            continue
        if c not in row or row[c] is None:
            raise InputError(f"{source}:{line}: missing column {c!r}")
        v = row[c]
        if c == "success":
            if v not in ("True", "False", "1", "0"):
                raise InputError(f"{source}:{line}: success must be True/False, got {v!r}")
            kw[c] = v in ("True", "1")
        else:
            try:
                kw[c] = _TYPES.get(c, float)(v)
            except ValueError:
                raise InputError(f"{source}:{line}: column {c!r} has bad value {v!r}") from None
    try:
        return EpisodeRecord(**kw)
    except InputError as e:
        raise InputError(f"{source}:{line}: {e}") from None


def _read_csv(path: Path) -> ResultSet:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise InputError(f"{path}: results file holds no records")
    agents = {r.get("agent") for r in rows}
    benches = {r.get("benchmark") for r in rows}
    if len(agents) != 1 or len(benches) != 1:
        raise InputError(f"{path}: one results file holds one agent on one benchmark; found agents "
                         f"{sorted(map(str, agents))}, benchmarks {sorted(map(str, benches))}")
    recs = [_record_from_strings(r, str(path), i + 2) for i, r in enumerate(rows)]
    return ResultSet(agents.pop() or path.stem, benches.pop() or "", recs, source=str(path))


def _read_json(path: Path) -> ResultSet:
    data = read_json(path, InputError)
    if not isinstance(data, dict) or data.get("format_version") != RECORDS_FORMAT_VERSION:
        raise InputError(f"{path}: not a NavOL results file (format_version {RECORDS_FORMAT_VERSION})")
    recs = []
    records = data.get("records")
    if not isinstance(records, list) or not records:
        raise InputError(f"{path}: results file holds no records (a non-empty \"records\" list expected)")
    for i, d in enumerate(records):
        if not isinstance(d, dict):
            raise InputError(f"{path}: record {i} is not a JSON object")
        traj = d.pop("trajectory", None)
        try:
            recs.append(EpisodeRecord(**d, trajectory=None if traj is None else tuple(map(tuple, traj))))
        except InputError as e:
            raise InputError(f"{path}: record {i}: {e}") from None
        except TypeError as e:
            raise InputError(f"{path}: record {i} is malformed ({e})") from None
    meta = data.get("meta", {})
    if not isinstance(meta, dict):
        raise InputError(f"{path}: \"meta\" must be a JSON object")
    return ResultSet(data.get("agent") or path.stem, data.get("benchmark", ""), recs, meta, source=str(path))


def read_records(path: str | os.PathLike) -> ResultSet:
    """Read a results file written by :func:`write_records` (``.csv`` or ``.json``)."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: results file does not exist")
    if path.suffix == ".csv":
        return _read_csv(path)
    if path.suffix == ".json":
        return _read_json(path)
    raise InputError(f"{path}: results files end in .csv or .json")


def check_same_benchmark(results: Sequence[ResultSet]) -> None:
    """Raise :class:`InputError` unless all result sets come from one benchmark name."""
    names = {r.benchmark for r in results}
    if len(names) > 1:
        raise InputError(f"results come from different benchmarks: {sorted(names)}")


def records_by_key(records: Iterable[EpisodeRecord]) -> dict[tuple[str, int], EpisodeRecord]:
    """``(scene, episode_id) -> record``."""
    return {r.key: r for r in records}
