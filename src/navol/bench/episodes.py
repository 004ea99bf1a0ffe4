"""Benchmark episode files: fixed start-goal pairs in the NavOL and NavDP layouts.

Two on-disk layouts exist in the anchors (both ``.npy``, float64, z-up world
frame, metres, radians):

* **NavOL** ``sample_<N>.npy`` (e.g. ``sample_100.npy``): ``(N, 7)`` rows
  ``[sx, sy, sz, gx, gy, gz, yaw]`` — start and goal positions (z = floor
  height) and the start yaw.
* **NavDP** ``<scene>_start_goal_pairs.npy``: ``(N, 5)`` rows
  ``[start_x, start_y, goal_x, goal_y, start_yaw]`` (planar; z comes from
  the level's floor height).

:class:`EpisodeSet` holds the pairs in memory; :func:`load_episodes` reads
either layout (detected from the column count, or forced) and validates it,
raising :class:`~navol.errors.InputError` naming the file and the problem.
Writing then reading round-trips bit-exactly.
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from navol.atomic import write_atomic
from navol.errors import InputError

__all__ = [
    "NAVOL_COLUMNS",
    "NAVDP_COLUMNS",
    "LAYOUTS",
    "EpisodeSet",
    "load_episodes",
    "save_episodes",
    "navol_episode_file",
    "navdp_episode_file",
]

#: Column names of the NavOL ``sample_<N>.npy`` layout.
NAVOL_COLUMNS = ("sx", "sy", "sz", "gx", "gy", "gz", "yaw")
#: Column names of the NavDP ``*_start_goal_pairs.npy`` layout.
NAVDP_COLUMNS = ("start_x", "start_y", "goal_x", "goal_y", "start_yaw")
#: Layout name -> column names.
LAYOUTS = {"navol": NAVOL_COLUMNS, "navdp": NAVDP_COLUMNS}


def navol_episode_file(directory: str | os.PathLike, scene: str, num_episodes: int) -> Path:
    """NavOL file name of a scene's episodes: ``<directory>/<scene>/sample_<N>.npy``."""
    return Path(directory) / scene / f"sample_{int(num_episodes)}.npy"


def navdp_episode_file(directory: str | os.PathLike, scene: str) -> Path:
    """NavDP file name of a scene's episodes: ``<directory>/<scene>_start_goal_pairs.npy``."""
    return Path(directory) / f"{scene}_start_goal_pairs.npy"


@dataclass
class EpisodeSet:
    """N fixed start-goal pairs of one scene (level).

    start: (N, 3) float64 start positions [m], world frame, z up (z = floor
    height); goal: (N, 3) float64 goal positions [m], same frame; yaw: (N,)
    float64 start yaw [rad], counter-clockwise from world +x.
    """

    start: np.ndarray
    goal: np.ndarray
    yaw: np.ndarray

    def __post_init__(self) -> None:
        self.start = np.array(self.start, dtype=np.float64, copy=True).reshape(-1, 3)
        self.goal = np.array(self.goal, dtype=np.float64, copy=True).reshape(-1, 3)
        self.yaw = np.array(self.yaw, dtype=np.float64, copy=True).reshape(-1)
        n = self.start.shape[0]
        if self.goal.shape[0] != n or self.yaw.shape[0] != n:
            raise InputError(f"EpisodeSet: {n} starts, {self.goal.shape[0]} goals, {self.yaw.shape[0]} yaws")
        _check_finite("EpisodeSet", np.concatenate([self.start, self.goal, self.yaw[:, None]], axis=1))

    def __len__(self) -> int:
        return int(self.start.shape[0])

    def to_array(self, layout: str = "navol") -> np.ndarray:
        """The pairs as an ``(N, 7)`` NavOL or ``(N, 5)`` NavDP float64 array."""
        if layout == "navol":
            return np.concatenate([self.start, self.goal, self.yaw[:, None]], axis=1)
        if layout == "navdp":
            return np.stack([self.start[:, 0], self.start[:, 1], self.goal[:, 0], self.goal[:, 1],
                             self.yaw], axis=1)
        raise InputError(f"unknown episode layout {layout!r}; choose one of {tuple(LAYOUTS)}")

    @classmethod
    def from_array(cls, arr: np.ndarray, layout: str | None = None, floor_z: float = 0.0,
                   source: str = "<array>") -> "EpisodeSet":
        """Build from an ``(N, 7)`` NavOL or ``(N, 5)`` NavDP array (layout detected unless given).

        floor_z: z [m] given to starts and goals of the planar NavDP layout.
        Errors (:class:`InputError`) name ``source``.
        """
        arr = _validated(np.asarray(arr), layout, source)
        if arr.shape[1] == len(NAVOL_COLUMNS):
            return cls(arr[:, 0:3], arr[:, 3:6], arr[:, 6])
        n = arr.shape[0]
        z = np.full((n, 1), float(floor_z))
        return cls(np.concatenate([arr[:, 0:2], z], 1), np.concatenate([arr[:, 2:4], z], 1), arr[:, 4])

    def content_hash(self) -> str:
        """SHA-256 (64 hex) of the episodes' contents: the ``(N, 7)`` NavOL array as little-endian float64.

        Any change of a start, goal or yaw (or of their number or order) changes
        it; the benchmark manifest stores it per scene so that moved episodes are
        caught (:class:`navol.bench.benchmark.Benchmark`).
        """
        import hashlib

        arr = np.ascontiguousarray(self.to_array("navol"), dtype="<f8")
        h = hashlib.sha256(f"navol-episodes:{arr.shape[0]}x{arr.shape[1]}:".encode())
        h.update(arr.tobytes())
        return h.hexdigest()

    def subset(self, index: np.ndarray) -> "EpisodeSet":
        """The episodes at ``index`` (int array or boolean mask)."""
        return EpisodeSet(self.start[index], self.goal[index], self.yaw[index])


def _check_finite(source: str, arr: np.ndarray) -> None:
    if not np.isfinite(arr).all():
        rows = np.flatnonzero(~np.isfinite(arr).all(axis=1))
        raise InputError(f"{source}: {rows.size} episode rows contain NaN or infinity "
                         f"(first rows {rows[:5].tolist()})")


def _validated(arr: np.ndarray, layout: str | None, source: str) -> np.ndarray:
    """Check shape, dtype and finiteness of an episode array; return it as float64."""
    if layout is not None and layout not in LAYOUTS:
        raise InputError(f"{source}: unknown episode layout {layout!r}; choose one of {tuple(LAYOUTS)}")
    if arr.dtype.kind not in "fiu":
        raise InputError(f"{source}: episode array must be numeric, got dtype {arr.dtype}")
    expect = {len(c): name for name, c in LAYOUTS.items()}
    if arr.ndim != 2 or arr.shape[1] not in expect:
        raise InputError(f"{source}: episode array has shape {arr.shape}; expected (N, 7) NavOL "
                         f"[{', '.join(NAVOL_COLUMNS)}] or (N, 5) NavDP [{', '.join(NAVDP_COLUMNS)}]")
    if layout is not None and expect[arr.shape[1]] != layout:
        raise InputError(f"{source}: expected the {layout} layout ({len(LAYOUTS[layout])} columns), "
                         f"got shape {arr.shape}")
    if arr.shape[0] == 0:
        raise InputError(f"{source}: episode file holds no episodes")
    arr = arr.astype(np.float64, copy=False)
    _check_finite(source, arr)
    return arr


def load_episodes(path: str | os.PathLike, layout: str | None = None, floor_z: float = 0.0) -> EpisodeSet:
    """Read a NavOL ``(N, 7)`` or NavDP ``(N, 5)`` episode file (``.npy``, no pickle).

    layout: ``"navol"``, ``"navdp"`` or None (detected from the column count;
    a file named ``*_start_goal_pairs.npy`` must be NavDP's). floor_z: z [m]
    for NavDP files. Raises :class:`InputError` naming the file for a missing,
    unreadable, wrongly shaped, non-numeric or non-finite file.
    """
    path = Path(path)
    if layout is None and path.name.endswith("_start_goal_pairs.npy"):
        layout = "navdp"
    if not path.exists():
        raise InputError(f"{path}: episode file does not exist")
    try:
        arr = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as e:
        raise InputError(f"{path}: not a readable .npy episode file ({type(e).__name__}: {e})") from None
    return EpisodeSet.from_array(arr, layout, floor_z, source=str(path))


def save_episodes(path: str | os.PathLike, episodes: EpisodeSet, layout: str = "navol") -> Path:
    """Write ``episodes`` in ``layout`` (``navol`` (N,7) or ``navdp`` (N,5)) atomically; returns the path."""
    buf = io.BytesIO()
    np.save(buf, episodes.to_array(layout), allow_pickle=False)
    return write_atomic(path, buf.getvalue())
