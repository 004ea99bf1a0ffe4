"""A training seed means something: same seed -> bit-identical weights on one thread, other seed -> other init."""

import torch
from safetensors.torch import load_file

from navol.cli import main
from navol.train.policy_init import build_policy, init_seed

from tests.train.test_cli_train import TINY_ENV, TINY_ONLINE


def _weights(ck) -> dict[str, torch.Tensor]:
    return load_file(str(ck / "model.safetensors"))


def _max_diff(a: dict, b: dict) -> float:
    assert a.keys() == b.keys()
    return max(float((a[k].float() - b[k].float()).abs().max()) for k in a if a[k].numel())


def test_build_policy_is_seeded_and_leaves_the_global_rng_alone():
    before = torch.get_rng_state()
    a, b, c = (build_policy("cpu-small", seed=s).state_dict() for s in (0, 0, 1))
    assert torch.equal(torch.get_rng_state(), before)
    assert _max_diff(a, b) == 0.0
    assert _max_diff(a, c) > 0.0
    assert init_seed(0) != init_seed(1) and 0 <= init_seed(0) < 2 ** 63


def test_offline_and_online_runs_with_one_seed_are_bit_identical(tmp_path):
    data, runs = tmp_path / "data", tmp_path / "runs"
    assert main(["data", "collect", "--out", str(data), "--num-envs", "2", "--num-steps", "4",
                 "--num-negatives", "2", "--torch-threads", "1", "--no-progress", *TINY_ENV]) == 0
    off = {}
    for name, seed in (("a", 0), ("b", 0), ("c", 1)):
        assert main(["train", "offline", "--data", str(data), "--steps", "3", "--batch-size", "4", "--seed", str(seed),
                     "--image-size", "32", "--run-root", str(runs), "--run-name", f"off-{name}",
                     "--torch-threads", "1", "--no-progress"]) == 0
        off[name] = _weights(runs / f"off-{name}" / "checkpoints" / "iter-000003")
    assert _max_diff(off["a"], off["b"]) == 0.0
    assert _max_diff(off["a"], off["c"]) > 0.0
    on = {}
    for name, seed in (("a", 0), ("b", 0), ("c", 1)):
        assert main(["train", "online", "--iterations", "1", "--seed", str(seed), "--run-root", str(runs),
                     "--run-name", f"on-{name}", *TINY_ONLINE]) == 0
        on[name] = _weights(runs / f"on-{name}" / "checkpoints" / "iter-000001")
    assert _max_diff(on["a"], on["b"]) == 0.0
    assert _max_diff(on["a"], on["c"]) > 0.0
