"""The reserved benchmark seed range."""

import pytest

import navol.bench as bench
from navol.errors import ConfigError


def test_reserved_range_refused_for_training():
    assert bench.RESERVED_SEED_MIN == 1_000_000
    bench.check_training_seeds(range(0, 50))
    bench.check_training_seeds([3, 999_999])
    bench.check_training_seeds(7)
    with pytest.raises(ConfigError, match="train.scene_seed"):
        bench.check_training_seeds(1_000_000, field="train.scene_seed")
    with pytest.raises(ConfigError, match="reserved"):
        bench.check_training_seeds(range(999_990, 1_000_001))
    with pytest.raises(ConfigError, match="reserved"):
        bench.check_training_seeds([5, 1_000_007])
    assert bench.is_reserved_seed(1_000_000) and not bench.is_reserved_seed(999_999)
