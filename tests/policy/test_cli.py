import argparse
import dataclasses
import os
import stat

import torch
from safetensors.torch import save_file

from navol.cli import policy as cli
from navol.policy.checkpoint import load_checkpoint, save_checkpoint
from navol.policy.policy import NavPolicy
from navol.policy.presets import policy_config

from .test_navdp_import import navdp_state_dict


def _run(argv):
    p = argparse.ArgumentParser()
    cli.register(p.add_subparsers())
    a = p.parse_args(argv)
    return a.func(a)


def test_info_with_overrides(capsys):
    assert _run(["policy", "info", "--preset", "cpu-small", "--d-model", "64", "--denoiser.num-layers", "2"]) == 0
    out = capsys.readouterr().out
    assert "d 64" in out and "denoiser_critic" in out and "total" in out


def test_import_navdp_cli(tmp_path, capsys):
    g = torch.Generator().manual_seed(1)
    sd = navdp_state_dict(lambda s: torch.randn(s, generator=g) * 0.02, width=64, vit_depth=1, d=64,
                          layers=1, memory=1, queries=4, comp_ff=32, pos=17)
    sd = {"module." + k: v for k, v in sd.items()}
    sd["module.ema_decay"] = torch.tensor(0.999)
    torch.save({"state_dict": sd, "epoch": 3}, tmp_path / "navdp.ckpt")
    old = os.umask(0o022)
    try:
        assert _run(["policy", "import-navdp", "--navdp", str(tmp_path / "navdp.ckpt"),
                     "--out", str(tmp_path / "ck")]) == 0
    finally:
        os.umask(old)
    out = capsys.readouterr().out
    assert "module.decoder_layer.norm1.weight: NavDP's unused template layer" in out
    assert "module.ema_decay: no NavDP_Policy parameter has this name" in out
    assert "epoch: top-level entry" in out and "third input 1" in out
    pol, _ = load_checkpoint(tmp_path / "ck")
    assert pol.cfg.memory_size == 1 and pol.cfg.num_tokens == 4 and pol.cfg.point_goal.third_input == 1.0
    for f in [tmp_path / "ck", *(tmp_path / "ck").iterdir()]:  # normal permissions, not mkstemp's 0600
        assert stat.S_IMODE(f.stat().st_mode) == (0o755 if f.is_dir() else 0o644), f


def test_bench_cli_prints_stages(capsys):
    assert _run(["policy", "bench", "--num-envs", "2", "--repeats", "1", "--samples", "2", "--steps", "2",
                 "--sampler", "ddim", "--d-model", "32", "--train-batch", "4"]) == 0
    out = capsys.readouterr().out
    for stage in ("encode", "sample", "rank", "rollout", "deploy", "train"):
        assert stage in out


def test_every_policy_config_field_is_documented():
    import dataclasses
    import typing

    from navol.config import field_docs
    from navol.policy.policy import NavPolicyConfig

    def walk(cls):
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            assert f.name in field_docs(cls), f"{cls.__name__}.{f.name} has no doc"
            if dataclasses.is_dataclass(hints[f.name]):
                walk(hints[f.name])
    walk(NavPolicyConfig)


def test_bench_cli_times_each_checkpoint_in_one_run(tmp_path, capsys):
    cfg = dataclasses.replace(policy_config("cpu-small"), d_model=32)
    for name in ("a", "b"):
        save_checkpoint(tmp_path / name, NavPolicy(cfg))
    assert _run(["policy", "bench", "--checkpoint", str(tmp_path / "a"), str(tmp_path / "b"), "--num-envs", "2",
                 "--repeats", "1", "--samples", "2", "--steps", "2", "--train-batch", "0"]) == 0
    out = capsys.readouterr().out
    assert out.count("rollout") == 2 and f"checkpoint {tmp_path / 'a'}, 2 envs" in out and str(tmp_path / "b") in out
