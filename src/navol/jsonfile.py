"""Reading a JSON file with an error that names it, for every part that loads one.

Run configs, dataset manifests, benchmark manifests and results files are JSON. A file
that is not UTF-8 JSON raises the caller's error type (``ConfigError`` for a run config,
``InputError`` for the others) with the path, what the file is, and what to do about it.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

__all__ = ["read_json"]


def read_json(path: str | os.PathLike, error: type[Exception], label: str = "", hint: str = "") -> Any:
    """The parsed content of the JSON file ``path``. A file that is not UTF-8 JSON raises
    ``error("<path>: [<label> is ]not valid JSON (<reason>)<hint>")``."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except ValueError as e:  # json.JSONDecodeError and UnicodeDecodeError are both ValueErrors
        raise error(f"{path}: {label + ' is ' if label else ''}not valid JSON ({e}){hint}") from None
