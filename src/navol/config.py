"""Helpers for frozen configuration dataclasses.

Every NavOL config is a frozen dataclass whose defaults run on CPU. This module
turns any such dataclass into command-line flags (``--field-name VALUE`` for
every field, nested dataclasses as ``--sub.field VALUE``), converts configs to
and from JSON-able dicts, and checks values with errors that name the field.

Each field is documented once, by the comment on its line (continued on comment
lines indented deeper than the field, right below it)::

    rho: float = 0.8  # probability the policy's trajectory is executed
    lr: float = 1e-4  # learning rate of the
                      # optimiser

:func:`field_docs` reads them from the class source; they are the flags' help texts.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import inspect
import json
import re
import textwrap
import typing
from typing import Any, TypeVar

from navol.errors import ConfigError

T = TypeVar("T")

__all__ = [
    "field_docs",
    "add_config_args",
    "config_from_args",
    "to_dict",
    "from_dict",
    "dumps",
    "check",
    "check_range",
    "check_choice",
]


def check(cond: bool, cls_name: str, field: str, message: str) -> None:
    """Raise :class:`ConfigError` naming ``cls_name.field`` unless ``cond``."""
    if not cond:
        raise ConfigError(f"{cls_name}.{field}: {message}")


def check_range(obj: Any, field: str, lo: float | None = None, hi: float | None = None,
                lo_open: bool = False, hi_open: bool = False) -> None:
    """Check ``lo <= obj.field <= hi`` (open ends when asked); error names the field."""
    v = getattr(obj, field)
    name = type(obj).__name__
    if lo is not None:
        ok = v > lo if lo_open else v >= lo
        check(ok, name, field, f"must be {'>' if lo_open else '>='} {lo}, got {v!r}")
    if hi is not None:
        ok = v < hi if hi_open else v <= hi
        check(ok, name, field, f"must be {'<' if hi_open else '<='} {hi}, got {v!r}")


def check_choice(obj: Any, field: str, choices: typing.Iterable[Any]) -> None:
    """Check ``obj.field`` is one of ``choices``; error names the field and the choices."""
    v = getattr(obj, field)
    choices = tuple(choices)
    check(v in choices, type(obj).__name__, field, f"must be one of {choices}, got {v!r}")


_FIELD_LINE = re.compile(r"^    (\w+)\s*:[^#]*#\s*(.*?)\s*$")
_MORE_LINE = re.compile(r"^ {5,}#\s?(.*?)\s*$")


@functools.lru_cache(maxsize=None)
def field_docs(cls: type) -> dict[str, str]:
    """``{field name: its one-line doc}`` from the comments beside the fields of dataclass ``cls``.

    A field's doc is the ``# comment`` on its line plus the comment-only lines right
    below it that are indented deeper than the field. Fields without a comment are
    absent; without source (a frozen app) the result is empty.
    """
    try:
        src = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):
        return {}
    names = {f.name for f in dataclasses.fields(cls)} if dataclasses.is_dataclass(cls) else None
    docs: dict[str, str] = {}
    last = None
    for line in src.splitlines():
        m = _FIELD_LINE.match(line)
        if m and (names is None or m.group(1) in names):
            last = m.group(1)
            docs[last] = m.group(2)
            continue
        more = _MORE_LINE.match(line) if last else None
        if more:
            docs[last] = f"{docs[last]} {more.group(1)}".strip()
        else:
            last = None
    return docs


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _is_dataclass_type(tp: Any) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def _parse_value(tp: Any, text: str) -> Any:
    """Parse ``text`` into the annotated type ``tp`` (bool, int, float, str, tuples, Optional)."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin is typing.Union or (origin is not None and str(origin) == "<class 'types.UnionType'>"):
        non_none = [a for a in args if a is not type(None)]
        if text.lower() in ("none", "null") and len(non_none) < len(args):
            return None
        last_err: Exception | None = None
        for a in non_none:
            try:
                return _parse_value(a, text)
            except (ValueError, TypeError) as e:
                last_err = e
        raise ValueError(f"cannot parse {text!r} as {tp}: {last_err}")
    if origin in (tuple, list):
        items = [t for t in text.replace(",", " ").split() if t]
        if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
            vals = [_parse_value(args[0], t) for t in items]
        elif origin is tuple:
            if len(items) != len(args):
                raise ValueError(f"expected {len(args)} values, got {len(items)}")
            vals = [_parse_value(a, t) for a, t in zip(args, items)]
        else:
            vals = [_parse_value(args[0] if args else str, t) for t in items]
        return tuple(vals) if origin is tuple else vals
    if origin is typing.Literal:
        for a in args:
            if str(a) == text:
                return a
        raise ValueError(f"{text!r} is not one of {args}")
    if tp is bool:
        low = text.lower()
        if low in ("1", "true", "yes", "on"):
            return True
        if low in ("0", "false", "no", "off"):
            return False
        raise ValueError(f"{text!r} is not a boolean")
    if tp is float:
        v = float(text)
        if v != v or v in (float("inf"), float("-inf")):
            raise ValueError(f"must be a finite number, got {text!r}")
        return v
    if tp in (int, str):
        return tp(text)
    raise TypeError(f"unsupported config type {tp}")


def add_config_args(parser: argparse.ArgumentParser, cls: type, prefix: str = "") -> None:
    """Add one ``--prefix.field`` flag per field of dataclass ``cls`` (recursively).

    Flags default to ``argparse.SUPPRESS`` so only fields the user names are
    overridden; the help text is the field's doc (:func:`field_docs`).
    """
    docs = field_docs(cls)
    hints = _hints(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        name = f"{prefix}{f.name}"
        if _is_dataclass_type(tp):
            add_config_args(parser, tp, prefix=f"{name}.")
            continue
        flag = "--" + name.replace("_", "-")
        default = f.default if f.default is not dataclasses.MISSING else "(required)"
        parser.add_argument(flag, dest=f"cfg:{name}", default=argparse.SUPPRESS, metavar="V",
                            help=f"{docs.get(f.name, '')} [default: {default!r}]")


def config_from_args(cls: type[T], args: argparse.Namespace, base: T | None = None) -> T:
    """Build ``cls`` from ``base`` (or defaults) with the flags the user gave applied."""
    overrides = {k[4:]: v for k, v in vars(args).items() if k.startswith("cfg:")}
    cfg = base if base is not None else cls()
    return apply_overrides(cfg, overrides)


def apply_overrides(cfg: T, overrides: dict[str, str]) -> T:
    """Return ``cfg`` with dotted-name string overrides parsed and applied."""
    nested: dict[str, dict[str, str]] = {}
    direct: dict[str, Any] = {}
    hints = _hints(type(cfg))
    for key, text in overrides.items():
        head, _, rest = key.partition(".")
        if head not in hints:
            raise ConfigError(f"{type(cfg).__name__}: unknown field {head!r}")
        if rest:
            nested.setdefault(head, {})[rest] = text
        else:
            try:
                direct[head] = _parse_value(hints[head], text) if isinstance(text, str) else text
            except (ValueError, TypeError) as e:
                raise ConfigError(f"{type(cfg).__name__}.{head}: {e}") from None
    for head, sub in nested.items():
        direct[head] = apply_overrides(getattr(cfg, head), sub)
    return dataclasses.replace(cfg, **direct) if direct else cfg


def to_dict(cfg: Any) -> dict[str, Any]:
    """A JSON-able dict of a (nested) config dataclass; tuples become lists."""
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def _type_ok(tp: Any, value: Any) -> bool:
    """Whether a JSON value fits a plain annotated type (bool, int, float, str, Literal); others pass."""
    if tp is bool:
        return isinstance(value, bool)
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if tp is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if tp is str:
        return isinstance(value, str)
    if typing.get_origin(tp) is typing.Literal:
        return value in typing.get_args(tp)
    if typing.get_origin(tp) in (tuple, list):
        return isinstance(value, (list, tuple))
    return True


def _coerce(tp: Any, value: Any, where: str = "") -> Any:
    if _is_dataclass_type(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected an object of {tp.__name__} fields, got {value!r}")
        return from_dict(tp, value)
    origin = typing.get_origin(tp)
    if origin is typing.Union or str(origin) == "<class 'types.UnionType'>":
        opts = typing.get_args(tp)
        if value is None and type(None) in opts:
            return None
    elif where and not _type_ok(tp, value):
        name = getattr(tp, "__name__", str(tp))
        raise ConfigError(f"{where}: expected {name}, got {type(value).__name__} {value!r}")
    if origin is tuple and isinstance(value, list):
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
        if where and len(args) != len(value):
            raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
        return tuple(_coerce(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if origin is typing.Union:
        for a in typing.get_args(tp):
            if _is_dataclass_type(a) and isinstance(value, dict):
                return from_dict(a, value)
            if typing.get_origin(a) is tuple and isinstance(value, list):
                return _coerce(a, value)
    return value


def from_dict(cls: type[T], data: dict[str, Any]) -> T:
    """Rebuild config ``cls`` from :func:`to_dict` output.

    Unknown keys and values of the wrong JSON type (a string where an int
    belongs, ...) are a :class:`ConfigError` naming ``Class.field``.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{cls.__name__}: expected an object of fields, got {type(data).__name__}")
    hints = _hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise ConfigError(f"{cls.__name__}: unknown fields {sorted(unknown)}")
    kwargs = {k: _coerce(hints[k], v, f"{cls.__name__}.{k}") for k, v in data.items()}
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{cls.__name__}: {e}") from None


def dumps(cfg: Any) -> str:
    """Pretty JSON of a config, keys sorted, for run directories and checkpoints."""
    return json.dumps(to_dict(cfg), indent=2, sort_keys=True)
