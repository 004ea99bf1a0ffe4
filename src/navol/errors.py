"""Exception types shared by every part of NavOL.

Each error names what was wrong and where (a file, a field, a scene), so a
user can act on it without reading a traceback.
"""

from __future__ import annotations


class NavolError(Exception):
    """Base class of every error NavOL raises on purpose."""


class ConfigError(NavolError, ValueError):
    """A configuration field has an invalid value; the message names the field."""


class SceneError(NavolError):
    """A scene file or mesh cannot be used; the message names the file and the problem."""

    def __init__(self, source: str, problem: str):
        self.source = str(source)
        self.problem = problem
        super().__init__(f"{self.source}: {problem}")


class PlanningError(NavolError):
    """The expert could not plan (unreachable goal, no free space, no pairs found)."""


class CheckpointError(NavolError):
    """A checkpoint is missing, corrupt, or does not match the model."""


class InputError(NavolError, ValueError):
    """An observation or request has the wrong shape, dtype, unit or frame."""


class NotFoundError(NavolError, KeyError):
    """A named item (a scene level, a benchmark scene) does not exist; the message names the choices.

    Also a ``KeyError`` so lookups keep their usual contract; ``str()`` is the
    plain message (not ``KeyError``'s quoted repr).
    """

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""
