"""The reserved benchmark seed range and the guard that keeps it out of training."""

import pytest

import navol.bench as bench
import navol.seeds as seeds
from navol.errors import ConfigError


def test_reserved_range_refused_for_training():
    assert seeds.RESERVED_SEED_MIN == 1_000_000
    seeds.check_training_seeds(range(0, 50))
    seeds.check_training_seeds([3, 999_999])
    seeds.check_training_seeds(7)
    with pytest.raises(ConfigError, match="train.scene_seed"):
        seeds.check_training_seeds(1_000_000, field="train.scene_seed")
    with pytest.raises(ConfigError, match="reserved"):
        seeds.check_training_seeds(range(999_990, 1_000_001))
    with pytest.raises(ConfigError, match="reserved"):
        seeds.check_training_seeds([5, 1_000_007])
    assert seeds.is_reserved_seed(1_000_000) and not seeds.is_reserved_seed(999_999)


def test_bench_reexports_the_same_guard():
    assert bench.RESERVED_SEED_MIN is seeds.RESERVED_SEED_MIN
    assert bench.check_training_seeds is seeds.check_training_seeds


def test_training_generation_refuses_reserved_seeds_without_generating(monkeypatch):
    """The second line of defence: a spec built past the config check is refused before generation."""
    import navol.scenes.procedural as procedural
    from navol.train.scene_rotation import SceneSpec, generate_scenes

    def boom(*a, **k):  # pragma: no cover - must not be reached
        raise AssertionError("a reserved scene was generated")

    monkeypatch.setattr(procedural, "generate_scene", boom)
    with pytest.raises(ConfigError, match="training scene seed.*reserved"):
        generate_scenes([SceneSpec("home", 3), SceneSpec("home", 1_000_003)])


def test_scene_set_config_guard_is_not_optional():
    """No import fallback: the config module imports the guard directly (fails closed)."""
    import inspect

    import navol.train.config as tc
    from navol.train.config import SceneSetConfig

    assert tc.check_training_seeds is seeds.check_training_seeds
    assert "ImportError" not in inspect.getsource(tc)
    with pytest.raises(ConfigError, match="SceneSetConfig.seed.*reserved"):
        SceneSetConfig(seed=999_999, num_scenes=2)
    SceneSetConfig(seed=999_990, num_scenes=10)  # 999_990..999_999: the last free seeds
