"""Checked ``type=`` converters for command-line flags.

argparse calls them on the text of a flag; a bad value becomes argparse's
usual one-line ``error: argument --flag: ...`` and exit code 2, before any work
starts. Each converter's name says what it accepts.
"""

from __future__ import annotations

import argparse
import math

__all__ = ["int_at_least", "positive_int", "nonneg_int", "finite_float", "positive_float", "nonneg_float"]


def int_at_least(lo: int):
    """A converter accepting integers ``>= lo``."""
    def conv(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"must be >= {lo}, got {v}")
        return v
    conv.__name__ = f"int >= {lo}"
    return conv


#: Integers >= 1.
positive_int = int_at_least(1)
#: Integers >= 0.
nonneg_int = int_at_least(0)


def _float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return v


def finite_float(text: str) -> float:
    """A finite float (no nan / inf)."""
    return _float(text)


def positive_float(text: str) -> float:
    """A finite float > 0."""
    v = _float(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {v:g}")
    return v


def nonneg_float(text: str) -> float:
    """A finite float >= 0."""
    v = _float(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {v:g}")
    return v
