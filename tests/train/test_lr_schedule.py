"""The learning-rate schedule: its values, the rates an offline run uses, resume on the same curve."""

import dataclasses
import json
import math

import pytest
import torch

from navol.errors import ConfigError
from navol.train.config import OfflineConfig
from navol.train.lr_schedule import lr_factor
from navol.train.offline import OfflineTrainer
from navol.train.policy_init import build_policy
from tests.train.test_offline import _dataset, train_tiny


def test_cosine_anneals_from_one_to_near_zero_and_constant_stays():
    assert [lr_factor("constant", t, 4) for t in range(4)] == [1.0] * 4
    got = [lr_factor("cosine", t, 4) for t in range(4)]
    assert got == pytest.approx([1.0, 0.5 + 0.5 * math.sqrt(0.5), 0.5, 0.5 - 0.5 * math.sqrt(0.5)])
    assert 0 < lr_factor("cosine", 3881, 3882) < 1e-6  # the last update of the recipe's prior is tiny
    assert all(a > b for a, b in zip(got, got[1:]))
    with pytest.raises(ValueError, match="cosine"):
        lr_factor("linear", 0, 4)
    with pytest.raises(ValueError, match=r"\[0, 4\)"):
        lr_factor("cosine", 4, 4)


def _cfg(tmp_path, **kw):
    return dataclasses.replace(OfflineConfig(), steps=4, batch_size=8, checkpoint_every=2, log_every=1, lr=1e-3,
                               data=str(tmp_path / "d"), lr_schedule="cosine", **kw)


def _trainer(tmp_path, data, run_dir=None):
    policy = build_policy("cpu-small", finetune_encoder=True, image_size=32, seed=0)
    return OfflineTrainer(_cfg(tmp_path), policy, data, run_dir=run_dir, progress=False)


def test_an_offline_run_steps_at_the_scheduled_rates_and_resumes_on_the_curve(tmp_path):
    data = _dataset(tmp_path / "d")
    (tmp_path / "run").mkdir()
    tr = _trainer(tmp_path, data, tmp_path / "run")
    seen = []
    step = tr.learner.step
    tr.learner.step = lambda *a, **k: (seen.append(tr.learner.optimizer.param_groups[0]["lr"]), step(*a, **k))[1]
    tr.run()
    assert seen == pytest.approx([1e-3 * lr_factor("cosine", t, 4) for t in range(4)])
    logged = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert [r["train/lr"] for r in logged if "train/lr" in r] == pytest.approx(seen)
    tr2 = _trainer(tmp_path, data)
    tr2.resume(tr.ckpt.list()[0][1])  # from step 2: the rates of steps 3 and 4, the same weights
    tr2.run()
    for k, v in tr.policy.state_dict().items():
        assert torch.equal(v, tr2.policy.state_dict()[k]), k


def test_lr_schedule_is_validated_and_reaches_the_cli(tmp_path):
    with pytest.raises(ConfigError, match="lr_schedule"):
        OfflineConfig(lr_schedule="linear")
    ck = train_tiny(tmp_path, "cos", "--lr-schedule", "cosine")
    logged = [json.loads(line) for line in (ck.parents[1] / "metrics.jsonl").read_text().splitlines()]
    lr = OfflineConfig().lr
    assert [r["train/lr"] for r in logged if "train/lr" in r] == pytest.approx([lr * (1 + 0.5) / 2])  # steps 1-2 of 2
