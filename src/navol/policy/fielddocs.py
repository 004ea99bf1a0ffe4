"""``__field_docs__`` from the one-line comments beside config fields (for ``--help``)."""

from __future__ import annotations

import inspect
import re

__all__ = ["comment_docs"]

_FIELD = re.compile(r"^\s+(\w+)\s*:[^#]*#\s*(.+?)\s*$")


def comment_docs(cls: type) -> type:
    """Class decorator: ``cls.__field_docs__[name]`` = the ``# comment`` on the field's line."""
    try:
        src = inspect.getsource(cls)
    except (OSError, TypeError):  # source not available (frozen app): no help texts
        return cls
    docs = {m.group(1): m.group(2) for m in map(_FIELD.match, src.splitlines()) if m}
    cls.__field_docs__ = {**docs, **getattr(cls, "__field_docs__", {})}
    return cls
