"""``Layout``: the floor plan of a procedural scene (rooms, doors, wall lines).

A layout is computed in integer centimetres so that shared room edges compare
exactly; :class:`Layout` exposes everything in metres. Rooms tile a rectangular
footprint ``[0, W] x [0, H]``; walls are centred on room edges. Plans come in
two shapes: a *corridor plan* (a hallway / corridor band with rooms on both
sides, optionally ending in one large room) and a *partition plan* (binary
space partition of the footprint). Doors form a random spanning tree of the
room adjacency graph (so every room is reachable) plus a few extra doors that
close loops; rooms with one door are dead ends.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

__all__ = ["Room", "Door", "WallPiece", "Layout", "LayoutParams", "make_layout"]

logger = logging.getLogger(__name__)

CM = 100.0  # layout units (cm) per metre
DOOR_MARGIN = 15  # cm of wall kept between a door and a perpendicular wall
HUBS = ("hallway", "corridor", "living", "open_office", "hall")


@dataclass(frozen=True)
class Room:
    """A room: ``rect`` (x0, y0, x1, y1) [m] on wall centre lines, ``type`` (e.g. ``bedroom``)."""

    index: int
    rect: tuple[float, float, float, float]
    type: str
    name: str

    def interior(self, wall_thickness: float) -> tuple[float, float, float, float]:
        """The free rectangle inside the walls (rect shrunk by half a wall) [m]."""
        h = wall_thickness / 2
        x0, y0, x1, y1 = self.rect
        return (x0 + h, y0 + h, x1 - h, y1 - h)


@dataclass(frozen=True)
class Door:
    """A passage between rooms ``rooms``.

    normal: ``"x"`` if the wall is the line x = const (one walks through along x), else ``"y"``;
    center: (x, y) [m] on the wall centre line; width [m]; height [m] (lintel bottom) or None
    for a full-height ``"opening"``; kind: ``"door"`` or ``"opening"``.
    """

    rooms: tuple[int, int]
    normal: str
    center: tuple[float, float]
    width: float
    height: float | None
    kind: str


@dataclass(frozen=True)
class WallPiece:
    """A straight wall piece on the line ``axis`` = ``c`` from ``a`` to ``b`` [m] (before end caps).

    axis ``"x"``: the line x = c, the piece spans y in [a, b]; ``"y"``: the line y = c.
    cap_a / cap_b: extend by half a wall thickness at that end (closes corners; False at door jambs).
    """

    axis: str
    c: float
    a: float
    b: float
    cap_a: bool
    cap_b: bool


@dataclass(frozen=True)
class Layout:
    """A floor plan in metres: footprint (0, 0, W, H), rooms, doors, wall pieces and sizes."""

    footprint: tuple[float, float, float, float]
    rooms: tuple[Room, ...]
    doors: tuple[Door, ...]
    walls: tuple[WallPiece, ...]
    wall_height: float
    wall_thickness: float
    plan: str

    def doors_of(self, room: int) -> list[Door]:
        """Doors that open into room index ``room``."""
        return [d for d in self.doors if room in d.rooms]


@dataclass(frozen=True)
class LayoutParams:
    """Ranges the layout samples from (metres); filled from ProceduralConfig by the generator."""

    style: str
    size: float
    min_rooms: int
    max_rooms: int
    wall_height: tuple[float, float]
    wall_thickness: tuple[float, float]
    door_width: tuple[float, float]
    door_height: tuple[float, float]
    narrow_door_prob: float


# Per-style plan parameters [m]: footprint side ranges (long, short), m^2 per room,
# smallest room side, corridor probability and width range, extra-door probability.
_STYLE = {
    "home": dict(long=(9.5, 16.0), short=(8.0, 12.0), area_per_room=(15.0, 22.0), min_side=2.3,
                 corridor_p=0.6, corridor_w=(1.1, 1.5), side_min=2.6, end_room_p=0.6, band_p=0.88,
                 extra_p=0.2, opening_p=0.45),
    "office": dict(long=(14.0, 23.0), short=(9.5, 15.0), area_per_room=(20.0, 32.0), min_side=2.8,
                   corridor_p=1.0, corridor_w=(1.6, 2.2), side_min=3.2, end_room_p=0.5, band_p=0.97,
                   extra_p=0.2, opening_p=0.35),
    "cluttered": dict(long=(9.5, 16.0), short=(8.0, 13.0), area_per_room=(40.0, 60.0), min_side=4.0,
                      corridor_p=0.0, corridor_w=(1.5, 2.0), side_min=3.5, end_room_p=0.0, band_p=0.9,
                      extra_p=0.6, opening_p=0.7),
}


def _snap(v: float, step: int = 10) -> int:
    return int(round(v / step)) * step


def _split(rect, k: int, rng: np.random.Generator, min_side: int, band: bool, band_p: float = 0.9) -> list:
    """Binary-space-partition ``rect`` (cm) into up to ``k`` rectangles with sides >= min_side.

    ``band``: the rect is a strip beside a corridor; cuts then mostly go across it so that
    every room touches the corridor.
    """
    if k <= 1:
        return [rect]
    x0, y0, x1, y1 = rect
    w, h = x1 - x0, y1 - y0
    keep = band_p if band else 0.85  # probability of cutting across the long side
    first = "x" if (w >= h) == (rng.random() < keep) else "y"
    k1 = int(rng.integers(1, k)) if k > 3 and rng.random() < 0.3 else k // 2
    for ax in (first, "y" if first == "x" else "x"):
        length = w if ax == "x" else h
        if length < 2 * min_side:
            continue
        target = length * k1 / k * rng.uniform(0.85, 1.15)
        cut = int(np.clip(_snap(target), min_side, length - min_side))
        if ax == "x":
            a, b = (x0, y0, x0 + cut, y1), (x0 + cut, y0, x1, y1)
        else:
            a, b = (x0, y0, x1, y0 + cut), (x0, y0 + cut, x1, y1)
        return _split(a, k1, rng, min_side, band, band_p) + _split(b, k - k1, rng, min_side, band, band_p)
    return [rect]


def _regions(W: int, H: int, p: dict, rng: np.random.Generator) -> tuple[list, int | None, str]:
    """Split the footprint into (rect, band_axis) regions; returns regions, corridor index, plan."""
    side_min, cw_rng = _snap(p["side_min"] * CM), p["corridor_w"]
    cw = _snap(rng.uniform(*cw_rng) * CM)
    if rng.random() >= p["corridor_p"] or H < cw + side_min:
        return [((0, 0, W, H), None)], None, "partition"
    if H >= cw + 2 * side_min:
        yc = _snap(rng.uniform(side_min, H - cw - side_min))
    else:
        yc = 0 if rng.random() < 0.5 else H - cw
    xe = W
    if rng.random() < p["end_room_p"] and W >= 2 * side_min + 400:
        xe = W - _snap(rng.uniform(3.5, min(6.5, W / CM / 2.5)) * CM)
    flip = rng.random() < 0.5  # end room on the left or right
    def fx(r):
        return (W - r[2], r[1], W - r[0], r[3]) if flip else r
    regs = [(fx((0, yc, xe, yc + cw)), "corridor")]
    if yc > 0:
        regs.append((fx((0, 0, xe, yc)), "x"))
    if yc + cw < H:
        regs.append((fx((0, yc + cw, xe, H)), "x"))
    if xe < W:
        regs.append((fx((xe, 0, W, H)), None))
    return regs, 0, "corridor"


def _rooms_cm(W: int, H: int, n: int, p: dict, rng: np.random.Generator) -> tuple[list, int | None, str]:
    regs, corr, plan = _regions(W, H, p, rng)
    min_side = _snap(p["min_side"] * CM)
    rects: list = []
    if corr is not None:
        rects.append(regs[0][0])
        others = regs[1:]
        n_left = max(len(others), n - 1)
    else:
        others, n_left = regs, n
    areas = np.array([(r[2] - r[0]) * (r[3] - r[1]) for r, _ in others], float)
    alloc = np.maximum(1, np.floor(areas / areas.sum() * n_left + rng.random(len(areas)))).astype(int)
    if corr is not None:  # the room at the end of a corridor stays one big room
        alloc = np.array([1 if band is None else k for (_, band), k in zip(others, alloc)])
    for (r, band), k in zip(others, alloc):
        rects += _split(r, int(k), rng, min_side, band is not None, p["band_p"])
    return rects, corr, plan


def _adjacency(rects: list, min_overlap: int) -> list[tuple[int, int, str, int, int, int]]:
    """Pairs of rooms sharing an edge of at least ``min_overlap`` cm: (i, j, axis, c, lo, hi)."""
    out = []
    for i, a in enumerate(rects):
        for j in range(i + 1, len(rects)):
            b = rects[j]
            for ax, c, ok in (("x", a[2], a[2] == b[0]), ("x", a[0], a[0] == b[2]),
                              ("y", a[3], a[3] == b[1]), ("y", a[1], a[1] == b[3])):
                if not ok:
                    continue
                lo, hi = (max(a[1], b[1]), min(a[3], b[3])) if ax == "x" else (max(a[0], b[0]), min(a[2], b[2]))
                if hi - lo >= min_overlap:
                    out.append((i, j, ax, c, lo, hi))
    return out


def _find(parent: list[int], i: int) -> int:
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


def _room_types(rects: list, corr: int | None, style: str, rng: np.random.Generator) -> list[str]:
    n = len(rects)
    areas = [(r[2] - r[0]) * (r[3] - r[1]) / 1e4 for r in rects]
    order = [i for i in np.argsort(areas)[::-1].tolist() if i != corr]
    types = ["room"] * n
    if corr is not None:
        types[corr] = "hallway" if style == "home" else "corridor"
    if style == "cluttered":
        kinds = ["hall", "storage", "workshop"]
        for k, i in enumerate(order):
            types[i] = "hall" if k == 0 else kinds[int(rng.integers(0, 3))]
        return types
    if style == "home":
        rest = order[2:]
        types[order[0]] = "living"
        if len(order) > 1:
            types[order[1]] = "kitchen"
        n_bed = min(len(rest), 2 if len(rest) <= 3 else (3 if len(rest) <= 5 else 4))
        for i in rest[:n_bed]:
            types[i] = "bedroom"
        extra = ["study", "dining", "study", "storage"]
        for k, i in enumerate(rest[n_bed:]):
            types[i] = extra[k % len(extra)]
        if len(order) >= 4:
            types[order[-1]] = "bathroom"
        if len(order) >= 7:
            small = areas[order[-2]] < 7.0
            types[order[-2]] = "storage" if small and rng.random() < 0.5 else "bathroom"
        return types
    # office
    types[order[0]] = "open_office"
    meetings = 0
    for i in order[1:]:
        if areas[i] >= 16.0 and meetings < 2 and rng.random() < 0.6:
            types[i], meetings = "meeting", meetings + 1
        elif areas[i] < 9.0:
            types[i] = "storage" if rng.random() < 0.5 else "kitchen"
        else:
            types[i] = "office"
    return types


def _door_width(par: LayoutParams, narrow_p: float, rng: np.random.Generator) -> int:
    lo, hi = par.door_width
    if rng.random() < narrow_p:
        return _snap(rng.uniform(lo, min(hi, lo + 0.1)) * CM, 1)
    return _snap(rng.uniform(min(lo + 0.16, hi), hi) * CM, 1)


def _opening_ok(style: str, ta: str, tb: str) -> bool:
    if style == "cluttered":
        return True
    pair = {ta, tb}
    if style == "home":
        return pair <= {"living", "kitchen", "hallway", "study"} and pair != {"hallway"}
    return "corridor" in pair and bool(pair & {"open_office", "kitchen"})


def _make_door(e, types, style, par: LayoutParams, p: dict, t: int, rng) -> dict:
    i, j, ax, c, lo, hi = e
    avail = hi - lo - t - 2 * DOOR_MARGIN
    kind, height = "door", _snap(rng.uniform(*par.door_height) * CM, 1)
    if _opening_ok(style, types[i], types[j]) and avail >= 140 and rng.random() < p["opening_p"]:
        kind, width, height = "opening", _snap(rng.uniform(1.4, min(3.2, avail / CM)) * CM), None
    else:
        small = "bathroom" in (types[i], types[j]) or "storage" in (types[i], types[j])
        width = min(_door_width(par, par.narrow_door_prob * (2.0 if small else 1.0), rng), avail)
    half = width / 2
    a, b = lo + t / 2 + DOOR_MARGIN + half, hi - t / 2 - DOOR_MARGIN - half
    s = int(round(rng.uniform(a, b))) if b > a else int(round((a + b) / 2))
    return dict(rooms=(i, j), axis=ax, c=c, s=s, width=int(width), height=height, kind=kind)


def _choose_doors(rects, types, adj, style, par: LayoutParams, p: dict, t: int, rng) -> list | None:
    """Spanning tree of ``adj`` (biased to hubs) plus extra loop doors; None if disconnected."""
    n = len(rects)
    weights = []
    for i, j, *_ in adj:
        u = rng.random()
        ti, tj = types[i], types[j]
        if ti in HUBS or tj in HUBS:
            u -= 1.0 if "corridor" in (ti, tj) else 0.5
        elif "bathroom" in (ti, tj):
            u += 0.7
        elif ti == tj == "bedroom":
            u += 0.3
        weights.append(u)
    parent = list(range(n))
    tree, rest = [], []
    for k in np.argsort(weights, kind="stable").tolist():
        ri, rj = _find(parent, adj[k][0]), _find(parent, adj[k][1])
        if ri != rj:
            parent[ri] = rj
            tree.append(k)
        else:
            rest.append(k)
    if len({_find(parent, i) for i in range(n)}) > 1:
        return None
    chosen = list(tree)
    for k in sorted(rest):
        if "bathroom" in (types[adj[k][0]], types[adj[k][1]]):
            continue
        if rng.random() < p["extra_p"]:
            chosen.append(k)
    doors = [_make_door(adj[k], types, style, par, p, t, rng) for k in sorted(chosen)]
    narrow_max = _snap((par.door_width[0] + 0.1) * CM, 1)
    plain = [d for d in doors if d["kind"] == "door"]
    if plain and not any(d["width"] <= narrow_max for d in plain):
        small = [d for d in plain if {"bathroom", "storage"} & {types[d["rooms"][0]], types[d["rooms"][1]]}]
        d = (small or plain)[int(rng.integers(0, len(small or plain)))]
        d["width"] = min(d["width"], _snap(rng.uniform(par.door_width[0], narrow_max / CM) * CM, 1))
    return doors


def _merge(intervals: list[tuple[int, int]]) -> list[list[int]]:
    out: list[list[int]] = []
    for a, b in sorted(intervals):
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return out


def _walls(rects: list, doors: list[dict]) -> list[tuple]:
    """Wall pieces (axis, c, a, b, cap_a, cap_b) in cm: room edges merged per line, doors cut out,
    split where rooms meet so each piece faces one room on each side."""
    lines: dict[tuple[str, int], list[tuple[int, int]]] = {}
    for x0, y0, x1, y1 in rects:
        for key, iv in ((("x", x0), (y0, y1)), (("x", x1), (y0, y1)), (("y", y0), (x0, x1)), (("y", y1), (x0, x1))):
            lines.setdefault(key, []).append(iv)
    pieces = []
    for key in sorted(lines):
        cuts = sorted((d["s"] - d["width"] / 2, d["s"] + d["width"] / 2) for d in doors
                      if (d["axis"], d["c"]) == key)
        breaks = sorted({float(v) for iv in lines[key] for v in iv})
        for a, b in _merge(lines[key]):
            start, cap = float(a), True
            spans = []
            for ca, cb in cuts:
                if a <= ca and cb <= b:
                    if ca > start:
                        spans.append((start, ca, cap, False))
                    start, cap = cb, False
            if b > start:
                spans.append((start, float(b), cap, True))
            for lo, hi, cap_lo, cap_hi in spans:  # split where rooms meet, so a piece faces one room a side
                inner = [v for v in breaks if lo < v < hi]
                ends = [lo] + inner + [hi]
                for k in range(len(ends) - 1):
                    pieces.append((key[0], key[1], ends[k], ends[k + 1], cap_lo and k == 0,
                                   cap_hi and k == len(ends) - 2))
    return pieces


def _to_layout(W, H, rects, types, doors, pieces, wall_h, t, plan) -> Layout:
    counts: dict[str, int] = {}
    rooms = []
    for i, (r, ty) in enumerate(zip(rects, types)):
        k = counts.get(ty, 0)
        counts[ty] = k + 1
        rooms.append(Room(i, tuple(v / CM for v in r), ty, f"{ty}_{k}"))
    dd = []
    for d in doors:
        center = (d["c"] / CM, d["s"] / CM) if d["axis"] == "x" else (d["s"] / CM, d["c"] / CM)
        dd.append(Door(tuple(d["rooms"]), d["axis"], center, d["width"] / CM,
                       None if d["height"] is None else d["height"] / CM, d["kind"]))
    walls = tuple(WallPiece(a, c / CM, lo / CM, hi / CM, ca, cb) for a, c, lo, hi, ca, cb in pieces)
    return Layout((0.0, 0.0, W / CM, H / CM), tuple(rooms), tuple(dd), walls, wall_h / CM, t / CM, plan)


def _proportions_ok(rects: list, corr: int | None, max_aspect: float = 3.0) -> bool:
    for i, r in enumerate(rects):
        w, h = r[2] - r[0], r[3] - r[1]
        if i != corr and max(w, h) > max_aspect * min(w, h):
            return False
    return True


def make_layout(par: LayoutParams, rng: np.random.Generator, max_tries: int = 80) -> Layout:
    """Sample a connected floor plan for ``par.style`` (deterministic given ``rng``'s state)."""
    from navol.errors import SceneError

    base = _STYLE[par.style]
    for attempt in range(max_tries):
        p = base
        L = _snap(rng.uniform(*p["long"]) * par.size * CM)
        S = _snap(rng.uniform(*p["short"]) * par.size * CM)
        if attempt >= max_tries // 3:  # small footprints (size < 1): relax the smallest room side
            ms = max(2.2, min(base["min_side"], S / CM / 2.6))
            p = dict(base, min_side=ms, side_min=min(base["side_min"], max(2.4, ms)))
        t = 2 * int(round(rng.uniform(*par.wall_thickness) * CM / 2))
        wall_h = _snap(rng.uniform(*par.wall_height) * CM, 1)
        n = int(np.clip(round(L * S / 1e4 / rng.uniform(*p["area_per_room"])), par.min_rooms, par.max_rooms))
        rects, corr, plan = _rooms_cm(L, S, n, p, rng)
        if not par.min_rooms <= len(rects) <= par.max_rooms:
            continue
        W, H = L, S
        if rng.random() < 0.5:  # transpose the plan so corridors run along either axis
            rects, W, H = [(r[1], r[0], r[3], r[2]) for r in rects], S, L
        min_overlap = int(par.door_width[0] * CM) + t + 2 * DOOR_MARGIN
        adj = _adjacency(rects, min_overlap)
        types = _room_types(rects, corr, par.style, rng)
        doors = _choose_doors(rects, types, adj, par.style, par, p, t, rng)
        if doors is None or not _proportions_ok(rects, corr):
            continue
        return _to_layout(W, H, rects, types, doors, _walls(rects, doors), wall_h, t, plan)
    raise SceneError(f"procedural:{par.style}", f"no connected layout with {par.min_rooms}-{par.max_rooms} "
                     f"rooms found in {max_tries} tries (size={par.size})")
