"""``navol scenes``: generate, import, inspect, stack and preview scene files.

Sub-verbs::

    navol scenes generate --style home --seed 3 --out home3.npz   (+ every ProceduralConfig field)
    navol scenes import house.glb --out house.npz                 (repair on by default)
    navol scenes import worlds/house.world --models models --out house.npz   (Gazebo SDF)
    navol scenes info house.npz [--json]
    navol scenes stack a.npz b.npz c.npz --out stack.npz [--spacing 10] [--strict-spacing]
    navol scenes preview house.npz --out house.png [--level 0]

Other verbs may add sub-verbs: every module named in :data:`EXTRA_SCENE_COMMANDS`
that exists gets ``register(scenes_subparsers)`` called.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import json
import logging
from typing import Any

from navol.cli.argtypes import nonneg_float, positive_float
from navol.config import add_config_args, apply_overrides

logger = logging.getLogger(__name__)

#: Modules adding ``navol scenes`` sub-verbs through ``register(scenes_subparsers)``; missing ones are skipped.
EXTRA_SCENE_COMMANDS = ("navol.cli.scenes_check",)


def _cfg_overrides(args: argparse.Namespace, prefix: str = "", exclude: tuple[str, ...] = ()) -> dict[str, str]:
    """The ``cfg:`` flags given whose name starts with ``prefix`` (removed) and none of ``exclude``."""
    out = {}
    for k, v in vars(args).items():
        if k.startswith("cfg:" + prefix) and not k[4:].startswith(exclude or ("\0",)):
            out[k[4 + len(prefix):]] = v
    return out


def _generator_config_class():
    try:
        from navol.scenes.procedural import ProceduralConfig
    except ModuleNotFoundError as e:
        if e.name == "navol.scenes.procedural":
            return None
        raise
    return ProceduralConfig


# --------------------------------------------------------------- commands
def cmd_generate(args: argparse.Namespace) -> int:
    """Generate a procedural scene and save it."""
    from navol.errors import SceneError

    cls = _generator_config_class()
    if cls is None:
        raise SceneError(args.out, "the procedural generator (navol.scenes.procedural) is not installed")
    from navol.scenes.procedural import generate_scene

    cfg = apply_overrides(cls(), _cfg_overrides(args))
    scene = generate_scene(cfg)
    path = scene.save(args.out)
    s = scene.summary()
    print(f"{path}: {s['triangles']} triangles, {len(s['materials'])} materials, hash {s['hash'][:16]}")
    return 0


def cmd_import(args: argparse.Namespace) -> int:
    """Import any supported file, repair it (unless --no-repair) and save it as .npz."""
    from navol.scenes.front3d import Front3DConfig
    from navol.scenes.importers import ImportConfig
    from navol.scenes.loader import load_scene_any
    from navol.scenes.repair import RepairConfig, repair_scene
    from navol.scenes.sdf import SdfConfig

    icfg = apply_overrides(ImportConfig(), _cfg_overrides(args, exclude=("front3d.", "repair.", "sdf.")))
    fcfg = apply_overrides(Front3DConfig(), _cfg_overrides(args, "front3d."))
    rcfg = apply_overrides(RepairConfig(), _cfg_overrides(args, "repair."))
    scfg = apply_overrides(SdfConfig(), _cfg_overrides(args, "sdf."))
    if args.models:
        scfg = dataclasses.replace(scfg, model_paths=tuple(args.models) + scfg.model_paths)
    scene = load_scene_any(args.file, icfg, front3d_cfg=fcfg, sdf_cfg=scfg)
    report = None
    if not args.no_repair:
        scene, report = repair_scene(scene, source=args.file, cfg=rcfg)
        for msg in report.messages:
            logger.warning("%s", msg)
    path = scene.save(args.out)
    if args.report and report is not None:
        with open(args.report, "w", encoding="utf-8") as fh:
            json.dump(report.to_dict(), fh, indent=2)
    print(f"{path}: {scene.num_triangles} triangles, {len(scene.materials)} materials, "
          f"hash {scene.content_hash()[:16]}" + (f"\n{report.summary()}" if report else ""))
    return 0


def _info_text(path: str, s: dict[str, Any]) -> str:
    lines = [f"file       {path}",
             f"triangles  {s['triangles']}  (vertices {s['vertices']})",
             f"bounds     {s['bounds_min']} .. {s['bounds_max']} m",
             f"hash       {s['hash']}",
             f"levels     {len(s['levels'])}"]
    for lv in s["levels"]:
        lines.append(f"  {lv['name']:<20} floor {lv['floor_z']:8.3f} m  z [{lv['z_range'][0]:.3f}, "
                     f"{lv['z_range'][1]:.3f}]  {lv['triangles']} triangles")
    lines.append(f"materials  {len(s['materials'])}")
    for name, n in s["materials"].items():
        lines.append(f"  {name:<20} {n} triangles")
    return "\n".join(lines)


def cmd_info(args: argparse.Namespace) -> int:
    """Print triangles, bounds, levels, materials and the content hash."""
    from navol.scenes.loader import load_scene_any

    scene = load_scene_any(args.file)
    s = scene.summary()
    if args.json:
        print(json.dumps({"file": args.file, **s}, indent=2, sort_keys=True, default=str))
    else:
        print(_info_text(args.file, s))
    return 0


def cmd_stack(args: argparse.Namespace) -> int:
    """Stack scene files vertically into one compound scene."""
    from pathlib import Path

    from navol.scenes.compound import stack_scenes
    from navol.scenes.loader import load_scene_any

    scenes = [load_scene_any(f) for f in args.files]
    names = args.names.split(",") if args.names else [Path(f).stem for f in args.files]
    out = stack_scenes(scenes, spacing=args.spacing, names=names, min_gap=args.min_gap,
                       fit="error" if args.strict_spacing else "grow")
    path = out.save(args.out)
    used = out.metadata["compound"]["spacing"]
    grown = f" (grown from {args.spacing:g} m to fit)" if used > args.spacing else ""
    print(f"{path}: {len(out.levels)} levels, {out.num_triangles} triangles, spacing {used:g} m{grown}, "
          f"hash {out.content_hash()[:16]}")
    return 0


def cmd_preview(args: argparse.Namespace) -> int:
    """Write a top-down picture of one level."""
    from navol.scenes.loader import load_scene_any
    from navol.viz.scene_preview import render_preview

    scene = load_scene_any(args.file)
    level: int | str = int(args.level) if str(args.level).lstrip("-").isdigit() else args.level
    render_preview(scene, args.out, level=level)
    print(args.out)
    return 0


# --------------------------------------------------------------- parsers
def _add_generate(sub) -> None:
    p = sub.add_parser("generate", help="generate a procedural indoor scene",
                       description="Generate a procedural scene; every ProceduralConfig field is a flag.")
    p.add_argument("--out", required=True, help="output scene file (.npz)")
    cls = _generator_config_class()
    if cls is not None:
        add_config_args(p, cls)
    p.set_defaults(func=cmd_generate)


def _add_import(sub) -> None:
    from navol.scenes.front3d import Front3DConfig
    from navol.scenes.importers import ImportConfig
    from navol.scenes.repair import RepairConfig
    from navol.scenes.sdf import SdfConfig

    p = sub.add_parser("import", help="import GLB/GLTF/OBJ/PLY/USD/3D-FRONT/Gazebo SDF into .npz (with repair)",
                       description="Import a scene file, repair and normalise it, save it as .npz.")
    p.add_argument("file", help="input file (.glb .gltf .obj .ply .usd .usda .usdc .json .world .sdf .npz)")
    p.add_argument("--models", action="append", default=[], metavar="DIR",
                   help="SDF: a directory of Gazebo models (DIR/NAME/model.config) for model://NAME; "
                        "repeat for several, searched in order before GAZEBO_MODEL_PATH")
    p.add_argument("--out", required=True, help="output scene file (.npz)")
    p.add_argument("--no-repair", action="store_true", help="skip repair/normalisation")
    p.add_argument("--report", default=None, help="also write the repair report as JSON here")
    add_config_args(p, ImportConfig)
    add_config_args(p, Front3DConfig, prefix="front3d.")
    add_config_args(p, RepairConfig, prefix="repair.")
    add_config_args(p, SdfConfig, prefix="sdf.")
    p.set_defaults(func=cmd_import)


def register(subparsers) -> None:
    """Add the ``scenes`` verb and its sub-verbs."""
    parser = subparsers.add_parser("scenes", help="generate, import, inspect, stack and preview scenes",
                                   description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="scenes_verb", metavar="SUBVERB")
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])
    _add_generate(sub)
    _add_import(sub)
    p = sub.add_parser("info", help="triangles, bounds, levels, materials, hash of a scene file")
    p.add_argument("file")
    p.add_argument("--json", action="store_true", help="machine-readable JSON output")
    p.set_defaults(func=cmd_info)
    p = sub.add_parser("stack", help="stack scenes vertically into one compound scene")
    p.add_argument("files", nargs="+", help="scene files, bottom first")
    p.add_argument("--out", required=True, help="output scene file (.npz)")
    p.add_argument("--spacing", type=positive_float, default=10.0,
                   help="least vertical distance between floors [m]; grows to fit taller scenes")
    p.add_argument("--strict-spacing", action="store_true",
                   help="a scene taller than --spacing allows is an error (the spacing does not grow)")
    p.add_argument("--min-gap", type=nonneg_float, default=0.5, help="least gap [m] between stacked scenes")
    p.add_argument("--names", default=None, help="comma-separated level names (default: file stems)")
    p.set_defaults(func=cmd_stack)
    p = sub.add_parser("preview", help="top-down picture of a scene level (PNG)")
    p.add_argument("file")
    p.add_argument("--out", required=True, help="output image (.png)")
    p.add_argument("--level", default="0", help="level index or name")
    p.set_defaults(func=cmd_preview)
    for name in EXTRA_SCENE_COMMANDS:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name == name:
                continue
            raise
        mod.register(sub)
