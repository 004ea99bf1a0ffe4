import pytest
import torch

from navol.errors import ConfigError
from navol.train.storage import RolloutStorage, StorageSpec


def _fill(st, T, N, offset=0):
    for t in range(T):
        st.add(tokens=torch.full((N, 2, 4), float(offset + t)), goal=torch.zeros(N, 3),
               expert=torch.zeros(N, 24, 3), safety=torch.arange(N).float() + 100 * (offset + t),
               valid=torch.ones(N, dtype=torch.bool), by_expert=torch.zeros(N, dtype=torch.bool))


def test_holds_exactly_T_x_N_and_is_cleared():
    T, N = 5, 3
    st = RolloutStorage(StorageSpec(T, N, (2, 4)))
    assert len(st) == 0
    _fill(st, T, N)
    assert st.full and len(st) == T * N
    with pytest.raises(RuntimeError, match="clear"):
        _fill(st, 1, N)
    seen = torch.cat([mb.safety for mb in st.minibatches(4, epochs=1, generator=torch.Generator().manual_seed(0))])
    expected = torch.tensor([100 * t + n for t in range(T) for n in range(N)]).float()
    assert torch.equal(seen.sort().values, expected.sort().values)  # every entry exactly once
    assert st.num_minibatches(4, 2) == 2 * 4
    assert sum(1 for _ in st.minibatches(4, epochs=2)) == 8
    st.clear()
    assert len(st) == 0 and not st.full
    with pytest.raises(RuntimeError, match="empty"):
        next(st.minibatches(4, 1))


def test_keep_past_rollouts():
    T, N = 2, 2
    st = RolloutStorage(StorageSpec(T, N, (2, 4), keep_rollouts=1))
    for r in range(3):
        _fill(st, T, N, offset=10 * r)
        vals = sorted({float(mb.tokens[i, 0, 0]) for mb in st.minibatches(100, 1) for i in range(len(mb.tokens))})
        want = sorted({float(10 * rr + t) for rr in range(max(0, r - 1), r + 1) for t in range(T)})
        assert vals == want, (r, vals, want)
        assert len(st) == min(r + 1, 2) * T * N
        st.clear()


def test_shape_mismatch_is_an_error():
    st = RolloutStorage(StorageSpec(2, 3, (2, 4)))
    with pytest.raises(ValueError, match="tokens"):
        st.add(tokens=torch.zeros(3, 5), goal=torch.zeros(3, 3), expert=torch.zeros(3, 24, 3),
               safety=torch.zeros(3), valid=torch.ones(3, dtype=torch.bool), by_expert=torch.zeros(3, dtype=torch.bool))


def test_memory_limit_fails_fast_naming_the_knobs():
    spec = StorageSpec(num_steps=128, num_envs=256, token_shape=(128, 384))
    assert spec.total_bytes() > 6e9
    with pytest.raises(ConfigError) as e:
        RolloutStorage(spec, memory_limit_gb=1.0)
    msg = str(e.value)
    for knob in ("num_steps", "num_envs", "memory_limit_gb", "keep_rollouts"):
        assert knob in msg
    RolloutStorage(StorageSpec(4, 2, (2, 4)), memory_limit_gb=1.0)  # small is fine
