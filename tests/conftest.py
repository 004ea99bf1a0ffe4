"""Shared fixtures: tiny scenes built in code (no data files needed)."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

from navol.scenes import Level, Material, MeshBuilder, Scene

FLOOR = Material("floor", (150, 130, 110), "wood", (120, 100, 80), 0.3, kind="floor")
WALL = Material("wall", (220, 220, 210), "solid", kind="wall")
BOX = Material("box", (60, 90, 160), "checker", (30, 40, 90), 0.2, kind="furniture")


def make_room(size: float = 6.0, wall_h: float = 2.5, t: float = 0.1, boxes=()) -> Scene:
    """A closed square room [0, size]^2 with walls of thickness t and optional boxes (lo, hi)."""
    b = MeshBuilder()
    b.add_box((0, 0, -0.05), (size, size, 0.0), FLOOR)
    b.add_box((0, 0, 0), (size, t, wall_h), WALL)
    b.add_box((0, size - t, 0), (size, size, wall_h), WALL)
    b.add_box((0, 0, 0), (t, size, wall_h), WALL)
    b.add_box((size - t, 0, 0), (size, size, wall_h), WALL)
    for lo, hi in boxes:
        b.add_box(lo, hi, BOX)
    return b.build([Level("0", 0.0, -0.05, wall_h, (0.0, 0.0, size, size))], {"name": "room"})


@pytest.fixture
def room() -> Scene:
    return make_room()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


@contextlib.contextmanager
def single_torch_thread():
    """torch on one intra-op thread inside the block, the previous count restored after.

    On a shared 2-core CPU two spinning OpenMP threads made tiny ops 10-20x slower
    (policy overfit test 24 s vs 210 s; a cpu-small plan 0.18 s vs 3.5 s).
    """
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)
