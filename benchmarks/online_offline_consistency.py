"""Do online rollouts and offline collection build the same training samples from the same states?

    python benchmarks/online_offline_consistency.py --init results/reproduce/O/seed-0/checkpoint

NavOL's claim is about *where* the samples come from (the policy's own states vs the
expert's); the samples themselves must be built the same way on both paths, or the
comparison measures a bug. With the policy never executing (rho = 0) and no DART noise, the
online loop's rollout worker and ``navol data collect`` drive the expert through the same
states (same scenes, same reset seed). This script runs both for ``--steps`` steps and
compares, sample by sample: expert labels, validity, goals, and the visual tokens (online:
stored at rollout time from the policy's frame memory; offline: recomputed at training time
from the dataset's frame history, ``DatasetBatcher.cache_tokens``). Prints the largest
differences; exit status 1 when any differs beyond float tolerance (1e-4).
"""

from __future__ import annotations

import argparse
import sys
import tempfile

import numpy as np
import torch

from navol.policy.checkpoint import load_checkpoint
from navol.train.collect import collect_dataset
from navol.train.config import CollectConfig, SceneSetConfig, online_preset
from navol.train.dataset import ExpertDataset
from navol.train.dataset_batcher import DatasetBatcher
from navol.train.distributed import DistContext
from navol.train.env_setup import env_factory, env_manifest
from navol.train.execution_noise import ExecutionNoiseConfig
from navol.train.mixer import ExecutionMixer
from navol.train.rollout import RolloutStats, RolloutWorker
from navol.train.scene_rotation import SceneSchedule, generate_scenes
from navol.train.storage import RolloutStorage, StorageSpec


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--init", required=True, help="policy checkpoint (frozen encoder)")
    ap.add_argument("--envs", type=int, default=4)
    ap.add_argument("--steps", type=int, default=24)
    ap.add_argument("--seed", type=int, default=3)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    policy, _ = load_checkpoint(args.init)
    policy.eval()
    base = online_preset("cpu-small")
    scenes = SceneSetConfig(num_scenes=2, scenes_per_build=2)
    ccfg = CollectConfig(seed=args.seed, num_envs=args.envs, num_steps=args.steps, segment_steps=args.steps,
                         num_negatives=0, noise=ExecutionNoiseConfig(max_deg=0.0), scenes=scenes, env=base.env)
    make_env = env_factory(ccfg)
    specs = SceneSchedule(scenes, DistContext(), args.seed).specs()
    with tempfile.TemporaryDirectory() as tmp:
        collect_dataset(ccfg, make_env, tmp, env_manifest, lambda sp: generate_scenes(sp), progress=False)
        data = ExpertDataset.open(tmp)
        batcher = DatasetBatcher(data, policy.cfg.memory_size, "cpu")
        with torch.no_grad():
            batcher.cache_tokens(policy)
        off_tokens = batcher.tokens.reshape(args.steps, args.envs, *batcher.tokens.shape[1:])
        a = {k: np.asarray(v) for k, v in data.arrays.items()}
    env = make_env(generate_scenes(specs), args.envs)
    pc = policy.cfg
    storage = RolloutStorage(StorageSpec(args.steps, args.envs, (pc.num_tokens, pc.d_model), goal_dim=2,
                                         horizon=pc.horizon), "cpu")
    mixer = ExecutionMixer(0.0, "episode", args.envs, np.random.default_rng(0))
    worker = RolloutWorker(env, policy, storage, mixer, generator=torch.Generator().manual_seed(0))
    worker.reset(seed=int(np.random.SeedSequence([args.seed, 0]).generate_state(1)[0]))
    stats = RolloutStats()
    for _ in range(args.steps):
        worker.step(stats)
    shape = (args.steps, args.envs)
    checks = {
        "expert": (storage.expert[0].numpy(), a["expert"].reshape(*shape, *a["expert"].shape[1:])),
        "valid": (storage.valid[0].numpy().astype(float), a["valid"].reshape(shape).astype(float)),
        "goal": (storage.goal[0].numpy(), a["goal"].reshape(*shape, 2)),
        "tokens": (storage.tokens[0].float().numpy(), off_tokens.float().numpy()),
    }
    bad = False
    for name, (on, off) in checks.items():
        diff = np.abs(on - off)
        first = np.argwhere(diff.reshape(args.steps, -1).max(1) > 1e-4)
        print(f"{name:7s} max |online - offline| = {diff.max():.3g}"
              + (f"; first differing step {int(first[0, 0])}" if len(first) else ""))
        bad |= bool(diff.max() > 1e-4)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
