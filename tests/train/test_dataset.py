import json

import numpy as np
import pytest

from navol.errors import InputError
from navol.train.dataset import ExpertDataset, FieldSpec, ShardWriter
from navol.train.negatives import MAX_STEP, perturb_trajectories


def _write(path, steps=5, n_env=3, shard=4):
    w = ShardWriter(path, {"rgb": FieldSpec((2, 2, 3), "uint8"), "env": FieldSpec((), "int32"),
                           "episode": FieldSpec((), "int64"), "step": FieldSpec((), "int32")}, shard_size=shard)
    for t in range(steps):
        epi = np.array([0, 0 if t < 3 else 1, 0]) + np.arange(n_env) * 10   # env 1 restarts at t = 3
        w.add({"rgb": np.full((n_env, 2, 2, 3), t, np.uint8), "env": np.arange(n_env), "episode": epi,
               "step": np.full(n_env, t)})
    w.close({"counts": {"episodes": 4}, "scenes": []})


def test_shards_round_trip_and_memory_index(tmp_path):
    _write(tmp_path / "d")
    files = sorted(p.name for p in (tmp_path / "d").iterdir())
    assert files == ["manifest.json", "shard-00000.npz", "shard-00001.npz", "shard-00002.npz", "shard-00003.npz"]
    ds = ExpertDataset(tmp_path / "d")
    assert len(ds) == 15 and ds.manifest["counts"]["shards"] == 4 and ds.manifest["counts"]["episodes"] == 4
    mem = ds.memory_index(3)
    # sample of env 0 at t = 4 (index 12): frames t = 2, 3, 4 of env 0
    assert [int(ds.arrays["rgb"][i, 0, 0, 0]) for i in mem[12]] == [2, 3, 4]
    # env 1 at t = 4 (index 13) started a new episode at t = 3: one black slot, then t = 3, 4
    assert mem[13, 0] == -1 and [int(ds.arrays["rgb"][i, 0, 0, 0]) for i in mem[13, 1:]] == [3, 4]
    assert list(mem[0]) == [-1, -1, 0]
    strided = ds.memory_index(3, stride=2)  # frames t - 4, t - 2, t
    assert [int(ds.arrays["rgb"][i, 0, 0, 0]) for i in strided[12]] == [0, 2, 4]
    assert strided[13, 0] == strided[13, 1] == -1  # env 1's episode began at t = 3: t = 2 and 0 are before it
    with pytest.raises(InputError, match="already holds"):
        ShardWriter(tmp_path / "d", {}, 1)


def test_corrupt_dataset_is_reported(tmp_path):
    _write(tmp_path / "d")
    (tmp_path / "d" / "shard-00001.npz").unlink()
    with pytest.raises(InputError, match="shard-00001.npz"):
        ExpertDataset(tmp_path / "d")
    m = json.loads((tmp_path / "d" / "manifest.json").read_text())
    with pytest.raises(InputError, match="manifest.json"):
        ExpertDataset(tmp_path / "nope")
    assert m["fields"]["rgb"] == {"shape": [2, 2, 3], "dtype": "uint8"}


def test_negatives_keep_format_and_deviate():
    rng = np.random.default_rng(0)
    k = 24
    x = np.cumsum(np.full(k, 0.25))
    expert = np.stack([x, np.zeros(k), np.zeros(k)], -1)[None].repeat(2, 0)
    neg = perturb_trajectories(expert, 5, 1.0, rng)
    assert neg.shape == (2, 5, k, 3) and neg.dtype == np.float32
    steps = np.diff(np.concatenate([np.zeros((2, 5, 1, 2)), neg[..., :2]], axis=2), axis=2)
    assert np.linalg.norm(steps, axis=-1).max() <= MAX_STEP + 1e-5
    assert np.abs(neg[:, :, -1, 1]).max() > 1.0            # really leaves the expert path
    np.testing.assert_allclose(perturb_trajectories(expert, 2, 0.0, rng), np.repeat(expert[:, None], 2, 1), atol=1e-6)


def test_datasets_merge_without_mixing_episodes(tmp_path):
    _write(tmp_path / "a")
    _write(tmp_path / "b", steps=2)
    ds = ExpertDataset.open(f"{tmp_path / 'a'},{tmp_path / 'b'}")
    assert len(ds) == 15 + 6 and len(ds.manifest["parts"]) == 2
    mem = ds.memory_index(3)
    assert list(mem[15]) == [-1, -1, 15]  # first sample of b starts its own episode
    assert ExpertDataset.open(str(tmp_path / "a")).arrays["rgb"].shape == (15, 2, 2, 3)


def test_loading_fills_every_shard_in_order_and_checks_the_sample_count(tmp_path):
    _write(tmp_path / "d")  # 5 steps x 3 envs = 15 samples over 4 shards
    ds = ExpertDataset(tmp_path / "d")
    assert [int(x) for x in ds.arrays["step"]] == [t for t in range(5) for _ in range(3)]
    assert ds.arrays["rgb"].dtype == np.uint8 and ds.arrays["rgb"].shape == (15, 2, 2, 3)
    mf = tmp_path / "d" / "manifest.json"
    m = json.loads(mf.read_text())
    m["counts"]["samples"] = 16
    mf.write_text(json.dumps(m))
    with pytest.raises(InputError, match="counts.samples = 16 does not match the shards"):
        ExpertDataset(tmp_path / "d")


def test_depth_held_in_half_precision_is_rounded_within_its_bound_and_the_shards_stay_float32(tmp_path):
    from navol.errors import ConfigError
    rng = np.random.default_rng(1)
    depth = rng.uniform(0.0, 10.0, (6, 4, 4)).astype(np.float32)
    depth[0, 0, 0] = 0.0                                    # 0 = invalid stays exactly 0
    w = ShardWriter(tmp_path / "d", {"depth": FieldSpec((4, 4), "float32"), "env": FieldSpec((), "int32")}, 4)
    w.add({"depth": depth, "env": np.arange(6)})
    w.close({})
    full, half = ExpertDataset(tmp_path / "d"), ExpertDataset.open(str(tmp_path / "d"), "float16")
    assert full.arrays["depth"].dtype == np.float32 and np.array_equal(full.arrays["depth"], depth)
    assert half.arrays["depth"].dtype == np.float16 and half.arrays["env"].dtype == np.int32
    err = np.abs(half.arrays["depth"].astype(np.float32) - depth)
    assert 0 < err.max() <= 2.0 ** -8 and half.arrays["depth"][0, 0, 0] == 0   # 8 <= d < 16: spacing 2^-7
    assert half.fields["depth"] == FieldSpec((4, 4), "float32")   # the manifest still describes the shards
    with pytest.raises(ConfigError, match="depth_dtype: must be one of"):
        ExpertDataset(tmp_path / "d", "float64")
    w = ShardWriter(tmp_path / "h", {"depth": FieldSpec((4, 4), "float16"), "env": FieldSpec((), "int32")}, 4)
    w.add({"depth": depth, "env": np.arange(6)})             # collected in half precision (--depth-dtype float16)
    w.close({})
    up = ExpertDataset(tmp_path / "h")
    assert up.arrays["depth"].dtype == np.float32 and np.array_equal(up.arrays["depth"], half.arrays["depth"])
