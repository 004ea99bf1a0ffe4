"""Figures in docs/ come from the scripts that write them: the learning check's tables."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import learning_check_docs as lcd  # noqa: E402


def _block(text: str) -> str:
    return lcd.BEGIN + text.split(lcd.BEGIN, 1)[1].split(lcd.END, 1)[0] + lcd.END


def test_learning_check_doc_is_what_the_script_writes_from_the_stored_summary(tmp_path):
    """docs/learning_check.md's generated block == render(docs/learning_check_summary.json)."""
    doc = ROOT / "docs" / "learning_check.md"
    copy = tmp_path / "learning_check.md"
    copy.write_text(doc.read_text())
    lcd.write_docs(copy, ROOT / "docs" / "learning_check_summary.json", tmp_path / "no-results")
    assert _block(copy.read_text()).replace(str(ROOT / "docs") + "/", "docs/") == _block(doc.read_text()), \
        "regenerate with: python benchmarks/learning_check.py --docs-from docs/learning_check_summary.json"


def test_render_spells_the_sign_with_the_arm_names():
    summary = json.loads((ROOT / "docs" / "learning_check_summary.json").read_text())
    cmp = summary["compare"]
    text = lcd.render(summary)
    sign = f"{cmp['agent_b']} − {cmp['agent_a']}"  # navol bench compare A B reports B - A
    assert f"paired difference, {sign}" in text and "B − A" in text
    d = cmp["diff"]["spl"]
    assert f"{lcd._signed(d['mean'])} [{lcd._signed(d['lo'])}, {lcd._signed(d['hi'])}]" in text
    assert "n/a ¹" in text and "not committed" in text  # this stored summary has no per-arm counts


def test_arm_stats_and_collisions_from_csvs(tmp_path):
    from navol.bench.records import write_records
    from tests.bench.test_records_report import _synthetic

    a, b = _synthetic("offline", 0.3, 1), _synthetic("online", 0.9, 2)
    write_records(tmp_path / "offline.csv", a)
    write_records(tmp_path / "online.csv", b)
    st = lcd.arm_stats(tmp_path / "online.csv")
    assert st["episodes"] == 60 and sum(st["terminations"].values()) + st["other_terminations"] == 60
    assert st["collisions_per_episode"] == pytest.approx(sum(r.collisions for r in b.records) / 60)
    pc = lcd.paired_collisions(tmp_path / "offline.csv", tmp_path / "online.csv")
    assert pc["diff_sign"] == "online − offline" and pc["mean"] < 0  # online fails (collides) less
    summary = {"compare": {"agent_a": "offline", "agent_b": "online", "n": 60,
                           **{k: {m: {"mean": 0.5, "lo": 0.4, "hi": 0.6} for m in ("success", "spl", "spl_euclidean")}
                              for k in ("a", "b", "diff")}}}
    text = lcd.render(summary, tmp_path)
    assert "n/a" not in text and "paired difference, online − offline" in text


def test_results_doc_is_what_navol_reproduce_writes_from_the_committed_results(tmp_path):
    """docs/results.md == `navol reproduce --stage report` on results/reproduce (regenerate after each stage)."""
    from navol.experiment.orchestra import Experiment
    from navol.experiment.plan import ExperimentConfig

    exp = Experiment(ExperimentConfig(results=str(ROOT / "results" / "reproduce"), work=str(tmp_path / "work")))
    out = exp.report(tmp_path / "results.md")
    assert out.read_text() == (ROOT / "docs" / "results.md").read_text(), \
        "regenerate with: navol reproduce --stage report"
