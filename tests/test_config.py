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


@dataclass(frozen=True)
class Documented:
    rate: float = 0.5  # how often [1/s]
    span: int = 3  # a doc that goes on
                   # on the next line, indented deeper than the field
    # a plain comment above a field is not its doc
    bare: int = 0
    inner: Inner = field(default_factory=Inner)  # nested settings

    def method(self) -> int:
        rate: int = 1  # a local variable, not a field doc
        return rate


def test_field_docs_read_the_comments_beside_the_fields():
    from navol.config import field_docs
    assert field_docs(Documented) == {"rate": "how often [1/s]", "inner": "nested settings",
                                      "span": "a doc that goes on on the next line, indented deeper than the field"}
    assert field_docs(Inner) == {}


def test_field_docs_are_the_help_texts(capsys):
    p = argparse.ArgumentParser()
    add_config_args(p, Documented)
    text = " ".join(p.format_help().split())
    assert "how often [1/s] [default: 0.5]" in text and "on the next line, indented deeper than the field" in text


def test_field_docs_without_source_are_empty():
    from navol.config import field_docs
    made = type("Made", (), {"__module__": "nowhere_module"})
    assert field_docs(dataclass(frozen=True)(made)) == {}


def _config_classes():
    import dataclasses
    import importlib
    import inspect
    import pkgutil

    import navol
    for m in pkgutil.walk_packages(navol.__path__, "navol."):
        if m.name.endswith("__main__"):
            continue
        mod = importlib.import_module(m.name)
        for name, obj in vars(mod).items():
            if (inspect.isclass(obj) and dataclasses.is_dataclass(obj) and obj.__module__ == mod.__name__
                    and name.endswith("Config")):
                yield obj


def test_every_config_field_is_documented_by_its_comment():
    import dataclasses
    import typing

    from navol.config import field_docs
    missing = []
    classes = list(_config_classes())
    assert len(classes) > 40
    for cls in classes:
        hints = typing.get_type_hints(cls)
        docs = field_docs(cls)
        missing += [f"{cls.__module__}.{cls.__name__}.{f.name}" for f in dataclasses.fields(cls)
                    if f.name not in docs and not dataclasses.is_dataclass(hints[f.name])]
        assert not hasattr(cls, "__field_docs__"), f"{cls.__name__}: field docs belong in the field comments"
    assert missing == []
