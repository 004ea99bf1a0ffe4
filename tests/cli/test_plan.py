"""``navol plan`` and ``navol scenes check`` on a tiny scene file."""

import argparse
import json

import pytest

from navol.cli import plan, scenes_check
from tests.nav.conftest import l_turn


def _run(argv, capsys):
    p = argparse.ArgumentParser(prog="navol")
    sub = p.add_subparsers()
    plan.register(sub)
    scenes_check.register(sub)  # normally a sub-verb of `navol scenes`
    args = p.parse_args(argv)
    rc = args.func(args)
    return rc, capsys.readouterr().out


@pytest.fixture(scope="module")
def l_file(tmp_path_factory):
    return str(l_turn().save(tmp_path_factory.mktemp("scenes") / "l.npz"))


def test_plan_draws_png_and_prints_figures(l_file, tmp_path, capsys):
    out = tmp_path / "p.png"
    rc, text = _run(["plan", l_file, "--start", "5", "1", "--goal", "1", "5", "--out", str(out),
                     "--expert.cost", "geodesic"], capsys)
    info = json.loads(text)
    assert rc == 0 and info["valid"] and info["corners"] == 1
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert 6.5 < info["geodesic_m"] < 6.6 and info["processed_min_clearance_m"] > info["raw_min_clearance_m"]


def test_plan_unreachable_goal_exit_code(l_file, tmp_path, capsys):
    rc, text = _run(["plan", l_file, "--start", "5", "1", "--goal", "4", "4", "--out", str(tmp_path / "x.png")], capsys)
    assert rc == 1 and not json.loads(text)["valid"]


def test_scenes_check_usable_and_not(l_file, capsys):
    rc, text = _run(["check", l_file, "--json", "--sampler.min-keypoints", "3"], capsys)
    rep = json.loads(text)
    assert rc == 0 and rep["usable"] and rep["levels"][0]["islands"] == 1 and rep["levels"][0]["episodes_found"] == 3
    rc, text = _run(["check", l_file, "--radius", "1.2"], capsys)  # nothing fits through the 1.9 m arms
    assert rc == 1 and "usable: no" in text


def test_scenes_check_default_filter_needs_five_keypoints(l_file, capsys):
    rc, text = _run(["check", l_file], capsys)  # an L has at most 3 path points
    assert rc == 1 and "found only 0 of 3" in text
