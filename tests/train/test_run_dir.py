"""Run directories: metrics rows are not duplicated on resume; failed fresh runs leave no directory."""

import json

from navol.train.run_dir import truncate_metrics


def test_truncate_metrics_drops_rows_after_the_checkpoint_and_cut_lines(tmp_path):
    rows = [json.dumps({"step": s, "train/loss": 1.0 / s}) for s in range(1, 8)]
    (tmp_path / "metrics.jsonl").write_text("\n".join(rows) + '\n{"step": 8, "train/lo')  # last line cut by a kill
    assert truncate_metrics(tmp_path, 4) == 4
    kept = [json.loads(x)["step"] for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert kept == [1, 2, 3, 4]
    assert truncate_metrics(tmp_path, 4) == 0
    assert truncate_metrics(tmp_path / "nowhere", 4) == 0
    assert truncate_metrics(tmp_path, 0) == 4 and (tmp_path / "metrics.jsonl").read_text() == ""


def test_fresh_offline_run_failing_in_its_trainer_leaves_no_run_directory(tmp_path, capsys):
    """OfflineTrainer refuses a dataset without valid labels after the run dir was made: it is removed."""
    import numpy as np

    from navol.cli import main
    from tests.train.test_offline import _dataset

    data = tmp_path / "d"
    _dataset(data, steps=2, size=32)
    for shard in data.glob("shard-*.npz"):
        with np.load(shard) as z:
            arrays = {k: z[k] for k in z.files}
        arrays["valid"][:] = False
        np.savez(shard, **arrays)
    runs = tmp_path / "runs"
    assert main(["-q", "train", "offline", "--data", str(data), "--steps", "1", "--image-size", "32",
                 "--run-root", str(runs), "--torch-threads", "1", "--no-progress"]) == 1
    assert "no valid expert labels" in capsys.readouterr().err
    assert not runs.exists() or list(runs.iterdir()) == []
