"""FrameMemory: the per-env ring of the last M frames' patch tokens (oldest first, blanks before the episode)."""

import pytest
import torch

from navol.errors import InputError
from navol.policy.memory import FrameMemory

N, P, C, M = 3, 2, 4, 3
BLANK = torch.full((P, C), -1.0)


def _frame(v: float) -> torch.Tensor:
    return torch.full((N, P, C), v)


def test_first_push_starts_with_blank_frames_and_the_current_frame_last():
    mem = FrameMemory(M)
    out = mem.push(_frame(1.0), BLANK)
    assert out.shape == (N, M, P, C) and mem.num_envs == N
    assert out[:, :-1].eq(-1).all() and out[:, -1].eq(1).all()
    out = mem.push(_frame(2.0))
    out = mem.push(_frame(3.0))
    assert out[0, :, 0, 0].tolist() == [1.0, 2.0, 3.0]  # oldest first
    out = mem.push(_frame(4.0))
    assert out[0, :, 0, 0].tolist() == [2.0, 3.0, 4.0]  # the oldest falls out


def test_reset_blanks_only_the_listed_envs_by_index_or_mask():
    mem = FrameMemory(M)
    mem.push(_frame(1.0), BLANK)
    mem.reset([1], BLANK)
    out = mem.push(_frame(2.0))
    assert out[1, :, 0, 0].tolist() == [-1.0, -1.0, 2.0] and out[0, :, 0, 0].tolist() == [-1.0, 1.0, 2.0]
    mem.reset(torch.tensor([True, False, False]), BLANK)
    assert mem.buffer[0].eq(-1).all() and not mem.buffer[2].eq(-1).all()
    mem.reset(None, BLANK)
    assert mem.buffer is None and mem.num_envs is None


def test_stored_frames_carry_no_graph_but_the_current_frame_does():
    mem = FrameMemory(2)
    first = _frame(1.0).requires_grad_()
    mem.push(first, BLANK)
    cur = _frame(2.0).requires_grad_()
    out = mem.push(cur)
    out.sum().backward()
    assert cur.grad is not None and cur.grad.eq(1).all() and first.grad is None
    assert not mem.buffer.requires_grad


def test_misuse_raises():
    with pytest.raises(ValueError, match="blank"):
        FrameMemory(M).push(_frame(0.0))
    mem = FrameMemory(M)
    mem.push(_frame(0.0), BLANK)
    with pytest.raises(InputError, match="reset"):
        mem.push(torch.zeros(N + 1, P, C))


def test_push_of_some_envs_updates_only_their_rows():
    mem = FrameMemory(M)
    mem.push(_frame(1.0), BLANK)
    out = mem.push(torch.full((2, P, C), 2.0), env_ids=[2, 0])
    assert out.shape == (2, M, P, C) and out[:, :, 0, 0].tolist() == [[-1.0, 1.0, 2.0]] * 2
    assert mem.buffer[1, :, 0, 0].tolist() == [-1.0, -1.0, 1.0]  # env 1 was not pushed
    assert mem.buffer[0, :, 0, 0].tolist() == [-1.0, 1.0, 2.0] == mem.buffer[2, :, 0, 0].tolist()
    with pytest.raises(InputError, match="env_ids"):
        mem.push(torch.zeros(2, P, C), env_ids=[0])
    with pytest.raises(InputError, match="env_ids"):
        mem.push(torch.zeros(1, P, C), env_ids=[N])
    with pytest.raises(InputError, match="first step"):
        FrameMemory(M).push(torch.zeros(1, P, C), env_ids=[0])


def test_encode_many_equals_encode_per_batch_with_its_own_memory(tiny_policy):
    """Several sessions encoded in one call get the tokens (and memories) they get alone, over
    steps, with different batch sizes and image sizes."""
    import torch

    from tests.policy.conftest import make_obs

    pol = tiny_policy
    shapes = [(1, 24, 32), (3, 32, 32), (2, 48, 40)]
    memories = [None] * len(shapes)
    alone = [None] * len(shapes)
    with torch.no_grad():
        for step in range(3):
            obs = [make_obs(n, h, w, seed=10 * step + k) for k, (n, h, w) in enumerate(shapes)]
            tokens, memories = pol.encode_many(obs, memories)
            for k, o in enumerate(obs):
                pol.memory.buffer = alone[k]
                ref = pol.encode(o)
                alone[k] = pol.memory.buffer
                assert tokens[k].shape == ref.shape
                torch.testing.assert_close(tokens[k], ref, atol=1e-5, rtol=1e-4)
                torch.testing.assert_close(memories[k], alone[k], atol=1e-5, rtol=1e-4)
    pol.memory.buffer = None
    with pytest.raises(InputError, match="2 observations but 1 memories"):
        pol.encode_many(obs[:2], memories[:1])


def test_a_strided_memory_reads_every_kth_of_the_frames_it_keeps():
    mem = FrameMemory(3, stride=2)  # frames t-4, t-2, t
    assert mem.span == 5
    out = mem.push(_frame(1.0), BLANK)
    assert out.shape == (N, 3, P, C) and mem.buffer.shape == (N, 5, P, C)
    for v in (2.0, 3.0, 4.0):
        out = mem.push(_frame(v))
    assert out[0, :, 0, 0].tolist() == [-1.0, 2.0, 4.0]  # the step before frame 1 was blank
    out = mem.push(_frame(5.0))
    assert out[0, :, 0, 0].tolist() == [1.0, 3.0, 5.0]
    out = mem.push(_frame(6.0)[:1], env_ids=torch.tensor([1]))  # one env's row: the same reading
    assert out[0, :, 0, 0].tolist() == [2.0, 4.0, 6.0]
    with pytest.raises(ValueError, match="stride"):
        FrameMemory(3, stride=0)
