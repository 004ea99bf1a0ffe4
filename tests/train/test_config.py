import dataclasses

import pytest

from navol.config import from_dict, to_dict
from navol.errors import ConfigError
from navol.train.config import OnlineConfig, SceneSetConfig, collect_preset, offline_preset, online_preset


def test_paper_preset_matches_reference():
    p = online_preset("paper")
    assert (p.num_steps, p.num_envs, p.rho, p.epochs, p.batch_size) == (128, 256, 0.8, 10, 2048)
    assert (p.lr, p.max_grad_norm, p.critic_weight, p.keep_rollouts) == (1e-5, 0.01, 0.1, 0)
    assert p.finetune_encoder is False and p.rho_mode == "episode"
    assert offline_preset("paper").policy_preset == "paper" and collect_preset("paper").num_envs == 256


def test_round_trip_and_validation():
    cfg = online_preset("cpu-small")
    assert from_dict(OnlineConfig, to_dict(cfg)) == cfg
    with pytest.raises(ConfigError, match="rho"):
        dataclasses.replace(cfg, rho=1.5)
    with pytest.raises(ConfigError, match="rho_mode"):
        dataclasses.replace(cfg, rho_mode="sometimes")
    with pytest.raises(ConfigError, match="preset"):
        online_preset("huge")
    with pytest.raises(ConfigError, match="num_scenes"):
        SceneSetConfig(num_scenes=0)
