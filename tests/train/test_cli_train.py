"""End to end from the command line: collect -> offline -> online, and resume after SIGKILL."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from navol.cli import main

TINY_ENV = ["--scenes.num-scenes", "1", "--scenes.style", "home", "--scenes.size", "0.6",
            "--env.camera.width", "32", "--env.camera.height", "32"]
TINY_ONLINE = ["--torch-threads", "1", "--num-envs", "2", "--num-steps", "3", "--batch-size", "6", "--epochs", "1",
               "--image-size", "32", "--no-progress", *TINY_ENV]


def test_collect_offline_online_from_the_cli(tmp_path, capsys):
    data, runs = tmp_path / "data", tmp_path / "runs"
    assert main(["data", "collect", "--out", str(data), "--num-envs", "2", "--num-steps", "4",
                 "--shard-size", "5", "--num-negatives", "2", "--depth-dtype", "float16", "--torch-threads", "1",
                 "--no-progress", *TINY_ENV]) == 0
    m = json.loads((data / "manifest.json").read_text())
    assert m["counts"]["samples"] == 8 and len(m["shards"]) == 2 and len(m["scenes"][0]["hash"]) >= 16
    assert m["camera"]["width"] == 32 and "wheel_base" in m["robot"] and m["fields"]["depth"]["dtype"] == "float16"
    capsys.readouterr()
    assert main(["data", "info", str(data)]) == 0
    assert json.loads(capsys.readouterr().out)["counts"]["samples"] == 8
    assert main(["train", "offline", "--data", str(data), "--steps", "2", "--batch-size", "4", "--data-mmap", "true",
                 "--image-size", "32", "--run-root", str(runs), "--run-name", "off", "--torch-threads", "1", "--no-progress"]) == 0
    off = runs / "off" / "checkpoints" / "iter-000002"
    assert (off / "model.safetensors").is_file() and (off / "training_state" / "state.json").is_file()
    assert main(["train", "online", "--init", str(off), "--iterations", "1", "--run-root", str(runs),
                 "--run-name", "on", *TINY_ONLINE]) == 0
    run = runs / "on"
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["kind"] == "online" and cfg["config"]["init"] == str(off) and cfg["config"]["num_steps"] == 3
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == [1] and rows[0]["train/samples"] == 6
    for k in ("train/loss", "train/actor", "train/critic", "rollout/expert_frac", "rollout/sps",
              "train/samples_per_s", "time/rollout", "time/update", "time/checkpoint"):
        assert k in rows[0], k
    assert list((run / "tb").glob("events.out.tfevents.*"))
    assert (run / "checkpoints" / "iter-000001" / "model.safetensors").is_file()
    assert "1 iterations" in capsys.readouterr().out


def test_resume_after_sigkill_loses_at_most_the_iteration_in_progress(tmp_path):
    runs = tmp_path / "runs"
    run = runs / "k"
    args = ["--iterations", "40", "--checkpoint-every", "1", "--keep-checkpoints", "2", "--run-root", str(runs),
            "--run-name", "k", *TINY_ONLINE]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    # the torchrun entry point (one process here): python -m navol.cli train online
    proc = subprocess.Popen([sys.executable, "-m", "navol.cli", "train", "online", *args], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 240
        while not (run / "checkpoints" / "iter-000002").is_dir():
            assert proc.poll() is None, "training exited early"
            assert time.time() < deadline, "no checkpoint in time"
            time.sleep(0.2)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    ck = sorted(p.name for p in (run / "checkpoints").iterdir() if p.name.startswith("iter-"))
    done = int(ck[-1].split("-")[1])
    assert done >= 2
    logged = [json.loads(x)["step"] for x in (run / "metrics.jsonl").read_text().splitlines() if x.strip()]
    assert max(logged) <= done + 1  # at most the iteration in progress is lost
    assert main(["train", "online", "--resume", str(run), "--iterations", str(done + 1), "--no-progress"]) == 0
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines() if x.strip()]
    assert rows[-1]["step"] == done + 1
    steps = [r["step"] for r in rows]
    assert len(steps) == len(set(steps))  # rows logged after the checkpoint were dropped, not duplicated
    final = sorted(p.name for p in (run / "checkpoints").iterdir() if p.name.startswith("iter-"))
    assert final[-1] == f"iter-{done + 1:06d}" and len(final) <= 2
    state = json.loads((run / "checkpoints" / final[-1] / "training_state" / "state.json").read_text())
    assert state["iteration"] == done + 1 and "0" in state["extra"]["ranks"]
    assert json.loads((run / "config.json").read_text())["config"]["iterations"] == done + 1
