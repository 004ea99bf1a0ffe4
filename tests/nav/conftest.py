"""Tiny planning scenes built in code: corridor, L-turn, U-turn, two islands, table."""

from __future__ import annotations

import pytest

from navol.nav.walkable import WalkableMap, WalkableMapConfig
from navol.scenes import Level, MeshBuilder
from tests.conftest import BOX, FLOOR, WALL, make_room


def corridor(length: float = 8.0, width: float = 1.6):
    """Closed straight corridor along +x: floor [0, length] x [0, width]."""
    b = MeshBuilder()
    t = 0.1
    b.add_box((0, 0, -0.05), (length, width, 0), FLOOR)
    b.add_box((0, 0, 0), (length, t, 2), WALL)
    b.add_box((0, width - t, 0), (length, width, 2), WALL)
    b.add_box((0, 0, 0), (t, width, 2), WALL)
    b.add_box((length - t, 0, 0), (length, width, 2), WALL)
    return b.build([Level("0", 0.0, -0.05, 2.0, (0, 0, length, width))], {"name": "corridor"})


def l_turn():
    """6 m room whose upper-right 4 x 4 m is a solid block: an L-shaped free space."""
    return make_room(6.0, boxes=[((2.0, 2.0, 0.0), (6.0, 6.0, 2.5))])


def u_turn():
    """6 m room split by a wall from the left side to x = 4.5 at y = 3: a U-turn."""
    return make_room(6.0, boxes=[((0.0, 2.9, 0.0), (4.5, 3.1, 2.5))])


def two_islands():
    """8 x 4 m room fully split by a wall at x = 4: two islands."""
    s = make_room(8.0, boxes=[((3.9, 0.0, 0.0), (4.1, 8.0, 2.5))])
    return s


def table_room():
    """5 m room with a 2 x 2 m table (top 0.70-0.75 m, four legs) in the middle."""
    boxes = [((1.5, 1.5, 0.70), (3.5, 3.5, 0.75))]
    for x, y in ((1.5, 1.5), (3.4, 1.5), (1.5, 3.4), (3.4, 3.4)):
        boxes.append(((x, y, 0.0), (x + 0.1, y + 0.1, 0.70)))
    return make_room(5.0, boxes=boxes)


@pytest.fixture(scope="session")
def l_map():
    return WalkableMap.build(l_turn(), 0, 0.2, 1.0, WalkableMapConfig())


@pytest.fixture(scope="session")
def u_map():
    return WalkableMap.build(u_turn(), 0, 0.2, 1.0, WalkableMapConfig())


@pytest.fixture(scope="session")
def corridor_map():
    return WalkableMap.build(corridor(), 0, 0.2, 1.0, WalkableMapConfig())


@pytest.fixture(scope="session")
def islands_map():
    return WalkableMap.build(two_islands(), 0, 0.2, 1.0, WalkableMapConfig())


__all__ = ["corridor", "l_turn", "u_turn", "two_islands", "table_room", "BOX", "FLOOR", "WALL"]
