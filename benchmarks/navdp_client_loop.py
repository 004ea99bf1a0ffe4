"""NavDP's client drives a checkpoint served by ``navol serve``: closed loop, paired against in-process.

    .venv/bin/python benchmarks/navdp_client_loop.py --checkpoint checkpoints/cpu-small-v1 \
        --episodes-per-scene 10 --out results/serve-navdp [--navdp-client NAVDP/utils_tasks/client_utils.py]

The same benchmark episodes (``--episodes-per-scene`` of each of the 8 scenes of
``benchmarks/navol-procedural-v1``, its 120 s cap) are driven twice by the same checkpoint:

1. in process (``navol bench eval --agent policy:CKPT``: its own inference settings);
2. through HTTP: the server (``navol serve``: NavDP endpoints, ``--navdp-compat true``, the
   checkpoint's inference settings) answers ``/pointgoal_step`` requests that a NavDP client
   sends with the simulator's frames (JPEG RGB, depth x 10000 PNG), after ``/navigator_reset``
   with NavDP's default stop threshold (-3); the returned trajectories drive the robot.

With ``--navdp-client`` the requests are made by NavDP's own ``client_utils.py`` (from a NavDP
checkout; not shipped here); without it by ``navol.serve.client.NavDPClient``, which encodes
the same way. Prints SR of both and the paired difference served − in-process with its 95 % CI,
and writes both record CSVs and ``summary.json`` under ``--out``.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", default="checkpoints/cpu-small-v1")
    ap.add_argument("--benchmark", default="benchmarks/navol-procedural-v1")
    ap.add_argument("--episodes-per-scene", type=int, default=10)
    ap.add_argument("--num-envs", type=int, default=16)
    ap.add_argument("--stop-threshold", type=float, default=-3.0, help="sent with /navigator_reset (NavDP: -3)")
    ap.add_argument("--navdp-client", default=None, help="NavDP's utils_tasks/client_utils.py (optional)")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    import torch
    torch.set_num_threads(1)
    from navol.bench.benchmark import Benchmark
    from navol.bench.comparison import compare_results
    from navol.bench.evaluator import EvalConfig, evaluate
    from navol.bench.records import write_records
    from navol.bench.registry import make_agent
    from navol.policy import load_checkpoint
    from navol.serve.client import NavDPClient
    from navol.serve.navdp_agent import NavDPModuleClient, NavDPWireAgent, load_navdp_client_module
    from navol.serve.server import ServerConfig, ServerThread, create_app
    from navol.serve.service import PolicyService
    from navol.sim.camera import Intrinsics

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    bench = Benchmark(args.benchmark)
    cfg = EvalConfig(num_envs=args.num_envs, episodes_per_scene=args.episodes_per_scene, keep_trajectories=False)
    t0 = time.perf_counter()
    inproc = evaluate(make_agent(f"policy:{args.checkpoint}", bench.manifest), bench, cfg, name="in-process")
    t_in = time.perf_counter() - t0
    cam = bench.manifest.camera
    intr = Intrinsics.from_hfov(int(cam["width"]), int(cam["height"]), float(cam["hfov_deg"])).matrix()
    policy, _ = load_checkpoint(args.checkpoint)
    with ServerThread(create_app(PolicyService(policy), ServerConfig(navdp_compat=True))) as st:
        if args.navdp_client:
            client = NavDPModuleClient(load_navdp_client_module(args.navdp_client), st.port)
            how = f"NavDP's own client ({args.navdp_client})"
        else:
            client = NavDPClient(st.url)
            how = "navol.serve.client.NavDPClient (NavDP's wire format)"
        agent = NavDPWireAgent(client, intr, args.stop_threshold)
        t0 = time.perf_counter()
        served = evaluate(agent, bench, cfg, name="served-navdp")
        t_srv = time.perf_counter() - t0
    write_records(out / "in-process.csv", inproc)
    write_records(out / "served-navdp.csv", served)
    cmp = compare_results(inproc, served)
    d = cmp.diff["success"]
    offset = float(policy.cfg.inference.navdp_value_offset)
    summary = {"checkpoint": args.checkpoint, "episodes": cmp.n, "client": how, "stop_threshold": args.stop_threshold,
               "navdp_value_offset": offset, "in_process_sr": cmp.a["success"].mean,
               "served_sr": cmp.b["success"].mean, "served_minus_in_process": d.to_dict(),
               "requests": agent.steps, "seconds": {"in_process": round(t_in, 1), "served": round(t_srv, 1)}}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    lines = [f"{cmp.n} episodes; requests by {how}; stop threshold {args.stop_threshold:g}, "
             f"checkpoint offset {offset:.3f}",
             f"SR in process {100 * cmp.a['success'].mean:.1f} %, served through NavDP's protocol "
             f"{100 * cmp.b['success'].mean:.1f} %: served − in-process = {100 * d.mean:+.1f} "
             f"[{100 * d.lo:+.1f}, {100 * d.hi:+.1f}] SR points ({agent.steps} requests, {t_srv:.0f} s)"]
    print("\n".join(lines))
    cmd = "python benchmarks/navdp_client_loop.py " + " ".join(argv if argv is not None else sys.argv[1:])
    (out / "README.md").write_text("# NavDP's client driving a served checkpoint, against in-process\n\n"
                                   f"Written by `{cmd}`.\n\n" + "\n".join(f"    {x}" for x in lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
