"""OfflineTrainer on a small synthetic dataset written in the collector's format (real cpu-small policy)."""

import dataclasses

import numpy as np
import torch

from navol.train.collect import collect_fields
from navol.train.config import OfflineConfig
from navol.train.dataset import ExpertDataset, ShardWriter
from navol.train.policy_init import build_policy
from navol.train.negatives import perturb_trajectories
from navol.train.dataset_batcher import DatasetBatcher
from navol.train.offline import OfflineTrainer


def _dataset(path, steps=6, n=4, size=32, k=24):
    rng = np.random.default_rng(0)
    w = ShardWriter(path, collect_fields(size, size, k, 2), shard_size=10)
    for t in range(steps):
        xs = np.cumsum(np.full((n, k), 0.2), axis=1)
        expert = np.stack([xs, np.zeros_like(xs), np.zeros_like(xs)], -1).astype(np.float32)
        w.add({"rgb": rng.integers(0, 255, (n, size, size, 3)).astype(np.uint8),
               "depth": rng.uniform(0, 4, (n, size, size)).astype(np.float32),
               "goal": rng.normal(size=(n, 2)), "expert": expert, "valid": np.array([1, 1, 1, t > 0], bool),
               "safety": np.zeros(n), "neg_trajs": perturb_trajectories(expert, 2, 1.0, rng),
               "neg_safety": -np.ones((n, 2)), "pose": np.zeros((n, 3)), "env": np.arange(n),
               "episode": np.arange(n) + 10 * (t >= 3), "step": np.full(n, t % 3), "exec_offset": np.zeros(n)})
    w.close({"camera": {"width": size, "height": size}})
    return ExpertDataset(path)


def acts_finitely(policy) -> bool:
    """The policy plans a finite trajectory for one 32 px fixture observation."""
    obs = {"rgb": np.zeros((1, 32, 32, 3), np.uint8), "depth": np.ones((1, 32, 32), np.float32),
           "goal": np.array([[2.0, 0.0]], np.float32)}
    return bool(np.isfinite(policy.act(obs)).all())


def train_tiny(tmp_path, name: str, *flags: str):
    """`navol train offline` for 2 steps on the fixture dataset (written once) with ``flags``, 32 px; the
    final checkpoint's path."""
    from navol.cli import main
    if not (tmp_path / "d").exists():
        _dataset(tmp_path / "d")
    runs = tmp_path / "runs"
    assert main(["train", "offline", "--data", str(tmp_path / "d"), "--steps", "2", "--batch-size", "4",
                 "--image-size", "32", *flags, "--run-root", str(runs), "--run-name", name,
                 "--torch-threads", "1", "--no-progress"]) == 0
    return runs / name / "checkpoints" / "iter-000002"


def test_batcher_builds_memory_and_mixes_critic_targets(tmp_path):
    data = _dataset(tmp_path / "d")
    b = DatasetBatcher(data, memory_size=4)
    idx = np.array([0, 13, 23])  # t=0 env 0; t=3 env 1 (new episode); t=5 env 3
    mb = b(idx, np.random.default_rng(0))
    assert mb.rgb_frames.shape == (3, 4, 32, 32, 3) and mb.rgb_frames.dtype == torch.uint8
    assert mb.rgb_frames[0, :3].max() == 0 and torch.equal(mb.rgb_frames[0, 3], torch.from_numpy(data.arrays["rgb"][0]))
    assert mb.rgb_frames[1, :3].max() == 0                        # episode restarted at t = 3
    assert torch.equal(mb.rgb_frames[2, 1], torch.from_numpy(data.arrays["rgb"][15]))  # env 3 at t = 3
    picks = [b(np.arange(24), np.random.default_rng(s)) for s in range(5)]
    neg = torch.cat([p.safety for p in picks]) == -1
    assert 0.3 < neg.float().mean() < 0.9                          # both expert and negative targets occur
    for p in picks:  # a -1 target always comes with a non-expert trajectory
        assert not torch.equal(p.critic_trajs[p.safety == -1], p.expert[p.safety == -1])


def test_offline_trains_encoder_checkpoints_and_resumes(tmp_path):
    data = _dataset(tmp_path / "d")
    cfg = dataclasses.replace(OfflineConfig(), steps=3, batch_size=8, checkpoint_every=2, log_every=1,
                              data=str(tmp_path / "d"))
    torch.manual_seed(0)
    policy = build_policy("cpu-small", finetune_encoder=True, image_size=32)
    enc0 = {k: v.clone() for k, v in policy.rgbd_encoder.state_dict().items()}
    (tmp_path / "run").mkdir()
    tr = OfflineTrainer(cfg, policy, data, run_dir=tmp_path / "run", progress=False)
    last = tr.run()
    assert np.isfinite(last["train/loss"]) and tr.step_count == 3
    assert any(not torch.equal(enc0[k], v) for k, v in policy.rgbd_encoder.state_dict().items())
    assert [i for i, _ in tr.ckpt.list()] == [2, 3]
    assert (tmp_path / "run" / "metrics.jsonl").read_text().count("\n") == 3
    # resume from step 2 and run to 3: same weights as the uninterrupted run
    policy2 = build_policy("cpu-small", finetune_encoder=True, image_size=32)
    tr2 = OfflineTrainer(cfg, policy2, data, progress=False)
    tr2.resume(tr.ckpt.list()[0][1])
    assert tr2.step_count == 2
    tr2.run()
    for (k, a), b in zip(policy.state_dict().items(), policy2.state_dict().values()):
        assert torch.equal(a, b), k


def test_a_strided_memory_policy_trains_from_the_cli_and_a_checkpoint_keeps_its_memory(tmp_path, capsys):
    from navol.cli import main
    from navol.policy.checkpoint import load_checkpoint
    ck = train_tiny(tmp_path, "mem", "--memory-size", "3", "--memory-stride", "2")
    runs = tmp_path / "runs"
    policy, _ = load_checkpoint(ck)
    assert (policy.cfg.memory_size, policy.cfg.memory_stride) == (3, 2) and policy.memory.span == 5
    assert acts_finitely(policy)
    ck = str(ck)  # a checkpoint keeps its own memory
    assert main(["train", "offline", "--data", str(tmp_path / "d"), "--steps", "1", "--init", ck,
                 "--memory-stride", "3", "--run-root", str(runs), "--torch-threads", "1", "--no-progress"]) != 0
    assert "OfflineConfig.memory_stride: only for a policy built from scratch" in capsys.readouterr().err


def test_a_finer_token_patch_trains_from_the_cli_and_bad_patches_name_the_field(tmp_path, capsys):
    from navol.cli import main
    from navol.policy.checkpoint import load_checkpoint
    ck = train_tiny(tmp_path, "p8", "--patch", "8")
    runs = tmp_path / "runs"
    policy, _ = load_checkpoint(ck)
    assert policy.cfg.rgb_encoder.patch == policy.cfg.depth_encoder.patch == 8
    assert policy.rgbd_encoder.compressor.num_queries == 2 * 4 * 4  # (memory 1 + depth) x (32 / 8)^2 tokens
    assert acts_finitely(policy)
    base = ["train", "offline", "--data", str(tmp_path / "d"), "--steps", "1", "--run-root", str(runs),
            "--torch-threads", "1", "--no-progress"]
    assert main(base + ["--patch", "6"]) != 0
    assert "OfflineConfig.patch: must be 0, 2, 4, 8 or 16, got 6" in capsys.readouterr().err
    ck = str(ck)  # a checkpoint keeps its own patch
    assert main(base + ["--init", ck, "--patch", "16"]) != 0
    assert "OfflineConfig.patch: only for a policy built from scratch" in capsys.readouterr().err


def test_half_precision_depth_trains_from_the_cli_and_a_bad_dtype_names_the_field(tmp_path, capsys):
    from navol.cli import main
    from navol.policy.checkpoint import load_checkpoint
    ck = train_tiny(tmp_path, "f16", "--data-depth-dtype", "float16")
    assert acts_finitely(load_checkpoint(ck)[0])
    assert main(["train", "offline", "--data", str(tmp_path / "d"), "--steps", "1", "--data-depth-dtype", "int8",
                 "--run-root", str(tmp_path / "runs"), "--torch-threads", "1", "--no-progress"]) != 0
    assert "OfflineConfig.data_depth_dtype" in capsys.readouterr().err


def test_the_critic_trained_on_every_kth_step_only_is_skipped_between_and_logged_over_its_own_steps(tmp_path):
    import json

    import pytest

    from navol.errors import ConfigError
    from navol.policy.checkpoint import load_checkpoint
    data = _dataset(tmp_path / "d")
    torch.manual_seed(0)
    policy = build_policy("cpu-small", finetune_encoder=True, image_size=32)
    mb = DatasetBatcher(data, memory_size=1)(np.arange(8), np.random.default_rng(0))
    tokens = policy.encode_sequence(mb.rgb_frames, mb.depth)
    args = (tokens, mb.goal, mb.expert, mb.safety, mb.valid)
    full = policy.loss(*args, generator=torch.Generator().manual_seed(3))
    skip = policy.loss(*args, generator=torch.Generator().manual_seed(3), with_critic=False)
    assert torch.equal(full["actor"], skip["actor"]) and full["critic"] > 0  # the same draws without it
    assert float(skip["critic"]) == 0.0 and not skip["critic"].requires_grad
    cfg = dataclasses.replace(OfflineConfig(), steps=4, batch_size=8, log_every=2, checkpoint_every=4,
                              critic_every=2, data=str(tmp_path / "d"))
    (tmp_path / "run").mkdir()
    tr = OfflineTrainer(cfg, policy, data, run_dir=tmp_path / "run", progress=False)
    steps, step = [], tr.learner.step

    def recorded(batch, generator=None, critic_scale=1.0):
        out = step(batch, generator=generator, critic_scale=critic_scale)
        head = policy.denoiser.critic_head.weight.grad
        steps.append((critic_scale, out, head is not None and bool(head.abs().sum() > 0)))
        return out
    tr.learner.step = recorded
    tr.run()
    assert [s for s, _, _ in steps] == [2.0, 0.0, 2.0, 0.0]  # weighted k times on its steps
    assert [trained for _, _, trained in steps] == [True, False, True, False]  # no critic gradient between
    assert ["critic" in out for _, out, _ in steps] == [True, False, True, False]
    logged = [json.loads(x) for x in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert [x["train/critic"] for x in logged] == pytest.approx([steps[0][1]["critic"], steps[2][1]["critic"]])
    assert [x["train/actor"] for x in logged] == pytest.approx(
        [(steps[0][1]["actor"] + steps[1][1]["actor"]) / 2, (steps[2][1]["actor"] + steps[3][1]["actor"]) / 2])
    with pytest.raises(ConfigError, match="critic_every"):
        OfflineConfig(critic_every=0)
    assert acts_finitely(load_checkpoint(train_tiny(tmp_path, "c3", "--critic-every", "3"))[0])  # from the CLI
