import json
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file

from navol.errors import CheckpointError
from navol.policy.checkpoint import TrainingState, load_checkpoint, save_checkpoint
from navol.policy.policy import NavPolicy

from .conftest import make_obs, tiny_config

FIXTURE = Path(__file__).parent / "fixtures" / "tiny_policy"


def _trained(seed=0):
    torch.manual_seed(seed)
    pol = NavPolicy(tiny_config())
    opt = torch.optim.Adam(pol.trainable_parameters(), lr=1e-3)
    obs = make_obs(2)
    tok = pol.encode(obs)
    out = pol.loss(tok, pol.goal_features(obs), torch.zeros(2, 24, 3), torch.zeros(2), torch.ones(2, dtype=bool))
    out["loss"].backward()
    opt.step()
    return pol, opt


def test_save_load_bit_exact_with_training_state(tmp_path):
    pol, opt = _trained()
    ts = TrainingState(iteration=7, optimizer=opt.state_dict(), torch_rng=torch.get_rng_state(),
                       numpy_rng=np.random.default_rng(3).bit_generator.state, extra={"lr": 1e-3})
    save_checkpoint(tmp_path / "ck", pol, ts)
    save_checkpoint(tmp_path / "ck", pol, ts)  # overwrite in place
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ck"]  # no temp dirs left
    meta = json.loads((tmp_path / "ck" / "config.json").read_text())
    assert meta["schema_version"] == 2
    q, ts2 = load_checkpoint(tmp_path / "ck")
    sd1, sd2 = pol.state_dict(), q.state_dict()
    assert sd1.keys() == sd2.keys() and all(torch.equal(sd1[k], sd2[k]) for k in sd1)
    assert "preprocess.rgb_mean" in sd2  # the normaliser travels in the weights
    assert q.cfg == pol.cfg and ts2.iteration == 7 and ts2.extra == {"lr": 1e-3}
    assert torch.equal(ts2.torch_rng, ts.torch_rng)
    g = np.random.default_rng(0)
    g.bit_generator.state = ts2.numpy_rng
    assert g.random() == np.random.default_rng(3).random()
    opt2 = torch.optim.Adam(q.trainable_parameters(), lr=1e-3)
    opt2.load_state_dict(ts2.optimizer)
    s1, s2 = opt.state_dict()["state"], opt2.state_dict()["state"]
    assert all(torch.equal(s1[i]["exp_avg"], s2[i]["exp_avg"]) for i in s1)
    q.eval(), pol.eval()
    pol.reset()
    obs = make_obs(2)
    a = pol.sample(pol.encode(obs), torch.ones(2, 2), 2, generator=torch.Generator().manual_seed(1))
    b = q.sample(q.encode(obs), torch.ones(2, 2), 2, generator=torch.Generator().manual_seed(1))
    assert torch.equal(a, b)


def test_strict_loading_names_bad_keys(tmp_path):
    pol, _ = _trained()
    save_checkpoint(tmp_path / "ck", pol)
    path = tmp_path / "ck" / "model.safetensors"
    sd = load_file(str(path))
    sd.pop("denoiser.action_head.bias")
    sd["denoiser.extra.weight"] = torch.zeros(1)
    sd["denoiser.critic_head.weight"] = torch.zeros(1, 7)
    save_file(sd, str(path))
    with pytest.raises(CheckpointError) as e:
        load_checkpoint(tmp_path / "ck")
    msg = str(e.value)
    assert "missing (1): denoiser.action_head.bias" in msg
    assert "unexpected (1): denoiser.extra.weight" in msg
    assert "denoiser.critic_head.weight: checkpoint (1, 7) vs model (1, 32)" in msg


def test_bad_schema_version(tmp_path):
    pol, _ = _trained()
    save_checkpoint(tmp_path / "ck", pol)
    cfg = tmp_path / "ck" / "config.json"
    meta = json.loads(cfg.read_text())
    meta["schema_version"] = 99
    cfg.write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="schema_version 99"):
        load_checkpoint(tmp_path / "ck")
    with pytest.raises(CheckpointError, match="no config.json"):
        load_checkpoint(tmp_path)


def test_committed_fixture_still_loads():
    """Old checkpoints must keep loading: regenerate only with a schema bump (see fixtures/README)."""
    pol, ts = load_checkpoint(FIXTURE)
    expected = json.loads((FIXTURE / "expected.json").read_text())
    assert ts.iteration == expected["iteration"]
    obs = make_obs(2, seed=5)
    tok = pol.eval().encode(obs)
    out = pol.sample(tok, torch.tensor([[1.0, 0.5], [2.0, -1.0]]), 2, generator=torch.Generator().manual_seed(0))
    val = pol.critic(tok, out)
    np.testing.assert_allclose(out.numpy(), np.array(expected["sample"], np.float32), atol=1e-4)
    np.testing.assert_allclose(val.numpy(), np.array(expected["critic"], np.float32), atol=1e-4)


def test_version_1_checkpoint_loads_with_navdps_target_encoding(tmp_path):
    """Checkpoints written before config.target were trained with NavDP's encoding and uniform loss."""
    from navol.policy.trajectory import NAVDP_TARGET
    pol, _ = _trained()
    save_checkpoint(tmp_path / "ck", pol)
    meta = json.loads((tmp_path / "ck" / "config.json").read_text())
    meta["schema_version"] = 1
    del meta["config"]["target"]
    for k in ("near_waypoints", "near_weight"):
        del meta["config"]["loss"][k]
    (tmp_path / "ck" / "config.json").write_text(json.dumps(meta))
    q, _ = load_checkpoint(tmp_path / "ck")
    assert q.cfg.target == NAVDP_TARGET and q.cfg.loss.near_weight == 1.0


def test_a_loaded_checkpoint_computes_the_same_training_loss(tmp_path):
    """load_checkpoint builds the network on the meta device; the diffusion schedule (not a
    module) must still hold real numbers, so fine-tuning a loaded policy works."""
    pol, _ = _trained()
    save_checkpoint(tmp_path / "ck", pol)
    q, _ = load_checkpoint(tmp_path / "ck")
    obs = make_obs(2)
    losses = []
    for p in (pol, q):
        p.reset()
        tok = p.encode(obs)
        out = p.loss(tok, p.goal_features(obs), torch.zeros(2, 24, 3), torch.zeros(2), torch.ones(2, dtype=bool),
                     generator=torch.Generator().manual_seed(4))
        losses.append(out["loss"].detach())
    assert torch.isfinite(losses[1]) and torch.allclose(losses[0], losses[1])
