import numpy as np
import pytest
import torch

from navol.errors import InputError
from navol.policy.episode_state import EpisodeState, plan_distance

from .conftest import make_obs


def test_plan_distance_is_the_mean_waypoint_distance_and_zero_without_a_previous_plan():
    prev = torch.zeros(2, 3, 3)
    prev[0, :, 0] = torch.tensor([0.1, 0.2, 0.3])
    prev[1] = float("nan")
    cand = torch.zeros(2, 2, 3, 3)
    cand[0, 0, :, 0] = torch.tensor([0.1, 0.2, 0.3])  # the previous plan itself
    cand[0, 1, :, 0] = torch.tensor([0.1, 0.2, 0.3])
    cand[0, 1, :, 1] = torch.tensor([0.3, 0.6, 0.9])  # drifting left: 0.3, 0.6, 0.9 m off
    cand[0, 1, :, 2] = 1.0  # yaw is not a distance
    d = plan_distance(cand, prev)
    np.testing.assert_allclose(d.numpy(), [[0.0, 0.6], [0.0, 0.0]], atol=1e-6)


def test_rows_size_on_the_first_full_call_and_reject_unknown_envs():
    st = EpisodeState()
    with pytest.raises(InputError, match="first plan must cover every env"):
        st.rows(2, np.array([0, 1]), 24)
    idx = st.rows(3, None, 24)
    assert idx.tolist() == [0, 1, 2] and st.plans.shape == (3, 24, 3) and (st.seeds == -1).all()
    assert st.rows(1, np.array([2]), 24).tolist() == [2]
    with pytest.raises(InputError, match="env_ids"):
        st.rows(1, np.array([3]), 24)
    st.remember(idx, torch.ones(3, 24, 3))
    st.reset(np.array([True, False, False]))
    assert torch.isnan(st.previous(torch.tensor([0]))).all() and (st.previous(torch.tensor([1, 2])) == 1).all()
    st.reset()
    assert st.seeds is None and st.plans is None


def test_consistency_picks_the_sample_nearest_the_previous_plan(tiny_policy):
    obs = make_obs(4)
    gen = torch.Generator().manual_seed(2)
    tiny_policy.reset()
    first = tiny_policy.plan(obs, rank=False, num_samples=6, consistency=1.0, generator=gen)
    assert (first.best == 0).all()  # no previous plan: the first sample, as without consistency
    second = tiny_policy.plan(obs, rank=False, num_samples=6, consistency=1.0, generator=gen)
    want = plan_distance(second.candidates, first.trajectory).argmin(dim=1)
    assert torch.equal(second.best, want) and (want != 0).any()
    np.testing.assert_array_equal(tiny_policy.episode.previous(torch.arange(4)).numpy(), second.trajectory.numpy())
    # with the critic, the choice trades value against distance
    third = tiny_policy.plan(obs, num_samples=6, consistency=0.5, generator=gen)
    score = third.values - 0.5 * plan_distance(third.candidates, second.trajectory)
    assert torch.equal(third.best, score.argmax(dim=1))
    tiny_policy.reset(np.array([1]))  # a finished episode forgets its plan
    assert torch.isnan(tiny_policy.episode.previous(torch.tensor([1]))).all()
