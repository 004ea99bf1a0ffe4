"""Procedural indoor scenes: seeded floor plans with walls, doors and furniture.

``generate_scene(ProceduralConfig(style="home", seed=3))`` returns a
:class:`~navol.scenes.Scene` with one level ``"0"`` whose floor top is at
z = 0 (slabs ``floor_thickness`` thick below it). Output is a pure function of
the config and :data:`GENERATOR_VERSION`: same config -> same content hash.

* ``home``: apartment plans (a hallway with rooms on both sides, or a
  partition of the footprint): living room, kitchen, bedrooms, bathrooms,
  study; sofas, beds, dining sets, shelves, counters, plants, floor clutter.
* ``office``: a corridor with offices, meeting rooms (big table and chairs),
  an open-plan office with desk rows, storage and a kitchen.
* ``cluttered``: few large halls joined by wide openings, dense free-standing
  obstacles (boxes, crates, pillars, racks, bins, pallets, tables, low clutter).

Walls are boxes of 0.1-0.2 m thickness centred on the room edges, their sides
coloured per room (each room its own paint, ``face_colors``); doors are
openings 0.62-1.2 m wide (at least one narrow one per scene) with a lintel at
2.0-2.1 m; wide open-plan ``opening`` passages have none. Tables and desks are
slabs on four legs with clear space under them. Every door keeps a clear
zone on both sides and every room stays traversable for a 0.3 m disc.

``scene.metadata`` holds ``generator``, ``generator_version``, ``spec`` (the
config as a dict, enough to regenerate), and the layout: ``rooms`` (name,
type, rect, interior), ``doors`` (rooms, center, width, height, normal, kind),
``objects`` (type, room, bbox) and the wall height/thickness.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from navol.config import check, check_choice, check_range, from_dict, to_dict
from navol.errors import ConfigError, SceneError
from navol.scenes.appearance import sample_material
from navol.scenes.builder import MeshBuilder
from navol.scenes.furnish import Placed, RoomPlanner, furnish_room
from navol.scenes.layout import Layout, LayoutParams, make_layout
from navol.scenes.scene import Level, Material, Scene

__all__ = ["STYLES", "GENERATOR_VERSION", "ProceduralConfig", "generate_scene", "generate_from_spec", "layout_for"]

logger = logging.getLogger(__name__)

STYLES = ("home", "office", "cluttered")
#: Bump whenever a change alters generated scenes (the tests pin content hashes).
GENERATOR_VERSION = 4


@dataclass(frozen=True)
class ProceduralConfig:
    """Parameters of one procedural scene (metres). Validated on construction."""

    style: str = "home"  # scene style, one of ('home', 'office', 'cluttered')
    seed: int = 0  # random seed (>= 0); same seed + generator version -> same scene
    size: float = 1.0  # footprint scale factor (0.5-3) on the style's sampled side lengths (1.0 -> 8-25 m scenes)
    clutter: float = 1.0  # furniture/clutter density: 0 = bare rooms, 1 = default, > 1 denser
    ceiling: bool = False  # add ceiling slabs over every room
    min_rooms: int = 3  # fewest rooms in the plan
    max_rooms: int = 10  # most rooms in the plan
    wall_height: tuple[float, float] = (2.5, 3.0)  # range [m] the wall height is drawn from
    wall_thickness: tuple[float, float] = (0.1, 0.2)  # range [m] the wall thickness is drawn from
    door_width: tuple[float, float] = (0.62, 1.2)  # range [m] of door widths; the lowest 0.1 m counts as narrow
    door_height: tuple[float, float] = (2.0, 2.1)  # range [m] of door heights (lintel bottom)
    narrow_door_prob: float = 0.2  # probability that a door is narrow (one narrow door is always present)
    floor_thickness: float = 0.05  # floor slab thickness [m] below z = 0
    check_radius: float = 0.3  # disc radius [m] for which every room must stay traversable

    def __post_init__(self) -> None:
        name = type(self).__name__
        check_choice(self, "style", STYLES)
        check(isinstance(self.seed, (int, np.integer)) and not isinstance(self.seed, bool), name, "seed",
              f"must be an integer, got {self.seed!r}")
        check_range(self, "seed", 0)
        check_range(self, "size", 0.5, 3.0)
        check_range(self, "clutter", 0.0, 5.0)
        check_range(self, "min_rooms", 1, 30)
        check_range(self, "max_rooms", self.min_rooms, 30)
        for field, lo, hi in (("wall_height", 2.1, 6.0), ("wall_thickness", 0.05, 0.4),
                              ("door_width", 0.55, 2.0), ("door_height", 1.5, 3.0)):
            v = getattr(self, field)
            check(len(v) == 2 and lo <= v[0] <= v[1] <= hi, name, field,
                  f"must be a (low, high) pair with {lo} <= low <= high <= {hi}, got {v!r}")
        check(self.door_height[1] <= self.wall_height[0] - 0.15, name, "door_height",
              f"high end {self.door_height[1]} must be at least 0.15 m below wall_height low {self.wall_height[0]}")
        check_range(self, "narrow_door_prob", 0.0, 1.0)
        check_range(self, "floor_thickness", 0.0, 0.5, lo_open=True)
        check_range(self, "check_radius", 0.1, 0.6)


def layout_for(cfg: ProceduralConfig) -> Layout:
    """The floor plan ``generate_scene(cfg)`` builds on (deterministic in ``cfg``)."""
    par = LayoutParams(cfg.style, cfg.size, cfg.min_rooms, cfg.max_rooms, tuple(cfg.wall_height),
                       tuple(cfg.wall_thickness), tuple(cfg.door_width), tuple(cfg.door_height),
                       cfg.narrow_door_prob)
    return make_layout(par, np.random.default_rng([cfg.seed, 1]))


_FLOOR_FAMILY = {
    "living": ("floor_wood", "floor_wood", "floor_carpet"), "bedroom": ("floor_wood", "floor_carpet"),
    "study": ("floor_wood",), "hallway": ("floor_wood", "floor_tile"), "kitchen": ("floor_tile",),
    "bathroom": ("floor_tile",), "corridor": ("floor_tile", "floor_carpet"), "open_office": ("floor_carpet",),
    "office": ("floor_carpet", "floor_wood"), "meeting": ("floor_carpet", "floor_wood"),
    "storage": ("floor_concrete",), "hall": ("floor_concrete",), "workshop": ("floor_concrete",),
}
_ITEM_FAMILIES = ("wood", "fabric", "linen", "metal", "plastic", "cardboard", "ceramic", "plant", "pot",
                  "screen", "concrete")


def _materials(style: str, rng: np.random.Generator) -> dict[str, Material]:
    mats = {f: sample_material(f, f, rng) for f in ("floor_wood", "floor_tile", "floor_carpet", "floor_concrete")}
    mats["wall"] = sample_material("wall", "concrete" if style == "cluttered" else "paint", rng, kind="wall")
    mats["door_frame"] = sample_material("door_frame", "door", rng)
    mats["ceiling"] = sample_material("ceiling", "ceiling", rng)
    for f in _ITEM_FAMILIES:
        mats[f] = sample_material(f, f, rng)
    return mats


def _add_architecture(b: MeshBuilder, lay: Layout, cfg: ProceduralConfig, mats, rng) -> None:
    t, wh, ft = lay.wall_thickness, lay.wall_height, cfg.floor_thickness
    fx0, fy0, fx1, fy1 = lay.footprint
    for room in lay.rooms:
        x0, y0, x1, y1 = room.rect
        x0, y0 = x0 - t / 2 * (x0 == fx0), y0 - t / 2 * (y0 == fy0)
        x1, y1 = x1 + t / 2 * (x1 == fx1), y1 + t / 2 * (y1 == fy1)
        fams = _FLOOR_FAMILY.get(room.type, ("floor_wood",))
        fam = fams[int(rng.integers(0, len(fams)))]
        b.add_box((x0, y0, -ft), (x1, y1, 0.0), mats[fam], _vary(mats[fam].color, rng, 0.06))
        if cfg.ceiling:
            ix0, iy0, ix1, iy1 = room.interior(t)
            b.add_box((ix0, iy0, wh), (ix1, iy1, wh + 0.05), mats["ceiling"])
    for w in lay.walls:
        a = w.a - t / 2 * w.cap_a
        e = w.b + t / 2 * w.cap_b
        if w.axis == "x":
            b.add_box((w.c - t / 2, a, 0.0), (w.c + t / 2, e, wh), mats["wall"])
        else:
            b.add_box((a, w.c - t / 2, 0.0), (e, w.c + t / 2, wh), mats["wall"])
    for d in lay.doors:
        cx, cy = d.center
        hw = d.width / 2
        lo = (cx - t / 2, cy - hw) if d.normal == "x" else (cx - hw, cy - t / 2)
        hi = (cx + t / 2, cy + hw) if d.normal == "x" else (cx + hw, cy + t / 2)
        if d.height is not None:
            b.add_box((lo[0], lo[1], d.height), (hi[0], hi[1], wh), mats["door_frame"])
        elif cfg.ceiling:
            b.add_box((lo[0], lo[1], wh), (hi[0], hi[1], wh + 0.05), mats["ceiling"])


def _vary(color, rng: np.random.Generator, amount: float = 0.1) -> tuple[int, int, int]:
    c = np.asarray(color, float) * rng.uniform(1 - amount, 1 + amount) + rng.normal(0, 5, 3)
    return tuple(int(v) for v in np.clip(np.round(c), 0, 255))


def _add_items(b: MeshBuilder, placed: list[Placed], mats, rng: np.random.Generator) -> None:
    for p in placed:
        colors = {f: _vary(mats[f].color, rng, 0.12) for f in _ITEM_FAMILIES}
        for part in p.world_parts():
            col = tuple(int(v) for v in np.clip(np.round(np.asarray(colors[part.family]) * part.shade), 0, 255))
            if part.shape == "box":
                x0, y0, z0, x1, y1, z1 = part.geom
                b.add_box((x0, y0, z0), (x1, y1, z1), mats[part.family], col)
            else:
                cx, cy, r, z0, z1 = part.geom
                b.add_cylinder((cx, cy), r, z0, z1, mats[part.family], col, segments=6 if r < 0.05 else 10)


def _furnish(lay: Layout, cfg: ProceduralConfig, rng: np.random.Generator) -> list[Placed]:
    cap = {"home": 0.4, "office": 0.45, "cluttered": 0.5}[cfg.style]
    placed: list[Placed] = []
    for room in lay.rooms:
        planner = RoomPlanner(room.interior(lay.wall_thickness), lay.doors_of(room.index), room.index, rng,
                              radius=cfg.check_radius, cap=cap)
        if cfg.clutter > 0:
            furnish_room(planner, room.type, cfg.clutter, lay.wall_height)
        placed += planner.placed
    return placed


def _paint_rooms(scene: Scene, lay: Layout, rng: np.random.Generator) -> None:
    """Give each room its own wall paint: wall faces are coloured by the room they face (in place)."""
    names = [m.name for m in scene.materials]
    if "wall" not in names:
        return
    sel = np.nonzero(scene.face_material == names.index("wall"))[0]
    n = scene.face_normals()[sel]
    probe = scene.triangles()[sel].mean(axis=1) + 0.05 * n
    base = scene.materials[names.index("wall")].color
    for room in lay.rooms:
        color = base if rng.random() < 0.4 else sample_material("paint", "paint", rng).color
        x0, y0, x1, y1 = room.interior(lay.wall_thickness)
        inside = (probe[:, 0] > x0) & (probe[:, 0] < x1) & (probe[:, 1] > y0) & (probe[:, 1] < y1)
        scene.face_colors[sel[inside & (np.abs(n[:, 2]) < 0.5)]] = _vary(color, rng, 0.03)


def _r(v: float) -> float:
    return round(float(v), 4)


def _metadata(cfg: ProceduralConfig, lay: Layout, placed: list[Placed]) -> dict:
    objects = []
    for p in placed:
        x0, y0, x1, y1 = p.rect
        objects.append({"type": p.item.type, "room": p.room, "kind": p.item.kind,
                        "bbox": [_r(x0), _r(y0), 0.0, _r(x1), _r(y1), _r(p.item.height)]})
    return {
        "generator": "navol.procedural", "generator_version": GENERATOR_VERSION, "spec": to_dict(cfg),
        "style": cfg.style, "plan": lay.plan, "footprint": [_r(v) for v in lay.footprint],
        "wall_height": _r(lay.wall_height), "wall_thickness": _r(lay.wall_thickness),
        "floor_thickness": _r(cfg.floor_thickness),
        "rooms": [{"name": r.name, "type": r.type, "rect": [_r(v) for v in r.rect],
                   "interior": [_r(v) for v in r.interior(lay.wall_thickness)]} for r in lay.rooms],
        "doors": [{"rooms": list(d.rooms), "center": [_r(d.center[0]), _r(d.center[1])], "width": _r(d.width),
                   "height": None if d.height is None else _r(d.height), "normal": d.normal, "kind": d.kind}
                  for d in lay.doors],
        "objects": objects,
    }


def generate_scene(cfg: ProceduralConfig | None = None) -> Scene:
    """Build the scene for ``cfg`` (default: a ``home`` with seed 0). See the module docstring.

    Returns a Scene with vertices (V, 3) float32 [m] (world frame, z up, rounded to 0.1 mm), one
    level ``"0"`` (floor_z 0, z from -floor_thickness to the wall/ceiling top) and the layout metadata.
    """
    cfg = cfg or ProceduralConfig()
    if not isinstance(cfg, ProceduralConfig):
        raise ConfigError(f"generate_scene: expected a ProceduralConfig, got {type(cfg).__name__}")
    lay = layout_for(cfg)
    mats = _materials(cfg.style, np.random.default_rng([cfg.seed, 2]))
    placed = _furnish(lay, cfg, np.random.default_rng([cfg.seed, 3]))
    b = MeshBuilder()  # materials are registered on first use, so the scene lists only used ones
    _add_architecture(b, lay, cfg, mats, np.random.default_rng([cfg.seed, 4]))
    _add_items(b, placed, mats, np.random.default_rng([cfg.seed, 5]))
    t = lay.wall_thickness
    x0, y0, x1, y1 = lay.footprint
    top = lay.wall_height + (0.05 if cfg.ceiling else 0.0)
    level = Level("0", 0.0, -cfg.floor_thickness, top, (x0 - t / 2, y0 - t / 2, x1 + t / 2, y1 + t / 2))
    scene = b.build([level], _metadata(cfg, lay, placed))
    scene.vertices = np.round(scene.vertices.astype(np.float64), 4).astype(np.float32)
    _paint_rooms(scene, lay, np.random.default_rng([cfg.seed, 6]))
    logger.debug("generated %s seed %d: %d rooms, %d doors, %d objects, %d triangles", cfg.style, cfg.seed,
                 len(lay.rooms), len(lay.doors), len(placed), scene.num_triangles)
    return scene


def generate_from_spec(spec: Mapping[str, Any]) -> Scene:
    """Regenerate a scene from ``scene.metadata["spec"]`` (a ProceduralConfig dict) or from the whole
    procedural metadata dict (then its ``generator_version`` must equal :data:`GENERATOR_VERSION`)."""
    if "spec" in spec:
        version = spec.get("generator_version", GENERATOR_VERSION)
        if version != GENERATOR_VERSION:
            raise SceneError("procedural spec", f"made by generator version {version}, this is version "
                             f"{GENERATOR_VERSION}: the scene cannot be reproduced exactly")
        spec = spec["spec"]
    return generate_scene(from_dict(ProceduralConfig, dict(spec)))
