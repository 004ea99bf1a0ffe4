"""The main job's command: config validation and a tiny end-to-end run."""

import json

import pytest

from navol.cli import main
from navol.cli.demo import SHIPPED, DemoConfig
from navol.errors import ConfigError


def test_demo_config_validation_names_the_field():
    with pytest.raises(ConfigError, match="DemoConfig.offline_steps"):
        DemoConfig(offline_steps=0)


def test_tiny_demo_end_to_end(tmp_path):
    out = tmp_path / "demo"
    rc = main(["demo", "--out", str(out), "--collect-envs", "2", "--collect-steps", "12", "--offline-steps", "3",
               "--online-iterations", "1", "--online-envs", "2", "--online-steps", "4",
               "--eval-episodes-per-scene", "1", "--eval-envs", "8", "--eval-max-seconds", "3",
               "--baselines", "oracle"])
    assert rc == 0
    summary = json.loads((out / "demo.json").read_text())
    assert set(summary["seconds"]) >= {"scenes", "plan", "data", "offline", "online", "evaluate", "report"}
    for f in ("scenes/home-0.png", "plan.png", "report/report.md", "eval/oracle.csv", "eval/navol-online.csv",
              f"eval/shipped-{SHIPPED}.csv"):
        assert (out / f).exists(), f
    report = (out / "report" / "report.md").read_text()
    assert "navol-online" in report and f"shipped-{SHIPPED}" in report  # the trained checkpoint is evaluated too
