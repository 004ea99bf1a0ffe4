"""Fixtures of the simulator tests: small scenes made in code."""

from __future__ import annotations

import numpy as np
import pytest

from navol.scenes import Level, Material, MeshBuilder, Scene

FLOOR = Material("floor", (150, 130, 110), "wood", (120, 100, 80), 0.3, kind="floor")
WALL = Material("wall", (200, 200, 190), "stripes", (170, 170, 160), 0.4, kind="wall")
FURNITURE = (Material("box", (60, 90, 160), "checker", (30, 40, 90), 0.2, kind="furniture"),
             Material("sofa", (140, 60, 50), "noise", (100, 40, 30), 0.3, kind="furniture"),
             Material("shelf", (90, 120, 80), "grid", (40, 60, 30), 0.25, kind="furniture"))


def furnished_room(seed: int = 0, size: float = 8.0, n_items: int = 8, z0: float = 0.0,
                   builder: MeshBuilder | None = None, level: int = 0) -> MeshBuilder:
    """Walls, a partition with a doorway and random furniture at floor height ``z0``."""
    rng = np.random.default_rng(seed)
    b = builder or MeshBuilder()
    b.add_box((0, 0, z0 - 0.05), (size, size, z0), FLOOR, level=level)
    for lo, hi in [((0, 0), (size, 0.1)), ((0, size - 0.1), (size, size)), ((0, 0), (0.1, size)),
                   ((size - 0.1, 0), (size, size)), ((size / 2, 0), (size / 2 + 0.1, size / 2 - 0.6)),
                   ((size / 2, size / 2 + 0.6), (size / 2 + 0.1, size))]:
        b.add_box((*lo, z0), (*hi, z0 + 2.5), WALL, level=level)
    for i in range(n_items):
        c = rng.uniform(1.0, size - 1.0, 2)
        half = rng.uniform(0.15, 0.4, 2)
        mat = FURNITURE[i % 3]
        if i % 3 == 2:
            b.add_cylinder(c, float(half[0]), z0, z0 + float(rng.uniform(0.4, 1.2)), mat, level=level,
                           segments=16)
        else:
            b.add_box((*(c - half), z0), (*(c + half), z0 + float(rng.uniform(0.3, 1.5))), mat, level=level)
    return b


def small_room_scene(seed: int, name: str):
    """A built one-level 6 x 6 m :func:`furnished_room` with 3 pieces of furniture."""
    from navol.scenes import Level
    return furnished_room(seed, size=6.0, n_items=3).build([Level("0", 0.0, -0.05, 2.5, (0.0, 0.0, 6.0, 6.0))],
                                                          {"name": name})


@pytest.fixture(scope="session")
def furnished() -> Scene:
    return furnished_room().build([Level("0", 0.0, -0.05, 2.5, (0.0, 0.0, 8.0, 8.0))], {"name": "furnished"})


@pytest.fixture(scope="session")
def two_levels() -> Scene:
    """Two open-top furnished rooms stacked 3.5 m apart by the compound stacker (levels 0, 1)."""
    from navol.scenes.compound import stack_scenes

    rooms = [furnished_room(k).build([Level("0", 0.0, -0.05, 2.5, (0.0, 0.0, 8.0, 8.0))], {"name": f"r{k}"})
             for k in range(2)]
    return stack_scenes(rooms, spacing=3.5)


@pytest.fixture(scope="session")
def generated() -> Scene:
    from navol.scenes.procedural import ProceduralConfig, generate_scene

    return generate_scene(ProceduralConfig(style="home", seed=0))
