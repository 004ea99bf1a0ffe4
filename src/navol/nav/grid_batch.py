"""``GridBatch``: per-agent 2D grids viewed as one flat array for vectorised lookups.

The expert answers N agents in one call, each with its own goal field (and
possibly its own map). Looking values up for all agents at once needs one flat
array to gather from: a :class:`GridBank` packs grids into fixed-size slots of
one buffer and keeps them there across calls (keyed by the array object, which it
holds a reference to), so only grids that changed since the last call (a new
episode's field) are copied. A :class:`GridBatch` is the per-call view: for each
agent its slot offset and grid geometry (shape, resolution, origin).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from navol.nav.grid_lookup import flat_bilinear, flat_bilinear_finite, nearest_cell

__all__ = ["GridBank", "GridBatch", "NEIGHBOURS", "NEIGHBOUR_LEN", "STOP"]

#: 8-neighbour offsets (di, dj) and their step lengths [cells].
NEIGHBOURS = np.array([(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)], np.int64)
NEIGHBOUR_LEN = np.hypot(NEIGHBOURS[:, 0], NEIGHBOURS[:, 1])
#: Descent code of a cell without a lower neighbour (codes 0-7 index :data:`NEIGHBOURS`).
STOP = 8


class GridBank:
    """Slots of one buffer (``dtype``, float32 by default) holding 2D grids, reused across calls.

    ``fill`` pads slots beyond a grid's size. Grids are identified by object identity
    (the bank keeps a reference, so identities are never reused while stored);
    grids must not be modified after they were stored (NavOL grids are read-only).
    """

    def __init__(self, fill: float = np.inf, dtype=np.float32):
        self.dtype = np.dtype(dtype)
        self.fill = self.dtype.type(fill)
        self._buf = np.zeros((0, 0), self.dtype)
        self._slot_of: dict[int, int] = {}
        self._held: dict[int, np.ndarray] = {}
        self._free: list[int] = []
        self._stamp = np.zeros(0, np.int64)
        self._calls = 0

    @property
    def flat(self) -> np.ndarray:
        """The whole buffer, flattened (capacity * slot_size,)."""
        return self._buf.reshape(-1)

    @property
    def slot_size(self) -> int:
        """Cells per slot."""
        return int(self._buf.shape[1])

    def offsets(self, grids: Sequence[np.ndarray]) -> np.ndarray:
        """Store ``grids`` (one per agent; repeats allowed) and return (N,) int64 flat offsets."""
        self._calls += 1
        uniq: dict[int, np.ndarray] = {}
        for g in grids:
            uniq.setdefault(id(g), g)
        need = max(g.size for g in uniq.values())
        if need > self.slot_size:
            self._resize(max(self._buf.shape[0], len(uniq)), need)
        missing = [k for k in uniq if k not in self._slot_of]
        if len(self._free) < len(missing):
            self._evict(set(uniq), len(missing) - len(self._free))
        for k in missing:
            slot = self._free.pop()
            g = uniq[k]
            row = self._buf[slot]
            row[: g.size] = g.reshape(-1)
            row[g.size:] = self.fill
            self._slot_of[k] = slot
            self._held[k] = g
        slots = np.fromiter((self._slot_of[id(g)] for g in grids), np.int64, count=len(grids))
        self._stamp[np.unique(slots)] = self._calls
        return slots * self.slot_size

    def _evict(self, keep: set[int], count: int) -> None:
        """Free ``count`` slots: least recently used ones not in ``keep``, growing if needed."""
        cands = sorted((self._stamp[s], k) for k, s in self._slot_of.items() if k not in keep)
        for _, k in cands[:count]:
            self._free.append(self._slot_of.pop(k))
            del self._held[k]
        short = count - min(count, len(cands))
        if short > 0:
            cap = self._buf.shape[0]
            self._resize(max(2 * cap, cap + short, 8), self.slot_size)

    def _resize(self, capacity: int, slot_size: int) -> None:
        old_cap, old_size = self._buf.shape
        if slot_size != old_size:  # geometry change: start over
            self._buf = np.empty((capacity, slot_size), self.dtype)  # rows are filled when assigned
            self._slot_of.clear()
            self._held.clear()
            self._free = list(range(capacity - 1, -1, -1))
            self._stamp = np.zeros(capacity, np.int64)
            return
        buf = np.empty((capacity, slot_size), self.dtype)
        buf[:old_cap] = self._buf
        self._buf = buf
        self._free = list(range(capacity - 1, old_cap - 1, -1)) + self._free
        self._stamp = np.concatenate([self._stamp, np.zeros(capacity - old_cap, np.int64)])


@dataclass
class GridBatch:
    """Geometry of N agents' grids plus flat data views.

    height, width: (N,) int64 grid shape; res: (N,) float64 [m/cell]; origin: (N, 2)
    float64 world xy of cell [0, 0] centres; field_flat/field_off: flat goal-field buffer
    and (N,) offsets; clear_flat/clear_off: clearance buffer and offsets; radius: (N,)
    float64 [m]; dir_flat/dir_off: descent-code buffer (uint8) and offsets (optional).
    """

    height: np.ndarray
    width: np.ndarray
    res: np.ndarray
    origin: np.ndarray
    field_flat: np.ndarray
    field_off: np.ndarray
    clear_flat: np.ndarray
    clear_off: np.ndarray
    radius: np.ndarray
    dir_flat: np.ndarray | None = None
    dir_off: np.ndarray | None = None

    def take(self, idx: np.ndarray) -> "GridBatch":
        """The sub-batch of agents ``idx``."""
        return GridBatch(self.height[idx], self.width[idx], self.res[idx], self.origin[idx], self.field_flat,
                         self.field_off[idx], self.clear_flat, self.clear_off[idx], self.radius[idx],
                         self.dir_flat, None if self.dir_off is None else self.dir_off[idx])

    def _ex(self, a: np.ndarray, nd: int) -> np.ndarray:
        return a.reshape(a.shape + (1,) * (nd - 1))

    def to_grid(self, xy: np.ndarray) -> np.ndarray:
        """(N, ..., 2) world xy -> (N, ..., 2) continuous (col, row)."""
        nd = xy.ndim - 1
        o = self.origin.reshape((-1,) + (1,) * (nd - 1) + (2,))
        return (xy - o) / self._ex(self.res, nd)[..., None]

    def to_world(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """(N, ...) rows and cols -> (N, ..., 2) world xy of cell centres."""
        nd = i.ndim
        r = self._ex(self.res, nd)
        return np.stack([self._ex(self.origin[:, 0], nd) + j * r, self._ex(self.origin[:, 1], nd) + i * r], -1)

    def cell(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nearest cells of (N, ..., 2) world xy: rows, cols (clipped, int64) and in-map mask."""
        nd = xy.ndim - 1
        return nearest_cell(self.to_grid(xy), self._ex(self.height, nd), self._ex(self.width, nd))

    def gather(self, flat: np.ndarray, off: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Values at (N, ...) rows/cols (must be inside the grid) from a flat buffer."""
        nd = i.ndim
        return flat[self._ex(off, nd) + i * self._ex(self.width, nd) + j]

    def free_at(self, xy: np.ndarray) -> np.ndarray:
        """(N, ..., 2) world xy -> (N, ...) bool: the nearest cell is free (clearance > radius)."""
        i, j, inside = self.cell(xy)
        c = self.gather(self.clear_flat, self.clear_off, i, j)
        return inside & (c > self._ex(self.radius, i.ndim))

    def clearance_at(self, xy: np.ndarray) -> np.ndarray:
        """(N, ..., 2) world xy -> (N, ...) float64 bilinear clearance [m] (0 off the map)."""
        cr = self.to_grid(xy)
        nd = xy.ndim - 1
        h, w = self._ex(self.height, nd), self._ex(self.width, nd)
        return flat_bilinear(self.clear_flat, self._ex(self.clear_off, nd), h, w, cr[..., 0], cr[..., 1], 0.0)

    def field_at(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) world xy -> (N,) float64 bilinear goal-field value over finite corners (inf if none)."""
        cr = self.to_grid(xy)
        return flat_bilinear_finite(self.field_flat, self.field_off, self.height, self.width, cr[:, 0], cr[:, 1])

    def clearance_gradient(self, xy: np.ndarray) -> np.ndarray:
        """(N, ..., 2) world xy -> (N, ..., 2) unit direction of increasing clearance (0 where flat)."""
        nd = xy.ndim - 1
        hstep = self.res.reshape((-1,) + (1,) * (nd + 1)) * np.eye(2)
        p = xy[..., None, :]
        g = (self.clearance_at(p + hstep) - self.clearance_at(p - hstep))
        n = np.linalg.norm(g, axis=-1, keepdims=True)
        return np.where(n > 1e-9, g / np.maximum(n, 1e-12), 0.0)
