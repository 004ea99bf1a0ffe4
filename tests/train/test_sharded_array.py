"""Memory-mapped shard fields: npz members mapped in place, gathered across shards like the loaded arrays."""

import zipfile

import numpy as np
import pytest
import torch

from navol.errors import InputError
from navol.train.dataset import ExpertDataset
from navol.train.dataset_batcher import DatasetBatcher
from navol.train.sharded_array import ShardedArray, npz_member_memmap

from tests.train.test_offline import _dataset


def test_an_npz_member_maps_in_place_and_bad_members_are_named(tmp_path):
    a, b = np.arange(24, dtype=np.float16).reshape(2, 3, 4), np.array([True, False])
    np.savez(tmp_path / "s.npz", a=a, b=b)
    m = npz_member_memmap(tmp_path / "s.npz", "a")
    assert isinstance(m, np.memmap) and m.dtype == np.float16 and np.array_equal(m, a)
    assert np.array_equal(npz_member_memmap(tmp_path / "s.npz", "b"), b)
    with pytest.raises(InputError, match="field 'c' missing"):
        npz_member_memmap(tmp_path / "s.npz", "c")
    np.savez_compressed(tmp_path / "c.npz", a=a)
    with pytest.raises(InputError, match="compressed"):
        npz_member_memmap(tmp_path / "c.npz", "a")
    (tmp_path / "t.npz").write_bytes((tmp_path / "s.npz").read_bytes()[:100])
    with pytest.raises(InputError, match="corrupt or truncated"):
        npz_member_memmap(tmp_path / "t.npz", "a")
    with zipfile.ZipFile(tmp_path / "s.npz") as z:
        assert z.getinfo("a.npy").compress_type == zipfile.ZIP_STORED   # what np.savez writes


def test_indexing_gathers_across_parts_as_the_concatenation_does():
    rng = np.random.default_rng(0)
    parts = [rng.normal(size=(n, 2, 3)).astype(np.float32) for n in (4, 0, 5, 3)]
    full = np.concatenate(parts)
    x = ShardedArray(parts)
    assert x.shape == (12, 2, 3) and len(x) == 12 and x.ndim == 3 and x.dtype == np.float32
    idx = rng.integers(-12, 12, size=(6, 4))                     # (B, M) as a frame memory, negatives included
    assert np.array_equal(x[idx], full[idx])
    assert np.array_equal(x[3], full[3]) and np.array_equal(x[2:9:3], full[2:9:3])
    assert np.array_equal(x[np.array([0, 11]), 1, 2], full[np.array([0, 11]), 1, 2])
    assert np.array_equal(np.asarray(x), full)
    half = ShardedArray(parts, np.float16)
    assert half[idx].dtype == np.float16 and np.allclose(half[idx], full[idx], atol=2e-3)
    both = ShardedArray.concat([x, full[:2]])
    assert len(both) == 14 and np.array_equal(both[np.array([12, 13])], full[:2])
    with pytest.raises(IndexError):
        x[np.array([12])]
    with pytest.raises(IndexError):
        x[np.array([0.5])]


def test_a_mapped_dataset_gives_the_loaded_ones_minibatches(tmp_path):
    loaded = _dataset(tmp_path / "d")                       # 24 samples in shards of 10
    mapped = ExpertDataset(tmp_path / "d", mmap=True)
    assert isinstance(mapped.arrays["rgb"], ShardedArray) and isinstance(mapped.arrays["depth"], ShardedArray)
    assert isinstance(mapped.arrays["goal"], np.ndarray)
    assert np.array_equal(np.asarray(mapped.arrays["depth"]), loaded.arrays["depth"])
    idx = np.array([0, 13, 23, 9, 10])
    a = DatasetBatcher(loaded, memory_size=4)(idx, np.random.default_rng(1))
    b = DatasetBatcher(mapped, memory_size=4)(idx, np.random.default_rng(1))
    for k in ("rgb_frames", "depth", "goal", "expert", "critic_trajs", "safety"):
        assert torch.equal(getattr(a, k), getattr(b, k)), k
    merged = ExpertDataset.open(f"{tmp_path / 'd'},{tmp_path / 'd'}", "float16", mmap=True)
    assert len(merged) == 48 and merged.arrays["depth"][np.array([30])].dtype == np.float16
    assert np.allclose(merged.arrays["depth"][np.array([30])], loaded.arrays["depth"][[6]], atol=2e-3)
    (tmp_path / "d" / "shard-00001.npz").unlink()
    with pytest.raises(InputError, match="shard-00001.npz"):
        ExpertDataset(tmp_path / "d", mmap=True)
