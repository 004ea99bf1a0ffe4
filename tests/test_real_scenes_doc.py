"""docs/real_scenes.md is what benchmarks/real_scenes.py writes from the committed records (text only)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import real_scenes as rs  # noqa: E402


def test_real_scenes_doc_is_what_the_script_writes_from_the_committed_records(tmp_path):
    out = tmp_path / "real_scenes.md"
    assert rs.main(["--out", str(out), "--no-pictures"]) == 0
    assert out.read_text() == (ROOT / "docs" / "real_scenes.md").read_text(), \
        "regenerate with: python benchmarks/real_scenes.py"
    assert not (tmp_path / rs.PICTURE_DIR).exists()  # --no-pictures draws nothing
    for line in out.read_text().splitlines():  # every picture the doc shows is committed
        if line.startswith("!["):
            assert (ROOT / "docs" / line.split("(", 1)[1].rstrip(")")).is_file(), line


def _results(agent: str, scenes: dict[str, list[bool]]):
    from navol.bench.records import EpisodeRecord, ResultSet

    recs = [EpisodeRecord(s, i, "easy", 2, 0.0, 0.0, 1.0, 1.0, ok, 1.0 if ok else 0.0, 1.0 if ok else 0.0, 3.0, 2.0,
                          3.0, 0.5 if ok else 2.0, 0, "arrive" if ok else "timeout", 10, 1.0, 0.1,
                          "" if ok else "timeout")
            for s, outcomes in scenes.items() for i, ok in enumerate(outcomes)]
    return ResultSet(agent, "b", recs)


def test_unpaired_difference_is_the_difference_of_scene_means_with_an_interval_around_it():
    a = _results("a", {"x": [True] * 9 + [False], "y": [True] * 5 + [False] * 5})  # mSR 0.7
    b = _results("b", {"p": [True] * 2 + [False] * 8, "q": [True] * 4 + [False] * 6, "r": [False] * 10})  # 0.2
    d = rs.unpaired_difference(a, b)
    assert d.mean == pytest.approx(0.5) and d.lo < 0.5 < d.hi and d.lo > 0 and d.n == 50
    same = rs.unpaired_difference(b, b)
    assert same.mean == pytest.approx(0.0) and same.lo < 0 < same.hi  # independent resamples: not zero width


def test_differences_are_written_with_their_sign_in_words():
    lo_hi = [(0.03, 0.11), (-0.2, -0.01), (-0.05, 0.04)]
    words = [rs._words("A", "B", rs.metrics.Estimate(float(np.mean(x)), *x, 10), "SR") for x in lo_hi]
    assert words[0].startswith("A's SR is higher than B's") and words[1].startswith("A's SR is lower than B's")
    assert words[2].startswith("no SR difference between A and B")
    assert rs._signed(rs.metrics.Estimate(0.07, 0.03, 0.11, 10)) == "+7.0 [+3.0, +11.0]"
