"""The learner on the real cpu-small NavPolicy with synthetic tokens (no env needed)."""

import torch

from navol.train.policy_init import build_policy, load_policy_weights, save_policy
from navol.train.learner import Learner, LearnerConfig
from navol.train.storage import RolloutStorage, StorageSpec


def _filled(policy, T=3, N=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    pc = policy.cfg
    st = RolloutStorage(StorageSpec(T, N, (pc.num_tokens, pc.d_model), goal_dim=2, horizon=pc.horizon))
    for _ in range(T):
        steps = torch.rand(N, pc.horizon, 1, generator=g) * 0.2
        expert = torch.cat([steps.cumsum(1), torch.zeros(N, pc.horizon, 2)], dim=2)
        st.add(torch.randn(N, pc.num_tokens, pc.d_model, generator=g), torch.randn(N, 2, generator=g),
               expert, -torch.rand(N, generator=g), torch.tensor([True, True, True, False]),
               torch.zeros(N, dtype=torch.bool))
    return st


def test_update_trains_denoiser_only_and_resumes_bit_exactly(tmp_path):
    torch.manual_seed(0)
    policy = build_policy("cpu-small")
    enc0 = {k: v.clone() for k, v in policy.rgbd_encoder.state_dict().items()}
    den0 = {k: v.clone() for k, v in policy.denoiser.state_dict().items()}
    learner = Learner(policy, LearnerConfig(lr=1e-3, max_grad_norm=1.0))
    st = _filled(policy)
    m = learner.update(st, batch_size=4, epochs=2, generator=torch.Generator().manual_seed(1),
                       noise_generator=torch.Generator().manual_seed(2))
    assert m["steps"] == 2 * 3 and m["samples"] == 2 * 12 and torch.isfinite(torch.tensor(m["loss"]))
    assert all(torch.equal(enc0[k], v) for k, v in policy.rgbd_encoder.state_dict().items())  # frozen
    assert any(not torch.equal(den0[k], v) for k, v in policy.denoiser.state_dict().items())

    from navol.policy import TrainingState
    save_policy(policy, tmp_path / "ck", TrainingState(iteration=1, optimizer=learner.state_dict()))
    policy2 = build_policy("cpu-small")
    learner2 = Learner(policy2, LearnerConfig(lr=1e-3, max_grad_norm=1.0))
    ts = load_policy_weights(policy2, tmp_path / "ck")
    learner2.load_state_dict(ts.optimizer)
    for lr_, pol in ((learner, policy), (learner2, policy2)):
        lr_.update(_filled(pol, seed=3), batch_size=12, epochs=1, generator=torch.Generator().manual_seed(4),
                   noise_generator=torch.Generator().manual_seed(5))
    for (k, a), b in zip(policy.state_dict().items(), policy2.state_dict().values()):
        assert torch.equal(a, b), k
