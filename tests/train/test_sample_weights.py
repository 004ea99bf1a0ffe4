"""Near-obstacle minibatch weights: the central depth of a sample, its draw probability, the trainer's draws."""

import dataclasses

import numpy as np
import pytest

from navol.errors import ConfigError
from navol.train.config import OfflineConfig
from navol.train.offline import OfflineTrainer
from navol.train.policy_init import build_policy
from navol.train.sample_weights import centre_depth, draw_probabilities
from tests.train.test_offline import _dataset, train_tiny


def test_centre_depth_is_the_median_of_the_central_half_ignoring_missing_returns():
    img = np.zeros((4, 8, 8), np.float32)  # the outer ring (2 px of 8) never counts
    img[0, 2:6, 2:6] = 2.0
    img[1, 2:6, 2:6] = np.arange(16).reshape(4, 4)  # median of 0..15 = 7.5
    img[2, 2:6, 2:6] = 0.3
    img[2, 2:4, 2:6] = np.inf                       # half the window without a return: the rest's median
    img[3, 2:6, 2:6] = np.nan                       # nothing finite: far
    got = centre_depth(img, np.array([3, 0, 1, 2]), chunk=3)  # chunks of 3: the order and values kept
    assert got.dtype == np.float32 and got.tolist() == [np.inf, 2.0, 7.5, pytest.approx(0.3)]


def test_draw_probabilities_weigh_near_samples_and_sum_to_one():
    p = draw_probabilities(np.array([0.2, 0.6, np.inf, 0.49]), 0.5, 4.0)
    assert p.sum() == pytest.approx(1.0) and p.tolist() == pytest.approx([0.4, 0.1, 0.1, 0.4])


def test_the_trainer_draws_near_samples_as_often_as_weighted(tmp_path):
    data = _dataset(tmp_path / "d")                 # 24 samples, 23 valid, depth uniform in [0, 4): none near
    data.arrays["depth"][[1, 5, 9]] = 0.25          # three near ones
    policy = build_policy("cpu-small", finetune_encoder=True, image_size=32)
    base = dataclasses.replace(OfflineConfig(), steps=1, batch_size=1, data=str(tmp_path / "d"))
    assert OfflineTrainer(base, policy, data, progress=False).p is None  # weight 1: uniform draws
    tr = OfflineTrainer(dataclasses.replace(base, near_weight=20.0), policy, data, progress=False)
    assert tr.p[np.isin(tr.indices, [1, 5, 9])].sum() == pytest.approx(3 * 20 / (3 * 20 + 20))
    share = np.mean([np.isin(tr._draw(), [1, 5, 9]).all() for _ in range(400)])
    assert 0.68 < share < 0.82                       # 0.75 expected


def test_near_weights_train_from_the_cli_and_bad_values_name_the_field(tmp_path):
    assert (train_tiny(tmp_path, "near", "--near-weight", "4", "--near-depth", "2.5") / "model.safetensors").is_file()
    for field, value in (("near_weight", 0.0), ("near_depth", -1.0)):
        with pytest.raises(ConfigError, match=field):
            OfflineConfig(**{field: value})
