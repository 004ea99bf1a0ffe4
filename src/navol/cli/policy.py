"""``navol policy``: inspect, benchmark and import policies.

  navol policy info [--preset NAME]                     parameter counts per part
  navol policy bench [--preset NAME] [--num-envs 64]    latency per stage (encode/sample/rank)
  navol policy import-navdp --navdp CKPT [--navol PT] --out DIR
  navol policy validate CKPT [CKPT ...] --out FILE       closed-loop SR on training-pool episodes
  navol policy calibrate CKPT [--write]                  NavDP stop-value offset (navol.serve.calibration)
"""

from __future__ import annotations

import argparse
import json

from navol.cli.argtypes import int_at_least, nonneg_int, positive_int


def register(subparsers) -> None:
    from navol.config import add_config_args
    from navol.policy.policy import NavPolicyConfig

    p = subparsers.add_parser("policy", help="inspect, benchmark and import diffusion policies",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="policy_cmd", metavar="CMD")

    info = sub.add_parser("info", help="parameter counts per part")
    info.add_argument("--preset", default="cpu-small", help="cpu-small | paper | paper-16")
    info.add_argument("--checkpoint", default=None, help="a checkpoint directory instead of a preset")
    info.add_argument("--json", action="store_true", help="print JSON")
    add_config_args(info, NavPolicyConfig)
    info.set_defaults(func=cmd_info)

    bench = sub.add_parser("bench", help="latency per stage on synthetic observations")
    bench.add_argument("--preset", default="cpu-small")
    bench.add_argument("--checkpoint", nargs="+", default=None,
                       help="checkpoint directories instead of a preset, timed one after another in this process")
    bench.add_argument("--num-envs", type=positive_int, default=64)
    bench.add_argument("--samples", type=positive_int, default=None, help="S (default: the preset's)")
    bench.add_argument("--sampler", choices=("ddpm", "ddim"), default=None, help="ddpm | ddim")
    bench.add_argument("--steps", type=positive_int, default=None, help="denoising steps (default: the preset's)")
    bench.add_argument("--repeats", type=positive_int, default=5)
    bench.add_argument("--threads", type=positive_int, default=None, help="torch threads")
    bench.add_argument("--train-batch", type=nonneg_int, default=64, help="rows per timed training step (0: skip)")
    add_config_args(bench, NavPolicyConfig)
    bench.set_defaults(func=cmd_bench)

    imp = sub.add_parser("import-navdp", help="convert NavDP (+ NavOL) weights to a NavOL checkpoint")
    imp.add_argument("--navdp", required=True, help="NavDP state dict (navdp-cross-modal.ckpt)")
    imp.add_argument("--navol", default=None, help="NavOL policy state dict (navol-mpc-iter*.pt)")
    imp.add_argument("--out", required=True, help="output checkpoint directory")
    imp.add_argument("--image-size", type=int_at_least(14), default=224)
    imp.add_argument("--point-third-input", type=float, default=1.0,
                     help="constant third input of the point encoder (NavDP's server: 1; NavOL's env: 0)")
    imp.set_defaults(func=cmd_import)

    from navol.experiment.selection import SelectionConfig
    val = sub.add_parser("validate", help="closed-loop validation on training-pool episodes (model selection; "
                         "the benchmark's scenes are never touched)")
    val.add_argument("checkpoints", nargs="+", help="checkpoint directories (each gets the same episodes)")
    val.add_argument("--names", nargs="+", default=None, help="a label per checkpoint (default: the paths)")
    val.add_argument("--out", required=True, help="JSON file of val/* per checkpoint")
    add_config_args(val, SelectionConfig)
    val.set_defaults(func=cmd_validate)

    from navol.serve.calibration import CalibrationConfig
    cal = sub.add_parser("calibrate", help="measure the critic-value offset that gives NavDP's stop threshold its "
                         "meaning (closed loop in training-pool scenes); --write stores it in the checkpoint")
    cal.add_argument("checkpoint", help="checkpoint directory")
    cal.add_argument("--write", action="store_true", help="store the offset as inference.navdp_value_offset")
    add_config_args(cal, CalibrationConfig)
    cal.set_defaults(func=cmd_calibrate)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])


def _policy(args):
    from navol.config import config_from_args
    from navol.policy.policy import NavPolicy
    from navol.policy.presets import policy_config

    if getattr(args, "checkpoint", None):
        from navol.policy.checkpoint import load_checkpoint
        return load_checkpoint(args.checkpoint)[0]
    cfg = config_from_args(type(policy_config(args.preset)), args, base=policy_config(args.preset))
    return NavPolicy(cfg)


def cmd_info(args) -> int:
    pol = _policy(args)
    counts = pol.parameter_counts()
    if args.json:
        print(json.dumps(counts, indent=2))
        return 0
    print(f"preset {pol.cfg.name}: {pol.cfg.num_tokens} tokens × d {pol.cfg.d_model}, "
          f"memory {pol.cfg.memory_size}, goals {','.join(pol.cfg.goal_types)}")
    for k, v in counts.items():
        print(f"  {k:<16} {v:>13,d}  ({v / 1e6:.2f} M)")
    return 0


def cmd_bench(args) -> int:
    import torch

    from navol.policy.checkpoint import load_checkpoint

    if args.threads:
        torch.set_num_threads(args.threads)
    if args.checkpoint:
        policies = [(f"checkpoint {c}", load_checkpoint(c)[0]) for c in args.checkpoint]
    else:
        pol = _policy(args)
        policies = [(f"preset {pol.cfg.name}", pol)]
    for label, pol in policies:
        _bench_one(args, label, pol.eval())
    return 0


def _bench_one(args, label: str, pol) -> None:
    import torch

    from navol.policy.latency import measure_latency, measure_train_step

    s = args.samples if args.samples is not None else pol.cfg.inference.num_samples
    lat = measure_latency(pol, args.num_envs, s, args.repeats, args.sampler, args.steps)
    steps = args.steps if args.steps is not None else pol.cfg.inference.steps
    print(f"{label}, {args.num_envs} envs, S={s}, {args.sampler or pol.cfg.inference.sampler} "
          f"{steps} steps, torch threads {torch.get_num_threads()} (median of {args.repeats}):")
    for k, v in lat.items():
        print(f"  {k:<8} {v * 1e3:9.1f} ms")
    if args.train_batch > 0:
        rate = measure_train_step(pol, args.train_batch, max(2, args.repeats // 2))
        print(f"  train    {rate:9.0f} samples/s (cached tokens, batch {args.train_batch})")


def cmd_import(args) -> int:
    from navol.policy.checkpoint import save_checkpoint
    from navol.policy.navdp_import import import_navdp

    pol, report = import_navdp(args.navdp, args.navol, image_size=args.image_size,
                               third_input=args.point_third_input)
    save_checkpoint(args.out, pol)
    print(f"wrote {args.out}: preset {report['preset']}, {report['num_navdp_keys']} NavDP keys, "
          f"filled {', '.join(report['filled'])}, {len(report['overlaid'])} NavOL keys overlaid; "
          f"position tables resized to {report['pos_grid']}x{report['pos_grid']} as NavDP, "
          f"point goal third input {report['third_input']:g}")
    for label, path, ignored in (("NavDP", args.navdp, report["ignored"]),
                                 ("NavOL", args.navol, report["navol_ignored"])):
        if ignored:
            print(f"ignored {len(ignored)} keys of {label} file {path}:")
            for key, reason in ignored.items():
                print(f"  {key}: {reason}")
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    """Closed-loop validation of checkpoints on the same training-pool episodes; writes JSON."""
    import torch

    from navol.atomic import write_atomic
    from navol.config import config_from_args
    from navol.errors import ConfigError
    from navol.experiment.selection import SelectionConfig, validate_checkpoint

    names = args.names or args.checkpoints
    if len(names) != len(args.checkpoints):
        raise ConfigError(f"--names: {len(names)} names for {len(args.checkpoints)} checkpoints")
    torch.set_num_threads(1)
    cfg = config_from_args(SelectionConfig, args)
    results = {n: validate_checkpoint(ck, cfg) for n, ck in zip(names, args.checkpoints)}
    write_atomic(args.out, json.dumps({"config": cfg.__dict__, "checkpoints": dict(zip(names, args.checkpoints)),
                                       "results": results}, indent=2, sort_keys=True) + "\n")
    for n, r in results.items():
        print(f"{n}: SR {100 * r['val/success']:.1f} %, SPL {r['val/spl']:.3f}, collisions {r['val/collisions']:.2f}")
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Measure (and with --write store) the NavDP stop-value offset of a checkpoint."""
    import torch

    from navol.config import config_from_args
    from navol.policy import load_checkpoint
    from navol.serve.calibration import CalibrationConfig, closed_loop_values, describe, navdp_offset, write_offset

    torch.set_num_threads(1)
    cfg = config_from_args(CalibrationConfig, args)
    policy, _ = load_checkpoint(args.checkpoint)
    values = closed_loop_values(policy, cfg)
    offset = navdp_offset(values, cfg)
    print(describe(values, offset, cfg, float(policy.cfg.inference.navdp_value_offset)))
    if args.write:
        path = write_offset(args.checkpoint, offset, cfg, values.size)
        print(f"written to {path}")
    return 0
