"""The weight average: its decay schedule, its recursion, and offline runs that save it and resume exactly."""

import dataclasses

import pytest
import torch
from torch import nn

from navol.errors import CheckpointError, ConfigError
from navol.policy.checkpoint import load_checkpoint
from navol.train.config import OfflineConfig
from navol.train.offline import OfflineTrainer
from navol.train.policy_init import build_policy
from navol.train.weight_average import WeightAverage, ema_decay
from tests.train.test_offline import _dataset, acts_finitely, train_tiny


def test_the_decay_warms_up_and_is_capped():
    assert ema_decay(0, 0.75) == 0.0
    assert ema_decay(1, 0.75) == pytest.approx(1 - 2 ** -0.75)  # 0.405: the first steps barely keep the init
    assert ema_decay(3882, 0.75) == pytest.approx(1 - 3883 ** -0.75) and 0.997 < ema_decay(3882, 0.75) < 0.999
    assert ema_decay(10 ** 9, 0.75) == 0.9999


def test_the_average_follows_its_recursion_and_applied_swaps_the_weights_back():
    net = nn.Sequential(nn.Linear(2, 3), nn.BatchNorm1d(3))
    avg = WeightAverage(net, power=1.0)
    want = {k: v.clone() for k, v in net.state_dict().items() if v.is_floating_point()}
    for step in (1, 2, 3):
        with torch.no_grad():
            net[0].weight.add_(1.0)
            net[1].num_batches_tracked += 1  # an integer buffer: not averaged
        avg.update(net)
        d = ema_decay(step, 1.0)
        for k in want:
            want[k] = d * want[k] + (1 - d) * net.state_dict()[k]
    assert set(avg.average) == set(want) and "1.num_batches_tracked" not in avg.average
    for k in want:
        torch.testing.assert_close(avg.average[k], want[k])
    trained = net[0].weight.clone()
    with avg.applied(net):
        torch.testing.assert_close(net[0].weight, want["0.weight"])
    assert torch.equal(net[0].weight, trained)


def _cfg(tmp_path, **kw):
    return dataclasses.replace(OfflineConfig(), steps=4, batch_size=8, checkpoint_every=2, log_every=1,
                               data=str(tmp_path / "d"), ema_power=0.75, **kw)


def test_an_offline_run_saves_the_average_and_resumes_to_the_same_weights(tmp_path):
    data = _dataset(tmp_path / "d")
    torch.manual_seed(0)
    policy = build_policy("cpu-small", finetune_encoder=True, image_size=32, seed=0)
    (tmp_path / "run").mkdir()
    tr = OfflineTrainer(_cfg(tmp_path), policy, data, run_dir=tmp_path / "run", progress=False)
    tr.run()
    final = tr.ckpt.list()[-1][1]
    saved, st = load_checkpoint(final)
    for k, v in saved.state_dict().items():  # the model is the average; the trained weights ride along
        if k in tr.average.average:
            torch.testing.assert_close(v, tr.average.average[k])
            assert torch.equal(st.weights[k], policy.state_dict()[k])
    assert any(not torch.equal(saved.state_dict()[k], policy.state_dict()[k]) for k in tr.average.average)
    assert st.extra["ema_steps"] == 4
    policy2 = build_policy("cpu-small", finetune_encoder=True, image_size=32, seed=0)
    tr2 = OfflineTrainer(_cfg(tmp_path), policy2, data, progress=False)
    tr2.resume(tr.ckpt.list()[0][1])  # step 2 -> 4: the same trained weights and the same average
    tr2.run()
    for k, v in policy.state_dict().items():
        assert torch.equal(v, policy2.state_dict()[k]), k
    for k, v in tr.average.average.items():
        torch.testing.assert_close(v, tr2.average.average[k], rtol=0, atol=1e-7)
    plain = OfflineTrainer(dataclasses.replace(_cfg(tmp_path), ema_power=0.0),
                           build_policy("cpu-small", finetune_encoder=True, image_size=32), data, progress=False)
    with pytest.raises(CheckpointError, match="ema_power"):  # a run resumes with the average it was saved with
        plain.resume(final)


def test_ema_power_is_validated_and_reaches_the_cli(tmp_path):
    with pytest.raises(ConfigError, match="ema_power"):
        OfflineConfig(ema_power=-1.0)
    policy, st = load_checkpoint(train_tiny(tmp_path, "ema", "--ema-power", "0.75"))
    assert st.weights is not None and st.extra["ema_steps"] == 2
    assert acts_finitely(policy)
