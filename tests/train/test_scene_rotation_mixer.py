import numpy as np
import pytest

from navol.errors import CheckpointError, ConfigError
from navol.train.config import SceneSetConfig
from navol.train.distributed import DistContext
from navol.train.mixer import ExecutionMixer
from navol.train.scene_rotation import SceneSchedule, scene_pool


def test_ranks_get_disjoint_scene_shares_and_rotation_is_resumable():
    cfg = SceneSetConfig(num_scenes=10, scenes_per_build=2, rotate_every=3)
    s0, s1 = (SceneSchedule(cfg, DistContext(rank=r, world_size=2), seed=1) for r in (0, 1))
    assert {x.seed for x in s0.share}.isdisjoint({x.seed for x in s1.share})
    assert sorted(x.seed for x in s0.share + s1.share) == list(range(10))
    assert [p.style for p in scene_pool(cfg)[:3]] == ["home", "office", "cluttered"]
    assert not s0.advance(1) and not s0.advance(2)
    seen = set()
    for it in range(3, 40, 3):
        assert s0.advance(it)
        seen.update(x.seed for x in s0.specs())
        assert len(s0.specs()) == 2 and set(s0.specs()) <= set(s0.share)
    assert seen == {x.seed for x in s0.share}  # rotation visits the whole share
    state = s0.state()
    again = SceneSchedule(cfg, DistContext(rank=0, world_size=2), seed=1)
    again.load_state(state)
    assert again.advance(42) == s0.advance(42) and again.specs() == s0.specs()
    with pytest.raises(CheckpointError, match="rank layout"):
        s1.load_state(state)


def test_benchmark_seeds_are_refused():
    from navol.bench import RESERVED_SEED_MIN
    with pytest.raises(ConfigError, match="held-out"):
        SceneSetConfig(seed=RESERVED_SEED_MIN - 5, num_scenes=10)


@pytest.mark.parametrize("mode", ["episode", "step"])
def test_mixer_draws_per_episode_or_per_step(mode):
    m = ExecutionMixer(0.5, mode, 400, np.random.default_rng(0))
    a, b = m.choose(), m.choose()
    assert 0.4 < a.mean() < 0.6
    assert np.array_equal(a, b) == (mode == "episode")
    m.episodes_started(np.arange(200))
    c = m.choose()
    if mode == "episode":
        assert np.array_equal(c[200:], b[200:]) and not np.array_equal(c[:200], b[:200])
    assert ExecutionMixer(1.0, mode, 5, np.random.default_rng(0)).choose().all()
    assert not ExecutionMixer(0.0, mode, 5, np.random.default_rng(0)).choose().any()
