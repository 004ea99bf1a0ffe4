"""Room furnishing: per-room-type programs and a placer that keeps rooms traversable.

:class:`RoomPlanner` places :class:`~navol.scenes.furniture.Item` footprints
(axis-aligned, rotated by multiples of 90 deg) inside one room's interior. A
candidate is accepted only if it stays inside the walls, keeps clear of every
door's clear zone (a strip in front of the doorway, on this room's side), does
not overlap placed items, keeps the total footprint under a coverage cap, and
leaves the room traversable: on a 5 cm grid, the free space eroded by the
check radius (default 0.3 m, more than the 0.25 m robot) still connects every
door and holds most of the room's free area. Footprints count as full
obstacles here (a tall robot), so the check is conservative for low robots
that could pass under tables.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from navol.scenes.furniture import CATALOGUE, Item, desk_row, meeting_set, pillar, rotate_part
from navol.scenes.layout import Door

__all__ = ["RoomPlanner", "Placed", "PROGRAMS", "furnish_room"]

DOOR_ZONE_DEPTH = 0.9  # m kept free in front of a doorway
DOOR_ZONE_SIDE = 0.15  # m kept free beside the doorway on each side


@dataclass(frozen=True)
class Placed:
    """An item placed in the world: ``item`` rotated by ``k`` x 90 deg about z at (x, y) [m]."""

    item: Item
    room: int
    x: float
    y: float
    k: int

    @property
    def rect(self) -> tuple[float, float, float, float]:
        """World footprint (x0, y0, x1, y1) [m]."""
        w, d = (self.item.w, self.item.d) if self.k % 2 == 0 else (self.item.d, self.item.w)
        return (self.x - w / 2, self.y - d / 2, self.x + w / 2, self.y + d / 2)

    def world_parts(self):
        """The item's parts in world coordinates."""
        return [rotate_part(p, self.k, self.x, self.y) for p in self.item.parts]


def _overlap(a, b, m: float = 0.0) -> bool:
    return a[0] < b[2] + m and b[0] < a[2] + m and a[1] < b[3] + m and b[1] < a[3] + m


class RoomPlanner:
    """Places items in one room; see the module docstring for the acceptance rules.

    interior: (x0, y0, x1, y1) [m] inside the walls; doors: the room's doors; room: its index;
    radius: traversability check radius [m]; cap: max fraction of the interior covered.
    """

    def __init__(self, interior, doors: list[Door], room: int, rng: np.random.Generator,
                 radius: float = 0.3, cap: float = 0.4, res: float = 0.05, min_reach: float = 0.85):
        self.interior = tuple(float(v) for v in interior)
        self.room, self.rng, self.radius, self.cap, self.res = room, rng, radius, cap, res
        self.min_reach = min_reach
        x0, y0, x1, y1 = self.interior
        self.area = (x1 - x0) * (y1 - y0)
        self.placed: list[Placed] = []
        self.covered = 0.0
        self.pad = int(math.ceil(radius / res)) + 2
        self.nx = int(math.ceil((x1 - x0) / res)) + 2 * self.pad
        self.ny = int(math.ceil((y1 - y0) / res)) + 2 * self.pad
        self.grid = np.ones((self.nx, self.ny), bool)  # True = blocked
        self.grid[self.pad:self.nx - self.pad, self.pad:self.ny - self.pad] = False
        self.zones, self.targets = [], []
        for d in doors:
            self._add_door(d)
        self.ok = self._clear_mask(self.grid)
        self.base_free = self._reachable(self.ok)[1]

    def _cells(self, r):
        x0, y0 = self.interior[0], self.interior[1]
        i0 = int(math.floor((r[0] - x0) / self.res)) + self.pad
        i1 = int(math.ceil((r[2] - x0) / self.res)) + self.pad
        j0 = int(math.floor((r[1] - y0) / self.res)) + self.pad
        j1 = int(math.ceil((r[3] - y0) / self.res)) + self.pad
        return slice(max(i0, 0), max(i1, 0)), slice(max(j0, 0), max(j1, 0))

    def _add_door(self, d: Door) -> None:
        x0, y0, x1, y1 = self.interior
        hw = d.width / 2
        dz, sd = DOOR_ZONE_DEPTH, DOOR_ZONE_SIDE
        if d.normal == "x":
            cx, s = d.center
            west = abs(cx - x0) < abs(cx - x1)
            e = x0 if west else x1
            sgn = 1 if west else -1
            zone = (min(e, e + sgn * dz), s - hw - sd, max(e, e + sgn * dz), s + hw + sd)
            gap = (min(e, e - sgn * 1.0), s - hw, max(e, e - sgn * 1.0), s + hw)
            target = (e + sgn * 0.45, s)
        else:
            s, cy = d.center
            south = abs(cy - y0) < abs(cy - y1)
            e = y0 if south else y1
            sgn = 1 if south else -1
            zone = (s - hw - sd, min(e, e + sgn * dz), s + hw + sd, max(e, e + sgn * dz))
            gap = (s - hw, min(e, e - sgn * 1.0), s + hw, max(e, e - sgn * 1.0))
            target = (s, e + sgn * 0.45)
        self.zones.append(zone)
        si, sj = self._cells(gap)
        i0, i1 = (si.start + 1, si.stop - 1) if d.normal == "y" else (si.start, si.stop)
        j0, j1 = (sj.start + 1, sj.stop - 1) if d.normal == "x" else (sj.start, sj.stop)
        self.grid[i0:i1, j0:j1] = False  # the doorway continues outside the room
        ti, tj = self._cells((target[0], target[1], target[0], target[1]))
        self.targets.append((min(ti.start, self.nx - 1), min(tj.start, self.ny - 1)))

    def _clear_mask(self, grid: np.ndarray) -> np.ndarray:
        """Cells whose centre is at least radius (+ half a cell) from every blocked cell centre."""
        ok = ndimage.distance_transform_edt(~grid) * self.res >= self.radius + self.res / 2
        ok[:self.pad - 1, :] = ok[-self.pad + 1:, :] = False
        ok[:, :self.pad - 1] = ok[:, -self.pad + 1:] = False
        return ok

    def _with_block(self, ok: np.ndarray, cells: tuple[slice, slice]) -> np.ndarray:
        """``ok`` after blocking ``cells``: only a window around them can change (exact EDT semantics)."""
        (si, sj), m = cells, int(math.ceil((self.radius + self.res / 2) / self.res))
        i0, i1, j0, j1 = max(si.start - m, 0), min(si.stop + m, self.nx), max(sj.start - m, 0), min(sj.stop + m, self.ny)
        ii = np.arange(i0, i1)[:, None]
        jj = np.arange(j0, j1)[None, :]
        dx = np.maximum(np.maximum(si.start - ii, ii - (si.stop - 1)), 0)
        dy = np.maximum(np.maximum(sj.start - jj, jj - (sj.stop - 1)), 0)
        far = np.sqrt(dx * dx + dy * dy) * self.res >= self.radius + self.res / 2
        out = ok.copy()
        out[i0:i1, j0:j1] &= far
        return out

    def _reachable(self, ok: np.ndarray) -> tuple[bool, int]:
        """(all door targets connected and the main region holds >= min_reach of clear cells, its size)."""
        lab, n = ndimage.label(ok)
        if n == 0:
            return False, 0
        tl = {int(lab[i, j]) for i, j in self.targets}
        if 0 in tl or len(tl) > 1:
            return False, 0
        main = tl.pop() if tl else int(np.argmax(np.bincount(lab.ravel())[1:])) + 1
        size = int((lab == main).sum())
        return size >= self.min_reach * ok.sum(), size

    def try_place(self, item: Item, x: float, y: float, k: int, margin: float = 0.05) -> bool:
        """Place ``item`` at (x, y) rotated ``k`` x 90 deg if every rule holds; returns success."""
        p = Placed(item, self.room, float(x), float(y), int(k) % 4)
        r = p.rect
        x0, y0, x1, y1 = self.interior
        if r[0] < x0 + 0.01 or r[1] < y0 + 0.01 or r[2] > x1 - 0.01 or r[3] > y1 - 0.01:
            return False
        if self.covered + item.w * item.d > self.cap * self.area:
            return False
        if any(_overlap(r, z) for z in self.zones) or any(_overlap(r, q.rect, margin) for q in self.placed):
            return False
        cells = self._cells(r)
        clear = self._with_block(self.ok, cells)
        ok, size = self._reachable(clear)
        if not ok or size < 0.35 * self.base_free:
            return False
        self.grid[cells] = True
        self.ok, self.covered = clear, self.covered + item.w * item.d
        self.placed.append(p)
        return True

    # ------------------------------------------------------------- strategies
    def against_wall(self, item: Item, tries: int = 12, corner: bool = False) -> bool:
        """Back (+y local) against a random wall; ``corner``: pushed into a corner."""
        x0, y0, x1, y1 = self.interior
        for _ in range(tries):
            side = int(self.rng.integers(0, 4))
            k = (2, 3, 0, 1)[side]  # south, east, north, west: back faces that wall
            w, d = item.w, item.d
            along_lo, along_hi = ((x0, x1) if side in (0, 2) else (y0, y1))
            if along_hi - along_lo < w + 0.04:
                continue
            if corner:
                t = along_lo + w / 2 + 0.02 if self.rng.random() < 0.5 else along_hi - w / 2 - 0.02
            else:
                t = self.rng.uniform(along_lo + w / 2 + 0.02, along_hi - w / 2 - 0.02)
            off = d / 2 + 0.02
            x, y = {0: (t, y0 + off), 1: (x1 - off, t), 2: (t, y1 - off), 3: (x0 + off, t)}[side]
            if self.try_place(item, x, y, k):
                return True
        return False

    def anywhere(self, item: Item, tries: int = 12, central: bool = False, margin: float = 0.05) -> bool:
        """Random position (``central``: near the room centre), random orientation."""
        x0, y0, x1, y1 = self.interior
        for _ in range(tries):
            k = int(self.rng.integers(0, 4))
            if central:
                x = (x0 + x1) / 2 + self.rng.normal(0, 0.12 * (x1 - x0))
                y = (y0 + y1) / 2 + self.rng.normal(0, 0.12 * (y1 - y0))
            else:
                x, y = self.rng.uniform(x0, x1), self.rng.uniform(y0, y1)
            if self.try_place(item, x, y, k, margin):
                return True
        return False

    def grid_rows(self, item: Item, count: int, gap: float, border: float) -> int:
        """Place up to ``count`` copies on a regular grid (rows across the short side). Returns placed."""
        x0, y0, x1, y1 = self.interior
        k = 0 if (x1 - x0) <= (y1 - y0) else 1  # the item's width runs along the short side
        w, d = (item.w, item.d) if k == 0 else (item.d, item.w)
        nx = max(1, int((x1 - x0 - 2 * border + gap) // (w + gap)))
        ny = max(1, int((y1 - y0 - 2 * border + gap) // (d + gap)))
        sx = (x1 - x0 - nx * w) / (nx + 1)
        sy = (y1 - y0 - ny * d) / (ny + 1)
        n = 0
        for i in range(nx):
            for j in range(ny):
                if n >= count:
                    return n
                x = x0 + sx + w / 2 + i * (w + sx)
                y = y0 + sy + d / 2 + j * (d + sy)
                n += self.try_place(item, x, y, k, margin=0.3)
        return n


# (builder, strategy, mean count at clutter = 1, cap, per square metre?)
PROGRAMS: dict[str, list[tuple[str, str, float, int | None, bool]]] = {
    "living": [("living_set", "wall", 1, 1, False), ("tv_stand", "wall", 1, 1, False),
               ("armchair", "free", 1, 2, False), ("bookshelf", "wall", 0.8, 2, False),
               ("dining_set", "center", 0.4, 1, False), ("plant", "corner", 1.2, 3, False),
               ("floor_clutter", "free", 0.05, None, True)],
    "kitchen": [("counter", "wall", 1.6, 2, False), ("fridge", "wall", 0.9, 1, False),
                ("dining_set", "center", 0.8, 1, False), ("bin", "corner", 0.6, 1, False),
                ("plant", "corner", 0.4, 1, False), ("floor_clutter", "free", 0.03, None, True)],
    "bedroom": [("bed", "wall", 1, 1, False), ("nightstand", "wall", 1.3, 2, False),
                ("wardrobe", "wall", 0.9, 1, False), ("desk", "wall", 0.4, 1, False),
                ("dresser", "wall", 0.4, 1, False), ("plant", "corner", 0.4, 1, False),
                ("floor_clutter", "free", 0.06, None, True)],
    "bathroom": [("bathtub", "wall", 0.8, 1, False), ("toilet", "wall", 1, 1, False),
                 ("sink", "wall", 1, 1, False), ("bin", "corner", 0.3, 1, False)],
    "study": [("desk", "wall", 1, 2, False), ("bookshelf", "wall", 1.5, 3, False),
              ("armchair", "free", 0.5, 1, False), ("plant", "corner", 0.7, 1, False),
              ("floor_clutter", "free", 0.05, None, True)],
    "dining": [("dining_set", "center", 1, 1, False), ("dresser", "wall", 0.8, 1, False),
               ("bookshelf", "wall", 0.4, 1, False), ("plant", "corner", 1, 2, False),
               ("floor_clutter", "free", 0.03, None, True)],
    "hallway": [("shoe_cabinet", "wall", 0.6, 1, False), ("coat_rack", "corner", 0.5, 1, False),
                ("plant", "corner", 0.6, 2, False), ("bookshelf", "wall", 0.3, 1, False),
                ("floor_clutter", "free", 0.03, None, True)],
    "corridor": [("plant", "corner", 1.0, 3, False), ("bin", "wall", 0.8, 2, False),
                 ("bench", "wall", 0.5, 2, False), ("cabinet", "wall", 0.4, 2, False)],
    "open_office": [("desk_row", "grid", 0.09, 8, True), ("cabinet", "wall", 1.5, 4, False),
                    ("filing_cabinet", "wall", 1, 3, False), ("plant", "corner", 1.5, 4, False),
                    ("bin", "free", 1, 3, False)],
    "office": [("desk", "wall", 1.3, 2, False), ("cabinet", "wall", 1, 2, False),
               ("bookshelf", "wall", 0.5, 1, False), ("plant", "corner", 0.8, 1, False),
               ("bin", "free", 0.5, 1, False)],
    "meeting": [("meeting_set", "center", 1, 1, False), ("cabinet", "wall", 0.6, 1, False),
                ("plant", "corner", 1, 2, False), ("tv_stand", "wall", 0.3, 1, False)],
    "storage": [("rack", "wall", 2, 4, False), ("boxes", "free", 0.18, None, True),
                ("filing_cabinet", "wall", 1, 2, False), ("floor_clutter", "free", 0.08, None, True)],
    "hall": [("pillar", "grid", 0.04, 9, True), ("rack", "wall", 2, 5, False),
             ("boxes", "free", 0.2, None, True), ("crate", "free", 0.08, None, True),
             ("pallet", "free", 0.05, None, True), ("bin", "free", 0.06, None, True),
             ("workbench", "free", 0.8, 2, False), ("table", "free", 0.8, 3, False),
             ("chair", "free", 0.04, None, True), ("plant", "corner", 0.5, 2, False),
             ("floor_clutter", "free", 0.2, None, True)],
    "workshop": [("workbench", "wall", 2, 4, False), ("rack", "wall", 1.5, 3, False),
                 ("pillar", "grid", 0.03, 4, True), ("boxes", "free", 0.18, None, True),
                 ("crate", "free", 0.07, None, True), ("bin", "free", 0.04, None, True),
                 ("table", "free", 0.8, 2, False), ("chair", "free", 0.04, None, True),
                 ("floor_clutter", "free", 0.2, None, True)],
}


def _build(name: str, planner: RoomPlanner, wall_height: float) -> Item:
    rng = planner.rng
    x0, y0, x1, y1 = planner.interior
    if name == "meeting_set":
        lw, sw = max(x1 - x0, y1 - y0), min(x1 - x0, y1 - y0)
        return meeting_set(rng, lw, sw)
    if name == "desk_row":
        return desk_row(rng, length=min(x1 - x0, y1 - y0))
    if name == "pillar":
        return pillar(rng, wall_height)
    return CATALOGUE[name](rng)


def furnish_room(planner: RoomPlanner, room_type: str, clutter: float, wall_height: float) -> None:
    """Run the room type's program (counts scaled by ``clutter``) through ``planner``."""
    rng = planner.rng
    for name, strategy, mean, cap, per_area in PROGRAMS.get(room_type, []):
        m = mean * (planner.area if per_area else 1.0) * clutter
        n = int(math.floor(m + rng.random())) if m > 0 else 0
        if cap is not None:
            n = min(n, cap)
        if n <= 0:
            continue
        if strategy == "grid":
            item = _build(name, planner, wall_height)
            gap = 1.2 if name == "desk_row" else rng.uniform(2.5, 4.0)
            planner.grid_rows(item, n, gap=gap, border=0.7 if name == "desk_row" else 1.4)
            continue
        tries = 30 if cap == 1 and mean >= 1 else 12  # the room's defining piece tries harder
        for _ in range(n):
            item = _build(name, planner, wall_height)
            if strategy in ("wall", "corner"):
                planner.against_wall(item, tries=tries, corner=strategy == "corner")
            else:
                planner.anywhere(item, tries=tries, central=strategy == "center",
                                 margin=0.05 if item.kind == "clutter" else 0.15)
