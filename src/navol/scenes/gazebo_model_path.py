"""Where Gazebo finds models and meshes: ``model://`` URIs, model directories, model.config.

The ``GAZEBO_MODEL_PATH`` convention (gazebosim.org, "Model structure and
requirements"; sdformat.org/spec, ``include/uri``): a model ``NAME`` is the
directory ``DIR/NAME`` of the first search directory that holds it, with a
``model.config`` whose ``<sdf>`` entries name the model file (the highest
``version`` wins) or, without one, a ``model.sdf``. ``model://NAME/PATH`` is a
file inside it. Used by :mod:`navol.scenes.sdf`.
"""

from __future__ import annotations

import logging
import os
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from navol.errors import SceneError

logger = logging.getLogger(__name__)

__all__ = ["ModelPath", "read_xml", "model_file", "ENV_PATHS"]

#: environment variables holding model directories (os.pathsep-separated), Gazebo classic then gz-sim
ENV_PATHS = ("GAZEBO_MODEL_PATH", "GZ_SIM_RESOURCE_PATH", "IGN_GAZEBO_RESOURCE_PATH")
_BARE_AMP = re.compile(rb"&(?!(?:[A-Za-z][A-Za-z0-9]*|#[0-9]+|#x[0-9A-Fa-f]+);)")


def read_xml(path: Path) -> ET.Element:
    """Root element of an XML file; SceneError with the line number if malformed.

    A bare ``&`` (which TinyXML, Gazebo classic's parser, accepts) is read as ``&amp;``
    with a warning; any other XML error is a SceneError.
    """
    try:
        data = path.read_bytes()
    except OSError as e:
        raise SceneError(str(path), f"cannot be read ({e.strerror or e})") from None
    try:
        return ET.fromstring(data)
    except ET.ParseError as e:
        line, col = e.position
        why = str(e).rsplit(": line", 1)[0]
        fixed = _BARE_AMP.sub(b"&amp;", data)
        if fixed != data:
            try:
                root = ET.fromstring(fixed)
            except ET.ParseError:
                root = None
            if root is not None:
                logger.warning("%s: unescaped '&' read as '&amp;' (line %d)", path, line)
                return root
        raise SceneError(str(path), f"malformed XML at line {line}, column {col}: {why}") from None


@dataclass
class ModelPath:
    """Where ``model://`` URIs are looked for: ``dirs`` in order (each holds ``NAME/model.config``)."""

    dirs: list[Path]

    @classmethod
    def build(cls, model_paths=(), env_paths: bool = True) -> "ModelPath":
        """``model_paths`` (each must be a directory), then those of :data:`ENV_PATHS` if ``env_paths``."""
        dirs = [Path(d).expanduser() for d in model_paths]
        missing = [str(d) for d in dirs if not d.is_dir()]
        if missing:
            raise SceneError(missing[0], "model directory (--models) does not exist or is not a directory")
        if env_paths:
            for var in ENV_PATHS:
                dirs += [Path(d).expanduser() for d in os.environ.get(var, "").split(os.pathsep) if d]
        return cls(dirs)

    def searched(self) -> str:
        """The directories searched, for messages."""
        return ", ".join(str(d) for d in self.dirs) or "(no directories: pass --models DIR)"

    def find(self, uri: str, base: Path) -> Path | None:
        """The local path a URI names (model://, file://, absolute or relative to ``base``), or None.

        A path found only when letter case is ignored is used, with a warning.
        """
        if uri.startswith("model://"):
            name, _, rest = uri[len("model://"):].partition("/")
            cands = [d / name / rest if rest else d / name for d in self.dirs]
        elif re.match(r"^[a-z][a-z0-9+.-]*://", uri) and not uri.startswith("file://"):
            return None  # http(s) (Gazebo Fuel) and other remote URIs are not downloaded
        else:
            p = Path(uri[len("file://"):] if uri.startswith("file://") else uri)
            # relative: to the naming file, then (Gazebo's resource path: the world package's root,
            # as in file://models/NAME/meshes/x.dae) to each model directory's parent, then to each one
            cands = [p] if p.is_absolute() else [base / p] + [q for d in self.dirs for q in (d.parent / p, d / p)]
        for cand in cands:
            if cand.exists():
                return cand
        for cand in cands:
            found = _case_insensitive(cand)
            if found is not None:
                logger.warning("%s: found as %s only ignoring letter case (Gazebo on Linux would not find it)",
                               uri, found)
                return found
        return None


def _case_insensitive(path: Path) -> Path | None:
    """``path`` with its missing components matched ignoring letter case, or None."""
    head, rest = path, []
    while not head.exists():
        if head.parent == head:
            return None
        rest.append(head.name)
        head = head.parent
    for name in reversed(rest):
        if not head.is_dir():
            return None
        match = [c for c in head.iterdir() if c.name.lower() == name.lower()]
        if len(match) != 1:
            return None
        head = match[0]
    return head


def model_file(model_dir: Path, read: Callable[[Path], ET.Element] | None = None) -> Path:
    """The SDF file of a model directory: model.config's <sdf> (highest version) or model.sdf.

    ``read(path)`` parses an XML file (default :func:`read_xml`; callers pass a cached one).
    """
    read = read or read_xml
    if model_dir.is_file():
        return model_dir
    config = model_dir / "model.config"
    if config.is_file():
        entries = read(config).findall("sdf")
        best = max(entries, key=lambda e: tuple(int(x) for x in re.findall(r"\d+", e.get("version", "0"))),
                   default=None)
        if best is not None and best.text and (model_dir / best.text.strip()).is_file():
            return model_dir / best.text.strip()
        if best is not None and best.text:
            raise SceneError(str(config), f"names {best.text.strip()!r}, which does not exist")
    if (model_dir / "model.sdf").is_file():
        return model_dir / "model.sdf"
    raise SceneError(str(model_dir), "model directory has neither model.config nor model.sdf")
