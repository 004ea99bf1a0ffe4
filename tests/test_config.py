import argparse
from dataclasses import dataclass, field

import pytest

from navol.config import add_config_args, config_from_args, from_dict, to_dict
from navol.errors import ConfigError


@dataclass(frozen=True)
class Inner:
    a: float = 1.0
    names: tuple[str, ...] = ("x",)


@dataclass(frozen=True)
class Outer:
    n: int = 3
    flag: bool = False
    mode: str = "sum"
    inner: Inner = field(default_factory=Inner)
    rng: tuple[float, float] = (0.25, 1.25)


def test_cli_overrides_every_field():
    p = argparse.ArgumentParser()
    add_config_args(p, Outer)
    args = p.parse_args(["--n", "5", "--flag", "true", "--inner.a", "2.5", "--rng", "0.1,0.2",
                         "--inner.names", "a b"])
    cfg = config_from_args(Outer, args)
    assert cfg == Outer(5, True, "sum", Inner(2.5, ("a", "b")), (0.1, 0.2))
    assert from_dict(Outer, to_dict(cfg)) == cfg


def test_bad_values_name_the_field():
    p = argparse.ArgumentParser()
    add_config_args(p, Outer)
    with pytest.raises(ConfigError, match="Outer.n"):
        config_from_args(Outer, p.parse_args(["--n", "abc"]))
    with pytest.raises(ConfigError, match="unknown"):
        from_dict(Outer, {"zzz": 1})
