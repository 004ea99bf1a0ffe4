"""``navol serve``: serve a policy checkpoint over HTTP (NavDP-compatible + native endpoints).

Example: ``navol serve --checkpoint runs/ckpt --host 127.0.0.1 --port 8888``. Every
:class:`navol.serve.server.ServerConfig` field is a flag (``--service.num-samples 16``,
``--service.sampler ddim``, ``--depth-limit 20``). Loopback by default: bind another
address only on a trusted network (the server has no authentication).
"""

from __future__ import annotations

import argparse
import logging

log = logging.getLogger(__name__)


def register(subparsers) -> None:
    """Add ``navol serve``."""
    from navol.config import add_config_args
    from navol.serve.server import ServerConfig

    p = subparsers.add_parser("serve", help="serve a policy checkpoint over HTTP (NavDP-compatible + native)",
                              description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", required=True, help="policy checkpoint directory (config.json + model.safetensors)")
    p.add_argument("--device", default="cpu", help="torch device for inference [default: cpu]")
    p.add_argument("--print-openapi", action="store_true", help="print the OpenAPI schema as JSON and exit")
    add_config_args(p, ServerConfig)
    p.set_defaults(func=cmd_serve)


def cmd_serve(args: argparse.Namespace) -> int:
    """Load the checkpoint and serve until interrupted."""
    import json

    from navol.config import config_from_args
    from navol.policy.checkpoint import load_checkpoint
    from navol.serve.server import ServerConfig, create_app, serve
    from navol.serve.service import PolicyService

    cfg = config_from_args(ServerConfig, args)
    policy, _ = load_checkpoint(args.checkpoint, map_location=args.device)
    service = PolicyService(policy, cfg.service)
    if args.print_openapi:
        print(json.dumps(create_app(service, cfg).openapi(), indent=2))
        return 0
    log.info("checkpoint %s: goal types %s, %d samples, %s x %d steps", args.checkpoint, list(service.goal_types),
             cfg.service.num_samples, cfg.service.sampler, service.default_steps)
    serve(service, cfg)
    return 0
