"""Records (scoring, CSV/JSON round trip), paired comparison and the report, incl. the CLI."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from navol.bench.comparison import compare_results
from navol.bench.records import ResultSet, read_records, score_episode, write_records
from navol.bench.report import UNAVAILABLE_BASELINES, write_report
from navol.cli import main
from navol.errors import InputError


def _synthetic(agent: str, p_success: float, seed: int, scenes=("s0", "s1"), n: int = 30) -> ResultSet:
    """Episodes along straight lines: success ends at the goal, failure stops halfway."""
    rng = np.random.default_rng(seed)
    recs = []
    for scene in scenes:
        for i in range(n):
            ep = np.random.default_rng([sum(map(ord, scene)), i])  # same episode for every agent
            start = ep.uniform(0, 8, 2)
            goal = ep.uniform(0, 8, 2)
            ok = rng.random() < p_success
            end = goal + 0.3 if ok else (start + goal) / 2
            path = np.linspace(start, end, 12)
            L = float(np.linalg.norm(goal - start)) * 1.2
            recs.append(score_episode(scene, i, ("easy", "medium", "hard")[i % 3], 5 + i % 4, start, goal, L,
                                      path, 0.0 if ok else 0.0, "arrive" if ok else "stuck", int(not ok),
                                      11, 1.65, 0.01))
    return ResultSet(agent, "synthetic-v1", recs, {"seed": seed})


def test_score_episode_hand_computed():
    path = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]])
    r = score_episode("s", 0, "easy", 5, (0, 0), (3.0, 4.5), 5.5, path, 0.1, "arrive", 0, 2, 0.3, 0.01)
    assert r.success and r.path_length == pytest.approx(7.0)
    assert r.spl == pytest.approx(5.5 / 7.0) and r.spl_euclidean == pytest.approx(np.hypot(3, 4.5) / 7.0)
    assert r.final_distance == pytest.approx(0.5)
    stuck = score_episode("s", 1, "easy", 5, (0, 0), (3.0, 4.5), 5.5, path, 0.0, "stuck", 3, 2, 0.3, 0.01)
    assert not stuck.success and stuck.spl == 0.0
    with pytest.raises(InputError, match="termination"):
        score_episode("s", 2, "easy", 5, (0, 0), (1, 0), 1.0, path, 0.0, "crashed", 0, 1, 0.1, 0.0)


def test_records_round_trip_csv_and_json(tmp_path):
    res = _synthetic("a", 0.5, 0, n=6)
    for suffix in (".csv", ".json"):
        p = write_records(tmp_path / f"r{suffix}", res)
        back = read_records(p)
        assert back.agent == "a" and back.benchmark == "synthetic-v1"
        assert back.records == res.records  # exact float round trip
    assert read_records(tmp_path / "r.json").records[0].trajectory == res.records[0].trajectory
    assert read_records(tmp_path / "r.csv").records[0].trajectory is None


def test_bad_results_files(tmp_path):
    p = tmp_path / "x.csv"
    write_records(p, _synthetic("a", 0.5, 0, n=2))
    rows = list(csv.reader(p.open()))
    rows[2][rows[0].index("steps")] = "many"
    with p.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    with pytest.raises(InputError, match=r"x.csv:3: column 'steps'"):
        read_records(p)
    with pytest.raises(InputError, match="does not exist"):
        read_records(tmp_path / "nope.csv")


def test_compare_detects_better_agent_and_rejects_other_episodes():
    a, b = _synthetic("weak", 0.3, 1), _synthetic("strong", 0.9, 2)
    c = compare_results(a, b, seed=0)
    assert c.diff["success"].mean == pytest.approx(c.b["success"].mean - c.a["success"].mean)
    assert c.significant("success") and c.diff["success"].lo > 0
    assert compare_results(a, b, seed=0) == c
    with pytest.raises(InputError, match="different episodes"):
        compare_results(a, _synthetic("other", 0.9, 2, scenes=("s0", "s9")))


def test_cli_compare_and_report_end_to_end(tmp_path, capsys):
    a, b = _synthetic("straight", 0.3, 1), _synthetic("oracle", 0.95, 2)
    pa = write_records(tmp_path / "a.csv", a)
    pb = write_records(tmp_path / "b.json", b)
    assert main(["-q", "bench", "compare", str(pa), str(pb), "--json", str(tmp_path / "c.json")]) == 0
    text = capsys.readouterr().out
    assert "SR" in text and "*" in text
    # the sign is spelled with the names: B = oracle (0.95) minus A = straight (0.3) is positive
    assert "difference = oracle − straight" in text and "positive = oracle higher" in text
    sr_line = next(line for line in text.splitlines() if line.startswith("SR "))
    assert sr_line.split("%")[-1].split()[0].startswith("+")
    c = json.loads((tmp_path / "c.json").read_text())
    assert c["diff"]["success"]["lo"] > 0 and c["diff_sign"] == "oracle − straight"

    out = tmp_path / "report"
    assert main(["-q", "bench", "report", str(pa), str(pb), "--out", str(out), "--failures", "4"]) == 0
    md = (out / "report.md").read_text()
    for name in UNAVAILABLE_BASELINES:
        assert name in md
    assert "not available" in md and "Euclidean" in md
    row = next(line for line in md.splitlines() if line.startswith("| oracle |"))
    sb = b.summary()["__overall__"]["success"].mean
    assert f"**{100 * sb:.1f}**" in row
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert [r["scene"] for r in rows] == ["s0", "s1", "overall"] * 2
    for f in ("rates.png", "difficulty.png", "failures_oracle.png"):
        assert (out / f).stat().st_size > 1000
    assert not (out / "failures_straight.png").exists()  # CSV results carry no trajectories


def test_report_rejects_mixed_benchmarks(tmp_path):
    a = _synthetic("a", 0.5, 0, n=3)
    b = ResultSet("b", "other-bench", a.records)
    with pytest.raises(InputError, match="different benchmarks"):
        write_report([a, b], tmp_path)
    with pytest.raises(InputError, match="unique"):
        write_report([a, a], tmp_path)
