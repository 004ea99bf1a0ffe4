"""Atomic writes, for every part that saves files: one file (temp file + rename) or a directory.

Readers never see a half-written manifest, episode file or results file: the
file gets the permissions a plain ``open(path, "w")`` would give (0666 minus
the umask), not ``mkstemp``'s private 0600. Directories (policy checkpoints,
the training run's ``iter-*`` checkpoints) are written complete under a hidden
sibling name (:func:`temp_sibling`) and swapped into place by
:func:`replace_dir`, which first flushes every file to disk, so a crash or a
power loss leaves either the old directory or the new one, never a mix.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import uuid
from pathlib import Path

__all__ = ["write_atomic", "normal_permissions", "temp_sibling", "replace_dir", "fsync_dir"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_atomic(path: str | os.PathLike, data: bytes | str) -> Path:
    """Write ``data`` (bytes, or str as UTF-8) to ``path`` atomically; creates parent dirs; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    raw = data.encode() if isinstance(data, str) else data
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(raw)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def normal_permissions(root: str | os.PathLike) -> None:
    """Give ``root`` and everything below it the permissions plain ``open``/``mkdir`` would
    (0666 / 0777 minus the umask): some writers (safetensors' ``save_file``) create private 0600 files."""
    mask = _umask()
    root = Path(root)
    for p in [root, *root.rglob("*")]:
        if not p.is_symlink():
            os.chmod(p, (0o777 if p.is_dir() else 0o666) & ~mask)


def temp_sibling(target: str | os.PathLike, kind: str = "tmp") -> Path:
    """A fresh hidden name beside ``target``: ``.<name>.<kind>-<pid>-<hex>`` (kind ``tmp`` or ``old``).

    Cleaners recognise leftovers of killed writers by the ``.<...>.tmp-`` / ``.<...>.old-``
    prefix and the writer's process id after it.
    """
    target = Path(target)
    return target.parent / f".{target.name}.{kind}-{os.getpid()}-{uuid.uuid4().hex[:8]}"


def fsync_dir(path: str | os.PathLike) -> None:
    """Flush a directory's entries (renames inside it) to disk; a no-op where the OS does not allow it."""
    try:
        fd = os.open(str(path), os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def replace_dir(tmp: str | os.PathLike, target: str | os.PathLike) -> Path:
    """Put the complete directory ``tmp`` at ``target`` atomically; an existing ``target`` is replaced.

    Every file below ``tmp`` is flushed to disk first, then ``tmp`` is renamed to
    ``target`` (an existing ``target`` is first renamed aside to a hidden sibling and
    removed after the swap), then the parent directory is flushed. ``tmp`` and
    ``target`` must share a parent file system (use :func:`temp_sibling`). Returns ``target``.
    """
    tmp, target = Path(tmp), Path(target)
    if not tmp.is_dir():
        raise FileNotFoundError(f"{tmp}: no directory to move to {target}")
    for f in tmp.rglob("*"):
        if f.is_file() and not f.is_symlink():
            with open(f, "rb") as fh:
                os.fsync(fh.fileno())
    old = None
    if target.exists():
        old = temp_sibling(target, "old")
        os.replace(target, old)
    try:
        os.replace(tmp, target)
    except BaseException:
        if old is not None:
            os.replace(old, target)  # put the previous directory back
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    fsync_dir(target.parent)
    return target
