"""``navol scenes check`` names the cause of every unusable level."""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np
import pytest

from navol.cli import scenes_check
from navol.scenes import Level, MeshBuilder
from tests.conftest import FLOOR, WALL, make_room


def _check(scene, tmp_path, *flags) -> dict:
    path = tmp_path / "s.npz"
    scene.save(path)
    p = argparse.ArgumentParser(prog="navol")
    scenes_check.register(p.add_subparsers())
    args = p.parse_args(["check", str(path), "--json", "--sampler.min-keypoints", "2", *flags])
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = args.func(args)
    rep = json.loads(buf.getvalue())
    assert rc == (0 if rep["usable"] else 1)
    return rep["levels"][0]


def _low_ceiling() -> "object":
    room = make_room(size=5.0)
    b = MeshBuilder()
    b.add_mesh(room.vertices, room.faces, FLOOR)
    b.add_box((0, 0, 0.6), (5, 5, 0.7), WALL)  # a slab 0.6 m above the floor
    return b.build([Level("0", 0.0, -0.05, 2.5, (0.0, 0.0, 5.0, 5.0))])


@pytest.mark.parametrize("case,flags,cause,words", [
    ("wrong_floor", (), "no_floor", "no floor found"),
    ("plate", (), "floor_area", "floor area too small"),
    ("low_ceiling", (), "headroom", "too little headroom"),
    ("narrow", ("--radius", "0.6"), "agent_radius", "too small for agent radius 0.6"),
    ("closet", ("--min-area", "1"), "pair_constraints", "min_geodesic 2"),
])
def test_every_unusable_level_names_its_cause(tmp_path, case, flags, cause, words):
    if case == "wrong_floor":  # the level says its floor is 1.5 m above the real one
        room = make_room()
        scene = dataclasses.replace(room, levels=[dataclasses.replace(room.levels[0], floor_z=1.5)])
    elif case == "plate":
        b = MeshBuilder()
        b.add_box((0, 0, -0.05), (1.5, 1.5, 0), FLOOR)
        scene = b.build([Level("0", 0.0, -0.05, 0.0, (0.0, 0.0, 1.5, 1.5))])
    elif case == "low_ceiling":
        scene = _low_ceiling()
    elif case == "narrow":
        scene = make_room(size=6.0, boxes=[((0.1, 1.0, 0), (5.9, 5.9, 2.5))])  # a 0.9 m wide strip
    else:
        scene = make_room(size=2.0)
    rep = _check(scene, tmp_path, *flags)
    assert not rep["usable"] and rep["cause"] == cause and words in rep["problem"], rep
    assert rep["cause"] in scenes_check.CAUSES


def test_usable_room_has_no_cause_and_the_sampler_failure_is_named(tmp_path):
    rep = _check(make_room(), tmp_path)
    assert rep["usable"] and "cause" not in rep and rep["floor_area_m2"] > 30
    rep = _check(make_room(), tmp_path, "--sampler.max-geodesic", "2.01", "--sampler.max-goal-tries", "2")
    assert not rep["usable"] and rep["cause"] == "sampler" and "start-goal pairs not found" in rep["problem"]
    assert np.isfinite(rep["floor_z"])
