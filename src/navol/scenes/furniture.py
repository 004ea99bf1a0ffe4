"""Furniture catalogue: real-sized pieces built from boxes and vertical cylinders.

Every builder takes a ``np.random.Generator`` and returns an :class:`Item` in its
local frame: centred on the origin, width ``w`` along x, depth ``d`` along y,
standing on z = 0, with its *back* towards local +y (the side put against a
wall) and its front towards -y. Sizes are metres and follow common furniture
dimensions (tables 0.72-0.76 m high on four legs with clear space beneath,
chair seats at ~0.45 m, beds 2 m long, ...). Parts name a material *family*
(``wood``, ``fabric``, ``metal``, ...) that the generator maps to a Material.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

#: Vertical gap [m] between stacked parts, so no two solids share a face (keeps inside/outside
#: tests by ray casting unambiguous; far below any robot's resolution).
GAP = 0.005

__all__ = ["Part", "Item", "CATALOGUE", "rotate_part", "table", "chair", "dining_set", "desk_row",
           "meeting_set"]


@dataclass(frozen=True)
class Part:
    """One solid: ``shape`` "box" with ``geom`` (x0, y0, z0, x1, y1, z1), or "cyl" with
    ``geom`` (cx, cy, radius, z0, z1); ``family``: material family; ``shade``: colour factor."""

    shape: str
    geom: tuple[float, ...]
    family: str
    shade: float = 1.0


@dataclass(frozen=True)
class Item:
    """A furniture piece or group: ``type``, footprint ``w`` x ``d`` [m], ``parts``, ``kind``."""

    type: str
    w: float
    d: float
    parts: tuple[Part, ...]
    kind: str = "furniture"

    @property
    def height(self) -> float:
        """Top of the highest part [m]."""
        return max(p.geom[5] if p.shape == "box" else p.geom[4] for p in self.parts)


def _box(x0, y0, z0, x1, y1, z1, fam, shade=1.0) -> Part:
    return Part("box", (float(x0), float(y0), float(z0), float(x1), float(y1), float(z1)), fam, shade)


def _cyl(cx, cy, r, z0, z1, fam, shade=1.0) -> Part:
    return Part("cyl", (float(cx), float(cy), float(r), float(z0), float(z1)), fam, shade)


def _shift(parts, dx: float, dy: float, k: int = 0) -> list[Part]:
    return [rotate_part(p, k, dx, dy) for p in parts]


def rotate_part(p: Part, k: int, dx: float = 0.0, dy: float = 0.0) -> Part:
    """Rotate ``p`` by ``k`` x 90 deg counter-clockwise about z, then translate by (dx, dy)."""
    def rot(x, y):
        for _ in range(k % 4):
            x, y = -y, x
        return x, y
    if p.shape == "box":
        x0, y0, z0, x1, y1, z1 = p.geom
        ax, ay = rot(x0, y0)
        bx, by = rot(x1, y1)
        g = (min(ax, bx) + dx, min(ay, by) + dy, z0, max(ax, bx) + dx, max(ay, by) + dy, z1)
    else:
        cx, cy, r, z0, z1 = p.geom
        cx, cy = rot(cx, cy)
        g = (cx + dx, cy + dy, r, z0, z1)
    return Part(p.shape, g, p.family, p.shade)


# ----------------------------------------------------------------- tables & seats
def table(rng: np.random.Generator, w: float | None = None, d: float | None = None,
          h: float | None = None, fam: str = "wood", type_: str = "table", low_shelf: bool = False) -> Item:
    """Top slab (3-5 cm) on four 5 cm legs; clear space under the top between the legs."""
    w = w if w is not None else rng.uniform(1.2, 1.8)
    d = d if d is not None else rng.uniform(0.75, 1.0)
    h = h if h is not None else rng.uniform(0.72, 0.76)
    top, leg, ins = rng.uniform(0.03, 0.05), 0.05, 0.04
    parts = [_box(-w / 2, -d / 2, h - top, w / 2, d / 2, h, fam)]
    xs = (-w / 2 + ins, w / 2 - ins - leg)
    ys = (-d / 2 + ins, d / 2 - ins - leg)
    if w > 2.6:
        xs = xs + (-leg / 2,)
    for x in xs:
        for y in ys:
            parts.append(_box(x, y, 0, x + leg, y + leg, h - top, "metal" if fam == "metal" else fam, 0.85))
    if low_shelf:
        parts.append(_box(-w / 2 + ins, -d / 2 + ins, 0.12, w / 2 - ins, d / 2 - ins, 0.15, fam, 0.9))
    return Item(type_, w, d, tuple(parts))


def chair(rng: np.random.Generator, fam: str = "wood") -> Item:
    """Seat at ~0.45 m on four legs, backrest at the back (+y) up to ~0.9 m."""
    s = rng.uniform(0.42, 0.48)
    sh, leg = rng.uniform(0.43, 0.47), 0.035
    parts = [_box(-s / 2, -s / 2, sh - 0.05, s / 2, s / 2, sh, fam)]
    for x in (-s / 2, s / 2 - leg):
        for y in (-s / 2, s / 2 - leg):
            parts.append(_box(x, y, 0, x + leg, y + leg, sh - 0.05, fam, 0.8))
    parts.append(_box(-s / 2, s / 2 - 0.05, sh, s / 2, s / 2, rng.uniform(0.85, 0.95), fam, 0.9))
    return Item("chair", s, s, tuple(parts))


def office_chair(rng: np.random.Generator) -> Item:
    """Swivel chair: low star base (disc), post, seat and backrest."""
    s = rng.uniform(0.46, 0.52)
    parts = (_cyl(0, 0, 0.28, 0.0, 0.07, "metal", 0.6), _cyl(0, 0, 0.03, 0.07, 0.42, "metal"),
             _box(-s / 2, -s / 2, 0.42, s / 2, s / 2, 0.5, "fabric"),
             _box(-s / 2 + 0.02, s / 2 - 0.06, 0.55, s / 2 - 0.02, s / 2, rng.uniform(0.95, 1.1), "fabric", 0.9))
    return Item("office_chair", 0.56, 0.56, parts)


def sofa(rng: np.random.Generator, w: float | None = None) -> Item:
    """Solid seat block, backrest at +y and two arms."""
    w = w if w is not None else rng.uniform(1.6, 2.4)
    d, arm = rng.uniform(0.85, 0.95), 0.18
    parts = (_box(-w / 2, -d / 2, 0, w / 2, d / 2 - 0.2, 0.42, "fabric"),
             _box(-w / 2, d / 2 - 0.2, 0, w / 2, d / 2, rng.uniform(0.8, 0.9), "fabric", 0.9),
             _box(-w / 2, -d / 2, 0, -w / 2 + arm, d / 2 - 0.2, 0.6, "fabric", 0.85),
             _box(w / 2 - arm, -d / 2, 0, w / 2, d / 2 - 0.2, 0.6, "fabric", 0.85))
    return Item("sofa" if w > 1.2 else "armchair", w, d, parts)


def armchair(rng: np.random.Generator) -> Item:
    """A one-seat sofa."""
    return sofa(rng, w=rng.uniform(0.8, 0.95))


def bed(rng: np.random.Generator) -> Item:
    """Frame, mattress, headboard at +y and pillows; single, double or queen width."""
    w = float(rng.choice([0.9, 1.4, 1.6, 1.8]))
    d = rng.uniform(2.0, 2.15)
    parts = [_box(-w / 2, -d / 2, 0, w / 2, d / 2 - 0.06, 0.3, "wood"),
             _box(-w / 2 + 0.02, -d / 2 + 0.02, 0.3 + GAP, w / 2 - 0.02, d / 2 - 0.08, 0.52, "linen"),
             _box(-w / 2, d / 2 - 0.06, 0, w / 2, d / 2, rng.uniform(0.9, 1.15), "wood", 0.85)]
    npil = 1 if w < 1.2 else 2
    pw = (w - 0.2) / npil
    for i in range(npil):
        x0 = -w / 2 + 0.1 + i * pw
        parts.append(_box(x0 + 0.03, d / 2 - 0.45, 0.52 + GAP, x0 + pw - 0.03, d / 2 - 0.12, 0.62, "linen", 1.1))
    return Item("bed", w, d, tuple(parts))


# --------------------------------------------------------------------- storage
def block(rng, type_: str, w: tuple, d: tuple, h: tuple, fam: str, kind: str = "furniture") -> Item:
    """A solid box piece (cabinet, wardrobe, fridge, counter, nightstand, crate...)."""
    ww, dd, hh = rng.uniform(*w), rng.uniform(*d), rng.uniform(*h)
    return Item(type_, ww, dd, (_box(-ww / 2, -dd / 2, 0, ww / 2, dd / 2, hh, fam),), kind)


def bookshelf(rng: np.random.Generator, fam: str = "wood") -> Item:
    """Open-front shelf: back, sides, top/bottom and boards; books on some boards."""
    w, d, h, t = rng.uniform(0.8, 1.2), rng.uniform(0.3, 0.36), rng.uniform(1.8, 2.05), 0.02
    parts = [_box(-w / 2, d / 2 - t, 0, w / 2, d / 2, h, fam, 0.9),
             _box(-w / 2, -d / 2, 0, -w / 2 + t, d / 2, h, fam), _box(w / 2 - t, -d / 2, 0, w / 2, d / 2, h, fam)]
    n = int(rng.integers(4, 6))
    for i in range(n + 1):
        z = 0.06 + i * (h - 0.08) / n
        parts.append(_box(-w / 2 + t, -d / 2, z - t, w / 2 - t, d / 2 - t, z, fam))
        if 0 < i < n and rng.random() < 0.7:
            bw = rng.uniform(0.3, w - 0.1)
            parts.append(_box(-w / 2 + 0.04, -d / 2 + 0.06, z + GAP, -w / 2 + 0.04 + bw, d / 2 - 0.04,
                              z + rng.uniform(0.18, 0.28), "fabric", rng.uniform(0.6, 1.3)))
    return Item("bookshelf", w, d, tuple(parts))


def rack(rng: np.random.Generator) -> Item:
    """Industrial shelving: four posts and four open metal boards (lowest at 0.12 m)."""
    w, d, h, p = rng.uniform(1.2, 2.0), rng.uniform(0.5, 0.7), rng.uniform(1.8, 2.2), 0.04
    parts = [_box(x, y, 0, x + p, y + p, h, "metal", 0.7)
             for x in (-w / 2, w / 2 - p) for y in (-d / 2, d / 2 - p)]
    for z in np.linspace(0.12, h - 0.05, 4):
        parts.append(_box(-w / 2, -d / 2, z, w / 2, d / 2, z + 0.03, "metal"))
        if rng.random() < 0.6:
            bw = rng.uniform(0.3, w * 0.8)
            parts.append(_box(-w / 2 + 0.05, -d / 2 + 0.05, z + 0.03 + GAP, -w / 2 + 0.05 + bw, d / 2 - 0.05,
                              z + 0.03 + rng.uniform(0.2, 0.35), "cardboard"))
    return Item("rack", w, d, tuple(parts))


def counter(rng: np.random.Generator) -> Item:
    """Kitchen counter run: base cabinets 0.9 m, worktop, optional wall cabinets above."""
    w = rng.uniform(1.6, 3.2)
    parts = [_box(-w / 2, -0.28, 0, w / 2, 0.3, 0.88, "wood"), _box(-w / 2, -0.3, 0.88 + GAP, w / 2, 0.3, 0.92, "ceramic")]
    if rng.random() < 0.7:
        parts.append(_box(-w / 2, 0.3 - 0.35, 1.45, w / 2, 0.3, 2.1, "wood", 0.95))
    return Item("counter", w, 0.6, tuple(parts))


def tv_stand(rng: np.random.Generator) -> Item:
    """Low cabinet with a flat screen on top at the back."""
    w = rng.uniform(1.2, 1.8)
    parts = (_box(-w / 2, -0.2, 0, w / 2, 0.2, 0.5, "wood"),
             _box(-w * 0.4, 0.08, 0.5 + GAP, w * 0.4, 0.14, 0.5 + w * 0.45, "screen"))
    return Item("tv_stand", w, 0.4, parts)


def plant(rng: np.random.Generator) -> Item:
    """Pot cylinder and foliage; tall plants have a trunk and foliage overhead."""
    r, ph = rng.uniform(0.14, 0.22), rng.uniform(0.28, 0.45)
    fr = r * rng.uniform(1.5, 2.1)
    parts = [_cyl(0, 0, r, 0, ph, "pot")]
    if rng.random() < 0.4:
        z0 = rng.uniform(0.8, 1.0)
        parts += [_cyl(0, 0, 0.025, ph + GAP, z0, "wood", 0.6), _cyl(0, 0, fr, z0, z0 + rng.uniform(0.5, 0.8), "plant")]
    else:
        parts.append(_cyl(0, 0, fr, ph + GAP, ph + rng.uniform(0.4, 0.9), "plant"))
    return Item("plant", 2 * fr, 2 * fr, tuple(parts))


def bathtub(rng: np.random.Generator) -> Item:
    """Bathtub shell (rim walls around a low basin)."""
    w, d = rng.uniform(0.7, 0.8), rng.uniform(1.5, 1.75)
    t, h = 0.08, 0.55
    parts = (_box(-w / 2, -d / 2, 0, w / 2, d / 2, 0.12, "ceramic"),
             _box(-w / 2, -d / 2, 0, -w / 2 + t, d / 2, h, "ceramic"),
             _box(w / 2 - t, -d / 2, 0, w / 2, d / 2, h, "ceramic"),
             _box(-w / 2 + t, -d / 2, 0, w / 2 - t, -d / 2 + t, h, "ceramic"),
             _box(-w / 2 + t, d / 2 - t, 0, w / 2 - t, d / 2, h, "ceramic"))
    return Item("bathtub", w, d, parts)


def toilet(rng: np.random.Generator) -> Item:
    """Bowl block and cistern at the back."""
    parts = (_box(-0.19, -0.33, 0, 0.19, 0.1, 0.42, "ceramic"), _box(-0.2, 0.1, 0, 0.2, 0.28, 0.8, "ceramic", 0.95))
    return Item("toilet", 0.4, 0.61, parts)


def coat_rack(rng: np.random.Generator) -> Item:
    """Thin pole on a round foot with a ring of hooks on top."""
    parts = (_cyl(0, 0, 0.2, 0, 0.03, "metal"), _cyl(0, 0, 0.02, 0.03, 1.75, "metal"),
             _cyl(0, 0, 0.22, 1.65, 1.72, "metal", 0.8))
    return Item("coat_rack", 0.44, 0.44, parts)


def bin_(rng: np.random.Generator) -> Item:
    """Waste bin / barrel cylinder."""
    r = rng.uniform(0.14, 0.3)
    return Item("bin", 2 * r, 2 * r, (_cyl(0, 0, r, 0, rng.uniform(0.4, 0.95), "plastic"),), "clutter")


def box_stack(rng: np.random.Generator) -> Item:
    """One to three cardboard boxes stacked, smaller on top."""
    w, d = rng.uniform(0.35, 1.0), rng.uniform(0.35, 1.0)
    parts, z = [], 0.0
    for i in range(int(rng.integers(1, 4))):
        h = rng.uniform(0.25, 0.55)
        sw, sd = w * (1 - 0.15 * i), d * (1 - 0.15 * i)
        parts.append(_box(-sw / 2, -sd / 2, z, sw / 2, sd / 2, z + h, "cardboard", rng.uniform(0.8, 1.15)))
        z += h + GAP
    return Item("boxes", w, d, tuple(parts), "clutter")


def small_clutter(rng: np.random.Generator) -> Item:
    """Low floor clutter 0.12-0.3 m (a shoe box, a bag, a toy): above a 0.1 m step, below most sensors."""
    w, d, h = rng.uniform(0.15, 0.45), rng.uniform(0.15, 0.4), rng.uniform(0.12, 0.3)
    fam = "cardboard" if rng.random() < 0.5 else "plastic"
    return Item("floor_clutter", w, d, (_box(-w / 2, -d / 2, 0, w / 2, d / 2, h, fam, rng.uniform(0.7, 1.2)),), "clutter")


def pillar(rng: np.random.Generator, height: float = 3.0) -> Item:
    """Structural column, round or square, floor to ``height``."""
    if rng.random() < 0.5:
        r = rng.uniform(0.15, 0.3)
        return Item("pillar", 2 * r, 2 * r, (_cyl(0, 0, r, 0, height, "concrete"),), "wall")
    s = rng.uniform(0.3, 0.5)
    return Item("pillar", s, s, (_box(-s / 2, -s / 2, 0, s / 2, s / 2, height, "concrete"),), "wall")


def pallet(rng: np.random.Generator) -> Item:
    """A 1.2 x 0.8 m pallet, sometimes loaded with boxes."""
    parts = [_box(-0.6, -0.4, 0, 0.6, 0.4, 0.14, "wood", 0.8)]
    if rng.random() < 0.6:
        h = rng.uniform(0.3, 1.1)
        parts.append(_box(-0.55, -0.35, 0.14 + GAP, 0.55, 0.35, 0.14 + h, "cardboard"))
    return Item("pallet", 1.2, 0.8, tuple(parts), "clutter")


# ---------------------------------------------------------------------- groups
def dining_set(rng: np.random.Generator, fam: str = "wood") -> Item:
    """Table with chairs around it (seats facing the table)."""
    t = table(rng, w=rng.uniform(1.2, 1.8), d=rng.uniform(0.8, 1.0))
    parts = list(t.parts)
    n_side = max(1, int((t.w - 0.2) / 0.6))
    for side in (-1, 1):
        for i in range(n_side):
            if rng.random() < 0.15:
                continue
            x = -t.w / 2 + (i + 0.5) * t.w / n_side
            c = chair(rng, fam)
            parts += _shift(c.parts, x, side * (t.d / 2 + 0.12), 0 if side > 0 else 2)
    return Item("dining_set", t.w, t.d + 2 * 0.12 + 2 * 0.24, tuple(parts))


def meeting_set(rng: np.random.Generator, room_w: float, room_d: float) -> Item:
    """Big meeting table (up to 4 m) with chairs on both long sides; fits a room_w x room_d area."""
    w = float(np.clip(room_w - 2.2, 1.8, 4.0))
    d = float(np.clip(room_d - 2.4, 0.9, 1.4))
    t = table(rng, w=w, d=d, fam="wood", type_="meeting_table")
    parts = list(t.parts)
    n_side = max(1, int((w - 0.3) / 0.7))
    for side in (-1, 1):
        for i in range(n_side):
            x = -w / 2 + (i + 0.5) * w / n_side
            parts += _shift(office_chair(rng).parts, x, side * (d / 2 + 0.1), 0 if side > 0 else 2)
    return Item("meeting_set", w, d + 2 * (0.1 + 0.28), tuple(parts))


def desk(rng: np.random.Generator) -> Item:
    """Desk on legs with a monitor at the back."""
    t = table(rng, w=rng.uniform(1.2, 1.6), d=rng.uniform(0.65, 0.8), fam="wood", type_="desk")
    h = t.parts[0].geom[5]
    mon = _box(-0.28, t.d / 2 - 0.18, h + GAP, 0.28, t.d / 2 - 0.14, h + 0.38, "screen")
    return Item("desk", t.w, t.d, t.parts + (mon,))


def desk_row(rng: np.random.Generator, n: int | None = None, length: float | None = None) -> Item:
    """Two facing rows of ``n`` desks (a bench) with office chairs on the outside."""
    parts: list[Part] = []
    dk = desk(rng)
    if n is None:
        n = int(np.clip((length - 1.4) // dk.w, 1, 4)) if length is not None else 2
    for i in range(n):
        x = -n * dk.w / 2 + (i + 0.5) * dk.w
        parts += _shift(dk.parts, x, -dk.d / 2, 2) + _shift(dk.parts, x, dk.d / 2, 0)
        for side in (-1, 1):
            parts += _shift(office_chair(rng).parts, x, side * (dk.d + 0.2), 0 if side < 0 else 2)
    return Item("desk_row", n * dk.w, 2 * dk.d + 2 * 0.48, tuple(parts))


def desk_with_chair(rng: np.random.Generator) -> Item:
    """Single desk (back to the wall) with a chair in front."""
    dk = desk(rng)
    parts = list(dk.parts) + _shift(office_chair(rng).parts, 0, -dk.d / 2 - 0.15, 2)
    return Item("desk", dk.w, dk.d + 0.45, tuple(_shift(parts, 0, 0.22)))


def living_set(rng: np.random.Generator) -> Item:
    """Sofa with a low coffee table (on legs) in front of it."""
    s = sofa(rng)
    ct = table(rng, w=min(s.w * 0.6, 1.2), d=rng.uniform(0.5, 0.7), h=rng.uniform(0.4, 0.48), type_="coffee_table")
    gap = rng.uniform(0.4, 0.5)
    depth = s.d + gap + ct.d
    parts = _shift(s.parts, 0, depth / 2 - s.d / 2) + _shift(ct.parts, 0, -depth / 2 + ct.d / 2)
    return Item("living_set", s.w, depth, tuple(parts))


#: name -> builder(rng) for the single pieces the room programs use.
CATALOGUE: dict[str, Callable[[np.random.Generator], Item]] = {
    "table": table, "chair": chair, "office_chair": office_chair, "sofa": sofa, "armchair": armchair,
    "bed": bed, "bookshelf": bookshelf, "rack": rack, "counter": counter, "tv_stand": tv_stand,
    "plant": plant, "bathtub": bathtub, "toilet": toilet, "coat_rack": coat_rack, "bin": bin_,
    "boxes": box_stack, "floor_clutter": small_clutter, "pallet": pallet, "dining_set": dining_set,
    "desk": desk_with_chair, "living_set": living_set,
    "wardrobe": lambda r: block(r, "wardrobe", (1.0, 2.0), (0.58, 0.64), (2.0, 2.2), "wood"),
    "nightstand": lambda r: block(r, "nightstand", (0.4, 0.5), (0.38, 0.45), (0.5, 0.6), "wood"),
    "dresser": lambda r: block(r, "dresser", (0.8, 1.4), (0.45, 0.5), (0.8, 1.0), "wood"),
    "fridge": lambda r: block(r, "fridge", (0.6, 0.75), (0.65, 0.72), (1.75, 1.95), "metal"),
    "sink": lambda r: block(r, "sink", (0.6, 0.9), (0.45, 0.5), (0.82, 0.88), "ceramic"),
    "shoe_cabinet": lambda r: block(r, "shoe_cabinet", (0.8, 1.2), (0.3, 0.38), (0.9, 1.1), "wood"),
    "cabinet": lambda r: block(r, "cabinet", (0.8, 1.2), (0.42, 0.5), (0.75, 2.0), "metal"),
    "filing_cabinet": lambda r: block(r, "filing_cabinet", (0.42, 0.5), (0.6, 0.65), (0.7, 1.35), "metal"),
    "crate": lambda r: block(r, "crate", (0.5, 1.2), (0.5, 1.2), (0.4, 1.4), "wood", "clutter"),
    "workbench": lambda r: table(r, w=r.uniform(1.5, 2.2), d=r.uniform(0.7, 0.9), h=r.uniform(0.85, 0.92),
                                 fam="wood", type_="workbench", low_shelf=True),
    "bench": lambda r: table(r, w=r.uniform(1.2, 1.8), d=0.4, h=0.45, type_="bench"),
}
