"""``ShardedArray``: one field of a dataset, read on demand from its shards where they store it.

``np.savez`` writes every array of a shard as an uncompressed ``.npy`` member of a zip archive, so a member's
bytes lie at a fixed offset of the shard file and can be memory-mapped without copying
(:func:`npz_member_memmap`). The operating system's page cache then holds what a run reads once for every
process on the machine that maps the same shards (two training seeds of one dataset share it), and nothing is
loaded up front. A :class:`ShardedArray` joins the shards' maps of one field into one indexable array: an
integer index of any shape gathers those samples into a fresh in-memory array.
"""

from __future__ import annotations

import os
import struct
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from navol.errors import InputError

__all__ = ["ShardedArray", "npz_member_memmap"]

_LOCAL_HEADER = struct.Struct("<4s22xHH")   # signature, 22 bytes, file-name length, extra-field length


def npz_member_memmap(path: str | os.PathLike, name: str) -> np.memmap:
    """Read-only memory map of array ``name`` of the ``.npz`` file ``path`` (written by ``np.savez``, not
    ``savez_compressed``); InputError naming the file if the member is missing, compressed or not a C-order
    ``.npy``."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as z:
            info = z.getinfo(f"{name}.npy")
        if info.compress_type != zipfile.ZIP_STORED:
            raise InputError(f"{path}: member {name!r} is compressed; it cannot be memory-mapped "
                             "(load the dataset into memory instead)")
        with open(path, "rb") as f:
            f.seek(info.header_offset)
            sig, n_name, n_extra = _LOCAL_HEADER.unpack(f.read(_LOCAL_HEADER.size))
            if sig != b"PK\x03\x04":
                raise InputError(f"{path}: member {name!r} has no local zip header")
            f.seek(info.header_offset + _LOCAL_HEADER.size + n_name + n_extra)
            version = np.lib.format.read_magic(f)
            shape, fortran, dtype = (np.lib.format.read_array_header_1_0(f) if version == (1, 0)
                                     else np.lib.format.read_array_header_2_0(f))
            offset = f.tell()
    except KeyError:
        raise InputError(f"{path}: field {name!r} missing") from None
    except (zipfile.BadZipFile, ValueError, OSError, struct.error) as e:
        raise InputError(f"{path}: corrupt or truncated shard ({type(e).__name__}: {e}); re-collect the dataset") \
            from None
    if fortran or dtype.hasobject:
        raise InputError(f"{path}: member {name!r} is not a plain C-order array")
    if offset + int(np.prod(shape)) * dtype.itemsize > info.header_offset + _LOCAL_HEADER.size + n_name + \
            n_extra + info.file_size:
        raise InputError(f"{path}: member {name!r} is shorter than its header says; re-collect the dataset")
    return np.memmap(path, dtype=dtype, mode="r", offset=offset, shape=shape)


class ShardedArray:
    """The concatenation of ``parts`` (arrays with the same trailing shape, typically shard memory maps) along
    their first axis, without copying them; indexing gathers into an in-memory array of ``dtype``.

    ``x[idx]``: ``idx`` an int, a slice or an integer array of any shape (negative values count from the end);
    ``x[idx, ...rest]`` applies ``rest`` to the gathered samples.
    """

    def __init__(self, parts: list[np.ndarray], dtype: Any = None):
        if not parts:
            raise ValueError("ShardedArray: no parts")
        tail = parts[0].shape[1:]
        if any(p.shape[1:] != tail for p in parts):
            raise ValueError(f"ShardedArray: parts of different shapes {[p.shape for p in parts]}")
        self.parts = list(parts)
        self.starts = np.cumsum([0] + [len(p) for p in parts])
        self.dtype = np.dtype(parts[0].dtype if dtype is None else dtype)
        self.shape = (int(self.starts[-1]), *tail)

    @property
    def ndim(self) -> int:
        return len(self.shape)

    def __len__(self) -> int:
        return self.shape[0]

    @classmethod
    def concat(cls, arrays: list[Any]) -> "ShardedArray":
        """The concatenation of sharded (their parts in order) and plain arrays; the first sharded one's dtype."""
        sharded = [a for a in arrays if isinstance(a, ShardedArray)]
        return cls([p for a in arrays for p in (a.parts if isinstance(a, ShardedArray) else [a])],
                   sharded[0].dtype if sharded else None)

    def _gather(self, idx: np.ndarray) -> np.ndarray:
        flat = idx.reshape(-1).astype(np.int64)
        n = len(self)
        if flat.size and (flat.min() < -n or flat.max() >= n):
            raise IndexError(f"index out of range for a sharded array of {n} samples")
        flat = np.where(flat < 0, flat + n, flat)
        out = np.empty((flat.size, *self.shape[1:]), self.dtype)
        part = np.searchsorted(self.starts, flat, side="right") - 1
        for p in np.unique(part):
            sel = part == p
            out[sel] = self.parts[p][flat[sel] - self.starts[p]]
        return out.reshape(*idx.shape, *self.shape[1:])

    def __getitem__(self, key: Any) -> np.ndarray:
        first, rest = (key[0], key[1:]) if isinstance(key, tuple) else (key, ())
        if isinstance(first, slice):
            first = np.arange(*first.indices(len(self)))
        idx = np.asarray(first)
        if idx.dtype.kind not in "iu":
            raise IndexError(f"a sharded array takes integer indices, got {idx.dtype}")
        out = self._gather(idx)
        return out[(slice(None),) * idx.ndim + tuple(rest)] if rest else out

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        out = self[np.arange(len(self))]
        return out if dtype is None else out.astype(dtype)
