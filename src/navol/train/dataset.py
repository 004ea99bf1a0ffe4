"""The on-disk expert dataset of offline pretraining: shards of ``.npz`` arrays plus a manifest.

Layout of a dataset directory::

    manifest.json        schema, collection config, scenes (seed, style, content hash),
                         camera and robot parameters, field shapes/dtypes, counts, shard list
    shard-00000.npz      one array per field, all with the same leading length
    shard-00001.npz      ...

Arrays are plain numpy (``np.load(..., allow_pickle=False)``), nothing is
pickled. The fields are chosen by the writer (``navol.train.collect``); the
reader checks every shard against the manifest. Samples are written step-major
(all envs of step t, then step t+1), and ``env`` / ``episode`` / ``step``
fields let the reader rebuild each sample's RGB memory (the M previous frames
of the same episode) without storing it M times.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from navol.atomic import write_atomic
from navol.config import from_dict
from navol.errors import ConfigError, InputError
from navol.jsonfile import read_json
from navol.nav.clearance_rays import ClearanceRaysConfig
from navol.nav.cost_to_go import CostToGoConfig
from navol.train.sharded_array import ShardedArray, npz_member_memmap

logger = logging.getLogger(__name__)

__all__ = ["ShardWriter", "ExpertDataset", "FieldSpec", "AuxTarget", "AUX_TARGETS", "DATASET_KIND", "DATASET_SCHEMA",
           "DEPTH_DTYPES", "MAPPED_FIELDS"]

DATASET_KIND = "navol-expert-dataset"
DATASET_SCHEMA = 1
#: dtypes depth images may be stored in (``CollectConfig.depth_dtype``) and handed out in (``ExpertDataset``'s
#: ``depth_dtype``): float16 halves their bytes; its spacing is 2^-10 of a value's power of two, so a depth
#: under 10 m is rounded by at most 3.9 mm
DEPTH_DTYPES = ("float32", "float16")
#: the image fields a dataset opened with ``mmap`` reads from its shards on demand (:mod:`navol.train.sharded_array`)
MAPPED_FIELDS = ("rgb", "depth")


@dataclass(frozen=True)
class AuxTarget:
    """An auxiliary training target a dataset may carry: field ``key`` of the samples, ``config.<key>`` of the
    manifest, ``aux_<key>`` of the policy's and the offline run's configs."""

    what: str  # its name in messages
    config: type  # its config class
    size: str  # the config field that counts its values per sample (0 = none)
    flag: str  # the `navol data collect` flag that stores it


#: the auxiliary targets, by field
AUX_TARGETS: dict[str, AuxTarget] = {
    "rays": AuxTarget("clearance rays", ClearanceRaysConfig, "num_rays", "--rays.num-rays R"),
    "ctg": AuxTarget("cost-to-go probes", CostToGoConfig, "num_bearings", "--ctg.num-bearings B")}


@dataclass(frozen=True)
class FieldSpec:
    """Per-sample shape and numpy dtype name of one dataset field."""

    shape: tuple[int, ...]
    dtype: str

    def to_json(self) -> dict[str, Any]:
        return {"shape": list(self.shape), "dtype": self.dtype}


class ShardWriter:
    """Accumulates per-step batches and writes fixed-size shards, then the manifest.

    fields: name -> :class:`FieldSpec`; every ``add`` gives each field as an
    array of shape (n, *shape) castable to its dtype.
    """

    def __init__(self, out_dir: str | os.PathLike, fields: dict[str, FieldSpec], shard_size: int):
        self.out = Path(out_dir)
        if (self.out / "manifest.json").exists():
            raise InputError(f"{self.out}: already holds a dataset (manifest.json); choose a new --out")
        self.out.mkdir(parents=True, exist_ok=True)
        self.fields = fields
        self.shard_size = shard_size
        self._pending: dict[str, list[np.ndarray]] = {k: [] for k in fields}
        self._pending_n = 0
        self.shards: list[dict[str, Any]] = []
        self.count = 0

    def add(self, batch: dict[str, np.ndarray]) -> None:
        """Append n samples (every field (n, *shape)); full shards are written out."""
        missing = set(self.fields) - set(batch)
        if missing:
            raise InputError(f"ShardWriter.add: missing fields {sorted(missing)}")
        n = None
        for k, spec in self.fields.items():
            a = np.asarray(batch[k])
            if a.shape[1:] != spec.shape or (n is not None and a.shape[0] != n):
                raise InputError(f"ShardWriter.add: field {k!r} has shape {a.shape}, "
                                 f"expected (n, {', '.join(map(str, spec.shape))})")
            n = a.shape[0]
            self._pending[k].append(a.astype(spec.dtype, copy=False))
        self._pending_n += n or 0
        while self._pending_n >= self.shard_size:
            self._write(self.shard_size)

    def _write(self, n: int) -> None:
        arrays = {}
        for k in self.fields:
            cat = np.concatenate(self._pending[k], axis=0)
            arrays[k], rest = cat[:n], cat[n:]
            self._pending[k] = [rest] if len(rest) else []
        self._pending_n -= n
        name = f"shard-{len(self.shards):05d}.npz"
        tmp = self.out / f".{name}.tmp.npz"
        np.savez(tmp, **arrays)
        os.replace(tmp, self.out / name)
        self.shards.append({"file": name, "samples": n, "first": self.count})
        self.count += n

    def close(self, manifest: dict[str, Any]) -> Path:
        """Write the remaining samples and ``manifest.json`` (``manifest`` adds its own keys)."""
        if self._pending_n:
            self._write(self._pending_n)
        data = {"kind": DATASET_KIND, "schema_version": DATASET_SCHEMA, **manifest,
                "fields": {k: v.to_json() for k, v in self.fields.items()},
                "counts": {**manifest.get("counts", {}), "samples": self.count, "shards": len(self.shards)},
                "shards": self.shards}
        return write_atomic(self.out / "manifest.json", json.dumps(data, indent=1, sort_keys=True))


def _read_manifest(path: Path, mf: Path) -> dict[str, Any]:
    """The parsed ``manifest.json`` of a dataset directory (InputError naming the file otherwise)."""
    if not mf.is_file():
        raise InputError(f"{path}: not a NavOL dataset (manifest.json missing)")
    manifest = read_json(mf, InputError, "dataset manifest", "; re-collect the dataset")
    if not isinstance(manifest, dict):
        raise InputError(f"{mf}: dataset manifest must be a JSON object")
    if manifest.get("kind") != DATASET_KIND or manifest.get("schema_version") != DATASET_SCHEMA:
        raise InputError(f"{mf}: kind/schema {manifest.get('kind')!r}/"
                         f"{manifest.get('schema_version')!r}, expected {DATASET_KIND!r}/{DATASET_SCHEMA}")
    return manifest


def _checked(f: Path, key: str, a: np.ndarray, samples: int, spec: FieldSpec) -> np.ndarray:
    """``a``, field ``key`` of shard ``f``, if its shape and dtype are the manifest's (InputError otherwise)."""
    if a.shape != (samples, *spec.shape) or a.dtype != np.dtype(spec.dtype):
        raise InputError(f"{f}: field {key!r} is {a.shape} {a.dtype}, manifest says "
                         f"({samples}, {spec.shape}) {spec.dtype}")
    return a


def _shard_file(f: Path) -> Path:
    if not f.is_file():
        raise InputError(f"{f}: shard listed in the manifest is missing")
    return f


def _map_field(f: Path, samples: int, key: str, spec: FieldSpec) -> np.ndarray:
    """Field ``key`` of one shard, memory-mapped and checked against the manifest (InputError naming the shard)."""
    return _checked(f, key, npz_member_memmap(_shard_file(f), key), samples, spec)


def _read_shard(f: Path, samples: int, fields: dict[str, FieldSpec]) -> dict[str, np.ndarray]:
    """Every field of one ``.npz`` shard, checked against the manifest (InputError naming the shard)."""
    import zipfile
    import zlib

    out = {}
    try:
        with np.load(_shard_file(f), allow_pickle=False) as z:
            for k, spec in fields.items():
                if k not in z.files:
                    raise InputError(f"{f}: field {k!r} missing")
                out[k] = _checked(f, k, z[k], samples, spec)
    except InputError:
        raise
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError) as e:
        raise InputError(f"{f}: corrupt or truncated shard ({type(e).__name__}: {e}); re-collect the dataset") \
            from None
    return out


class ExpertDataset:
    """A dataset directory loaded into memory, checked against its manifest.

    ``arrays[name]`` is the concatenation of every shard's field (n_total, *shape): a numpy array, or for the
    images of a dataset opened with ``mmap`` a :class:`~navol.train.sharded_array.ShardedArray` over the shards
    (indexed the same way).
    """

    def __init__(self, path: str | os.PathLike, depth_dtype: str = "float32", mmap: bool = False):
        """``depth_dtype``: one of :data:`DEPTH_DTYPES`, the dtype the ``depth`` field is handed out in (the
        manifest's ``fields`` keep describing the shards); ``mmap``: the :data:`MAPPED_FIELDS` stay in the
        shards, memory-mapped and gathered on indexing (:class:`~navol.train.sharded_array.ShardedArray`),
        the other fields are loaded."""
        if depth_dtype not in DEPTH_DTYPES:
            raise ConfigError(f"depth_dtype: must be one of {DEPTH_DTYPES}, got {depth_dtype!r}")
        self.path = Path(path)
        mf = self.path / "manifest.json"
        self.manifest = _read_manifest(self.path, mf)
        try:
            self.fields = {k: FieldSpec(tuple(v["shape"]), v["dtype"]) for k, v in self.manifest["fields"].items()}
            shards = [(self.path / sh["file"], int(sh["samples"])) for sh in self.manifest["shards"]]
            n = int(self.manifest["counts"]["samples"])
        except (KeyError, TypeError, ValueError, AttributeError) as e:
            raise InputError(f"{mf}: malformed dataset manifest ({type(e).__name__}: {e})") from None
        if sum(samples for _, samples in shards) != n:
            raise InputError(f"{mf}: counts.samples = {n} does not match the shards")
        held = {k: depth_dtype if k == "depth" else spec.dtype for k, spec in self.fields.items()}
        mapped = [k for k in MAPPED_FIELDS if k in self.fields] if mmap and shards else []
        loaded = {k: spec for k, spec in self.fields.items() if k not in mapped}
        # filled shard by shard: the peak holds the data once plus one shard, not the shards and their concatenation
        self.arrays: dict[str, Any] = {k: np.empty((n, *spec.shape), held[k]) for k, spec in loaded.items()}
        at = 0
        for f, samples in shards:
            for k, a in _read_shard(f, samples, loaded).items():
                self.arrays[k][at:at + samples] = a
            at += samples
        for k in mapped:
            self.arrays[k] = ShardedArray([_map_field(f, samples, k, self.fields[k]) for f, samples in shards],
                                          held[k])

    def __len__(self) -> int:
        return int(self.manifest["counts"]["samples"])

    @classmethod
    def open(cls, spec: str | os.PathLike, depth_dtype: str = "float32", mmap: bool = False) -> "ExpertDataset":
        """One dataset directory, or several comma-separated ones merged into one (``depth_dtype``, ``mmap``:
        as in :class:`ExpertDataset`).

        Merged datasets must have the same fields; episode ids are offset per
        dataset so memories never cross datasets. The merged manifest lists
        each part's manifest under ``parts``.
        """
        paths = [p.strip() for p in str(spec).split(",") if p.strip()]
        if len(paths) == 1:
            return cls(paths[0], depth_dtype, mmap)
        parts = [cls(p, depth_dtype, mmap) for p in paths]
        first = parts[0]
        for p in parts[1:]:
            if p.fields != first.fields:
                raise InputError(f"{p.path}: fields differ from {first.path}; datasets cannot be merged")
        merged = cls.__new__(cls)
        merged.path = Path(paths[0])
        merged.fields = first.fields
        offset, arrays = 0, {k: [] for k in first.fields}
        for p in parts:
            for k in first.fields:
                a = p.arrays[k]
                arrays[k].append(a + offset if k == "episode" else a)
            offset += int(p.arrays["episode"].max()) + 1 if len(p) and "episode" in p.arrays else 0
        merged.arrays = {k: ShardedArray.concat(v) if any(isinstance(x, ShardedArray) for x in v)
                         else np.concatenate(v, axis=0) for k, v in arrays.items()}
        merged.manifest = {**first.manifest, "parts": [p.manifest for p in parts],
                           "counts": {"samples": int(sum(len(p) for p in parts))}}
        return merged

    def rays_config(self) -> ClearanceRaysConfig | None:
        """The clearance rays its samples carry (``CollectConfig.rays``), None without a ``rays`` field."""
        return self.target_config("rays")

    def ctg_config(self) -> CostToGoConfig | None:
        """The cost-to-go probes its samples carry (``CollectConfig.ctg``), None without a ``ctg`` field."""
        return self.target_config("ctg")

    def target_config(self, key: str):
        """The config of auxiliary target ``key`` (:data:`AUX_TARGETS`) from the manifest (every merged part's
        the same), None without that field."""
        if key not in self.fields:
            return None
        cls, what = AUX_TARGETS[key].config, AUX_TARGETS[key].what
        specs = [m.get("config", {}).get(key) for m in self.manifest.get("parts", [self.manifest])]
        if any(sp != specs[0] for sp in specs):
            raise InputError(f"{self.path}: merged datasets were collected with different {what} {specs}")
        try:
            return from_dict(cls, specs[0])
        except ConfigError as e:
            raise InputError(f"{self.path}: manifest config.{key}: {e}") from None

    def memory_index(self, memory_size: int, stride: int = 1) -> np.ndarray:
        """(n, M) indices of each sample's M frames, oldest first, current last, ``stride`` steps apart.

        Frames before the episode's first step are -1 (a black image, as the
        policy's memory starts). Uses the ``env`` and ``episode`` fields
        (samples of one env-episode are in step order).
        """
        env = self.arrays["env"].astype(np.int64)
        epi = self.arrays["episode"].astype(np.int64)
        n = len(env)
        prev = np.full(n, -1, dtype=np.int64)
        last: dict[tuple[int, int], int] = {}
        for i in range(n):
            key = (int(env[i]), int(epi[i]))
            prev[i] = last.get(key, -1)
            last[key] = i
        out = np.empty((n, memory_size), dtype=np.int64)
        cur = np.arange(n)
        for m in range(memory_size - 1, -1, -1):
            out[:, m] = cur
            for _ in range(stride):
                cur = np.where(cur >= 0, prev[np.maximum(cur, 0)], -1)
        return out
