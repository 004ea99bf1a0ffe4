"""Scene files in a training pool: which files a ``--scenes.files`` value names, and how each is read.

A pool's ``files`` are scene paths, or ``.txt`` lists of paths (one per line, ``#`` comments,
relative to the list's directory). ``.npz`` files (``navol scenes import`` output) are read as
they are; any other format ``navol scenes import`` reads (GLB, OBJ, PLY, USD, 3D-FRONT JSON,
SDF/Gazebo worlds where supported) is imported and repaired with the same defaults, every time it
is loaded, so importing once to ``.npz`` is faster. Each file is hashed when the pool is built,
and refused when it is a benchmark scene (:func:`navol.scenes.held_out.check_training_scene`);
its hash is checked again whenever it is loaded, so a file that changes under a run (or between a
run and its resume) is an error, not a silent switch of training data.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Sequence

from navol.errors import ConfigError, SceneError

logger = logging.getLogger(__name__)

__all__ = ["scene_file_paths", "load_training_scene", "hashed_scene_files"]

_HASHES: dict[tuple[str, int, int], tuple[str, str]] = {}  # (content, geometry) hash per file


def scene_file_paths(files: Sequence[str], field: str = "SceneSetConfig.files") -> list[Path]:
    """The scene files named by ``files`` (lists expanded), in order; ConfigError naming ``field``
    for a path that does not exist or a list that names nothing."""
    out: list[Path] = []
    for item in files:
        p = Path(item)
        if not p.is_file():
            raise ConfigError(f"{field}: {item!r} does not exist or is not a file")
        if p.suffix.lower() != ".txt":
            out.append(p)
            continue
        listed = [ln.split("#", 1)[0].strip() for ln in p.read_text(encoding="utf-8").splitlines()]
        listed = [ln for ln in listed if ln]
        if not listed:
            raise ConfigError(f"{field}: the list {item!r} names no scene file")
        for ln in listed:
            q = Path(ln) if Path(ln).is_absolute() else p.parent / ln
            if not q.is_file():
                raise ConfigError(f"{field}: {q} (listed in {item!r}) does not exist or is not a file")
            out.append(q)
    resolved = [q.resolve() for q in out]
    dup = sorted({str(q) for q, r in zip(out, resolved) if resolved.count(r) > 1})
    if dup:
        raise ConfigError(f"{field}: scene files named twice: {dup[:5]}")
    return out


def load_training_scene(path: str | Path, expected_hash: str | None = None):
    """Read one pool scene file: ``.npz`` as saved, any other format imported and repaired.

    Returns a :class:`~navol.scenes.scene.Scene` (floor at z = 0). ``expected_hash``: the
    content hash recorded when the pool was built; a different one is a :class:`SceneError`.
    """
    from navol.scenes.scene import Scene

    p = Path(path)
    if p.suffix.lower() == ".npz":
        scene = Scene.load(p)
    else:
        from navol.scenes.loader import load_scene_any
        from navol.scenes.repair import repair_scene

        scene, report = repair_scene(load_scene_any(p), source=str(p))
        for msg in report.messages:
            logger.warning("%s", msg)
    if expected_hash is not None and scene.content_hash() != expected_hash:
        raise SceneError(str(p), f"content hash is {scene.content_hash()[:16]}..., not the "
                                 f"{expected_hash[:16]}... it had when the training pool was built: the file "
                                 "changed; restore it or start a new run")
    return scene


def hashed_scene_files(files: Sequence[str], field: str = "scenes.files") -> list[tuple[str, str]]:
    """(path, content hash) of every pool file, each checked against the benchmarks' held-out
    scenes (ConfigError naming ``field``). A file's hashes are computed once per process (cached
    by path, mtime and size); the check runs at every call."""
    from navol.scenes.held_out import check_training_hashes, held_out_scenes

    paths = scene_file_paths(files, f"SceneSetConfig.{field.split('.')[-1]}")
    held = held_out_scenes() if paths else None
    out = []
    for p in paths:
        st = p.stat()
        key = (str(p.resolve()), st.st_mtime_ns, st.st_size)
        if key not in _HASHES:
            if p.suffix.lower() != ".npz":
                logger.info("%s: not a .npz scene, imported on every load (import it once with `navol scenes "
                            "import` to make loading faster)", p)
            scene = load_training_scene(p)
            _HASHES[key] = (scene.content_hash(), scene.geometry_hash())
        check_training_hashes(*_HASHES[key], str(p), field, held)
        out.append((str(p), _HASHES[key][0]))
    return out
