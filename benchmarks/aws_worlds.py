"""Import every AWS RoboMaker Gazebo world found under a directory and tabulate what it becomes.

Run:  .venv/bin/python benchmarks/aws_worlds.py ROOT [--out DIR] [--worlds small_house,bookstore]

ROOT holds one checkout per world repository (``aws-robomaker-small-house-world``
and the others, MIT-0), each with ``worlds/*.world`` and ``models/``. Every world
is imported as ``navol scenes import WORLD --models REPO/models`` does (SDF import,
then repair), with includes that resolve nowhere skipped (``--sdf.missing-models
warn``: the hospital's Gazebo Fuel models are not in its repository; ``--extra-models
DIR`` adds directories such as the hospital's ``fuel_models``). Each level is then
checked as ``navol scenes check`` does (agent radius 0.2 m, height 1.0 m, 3 episodes).
Writes ``DIR/<world>.npz``, ``DIR/aws_worlds.json`` and ``DIR/aws_worlds.md`` (the table).
A world that fails is a row with its error; the script never stops at one.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from navol.cli.scenes_check import check_level  # noqa: E402
from navol.errors import NavolError  # noqa: E402
from navol.nav import EpisodeSamplerConfig, WalkableMapConfig  # noqa: E402
from navol.scenes.repair import repair_scene  # noqa: E402
from navol.scenes.sdf import SdfConfig, load_sdf  # noqa: E402

logger = logging.getLogger("aws_worlds")


def find_worlds(root: Path, only: set[str] | None) -> list[tuple[Path, Path]]:
    """(world file, its repository's models directory) for every ``*/worlds/*.world`` under root."""
    out = []
    for world in sorted(root.glob("*/worlds/*.world")):
        if only and world.stem not in only:
            continue
        out.append((world, world.parent.parent / "models"))
    return out


def import_world(world: Path, models: Path, extra: list[str], out_dir: Path, args) -> dict:
    """Import, repair, save and check one world; a dict row (with ``error`` if it failed)."""
    row: dict = {"world": world.stem, "repository": world.parent.parent.name}
    t0 = time.perf_counter()
    try:
        cfg = SdfConfig(model_paths=(str(models), *extra), env_paths=False, missing_models="warn")
        raw = load_sdf(world, cfg)
        scene, report = repair_scene(raw, source=str(world))
    except NavolError as e:
        row.update(error=str(e), seconds=round(time.perf_counter() - t0, 1))
        return row
    path = scene.save(out_dir / f"{world.stem}.npz")
    md = raw.metadata
    row.update(file=path.name, triangles=scene.num_triangles, materials=len(scene.materials),
               models=md["models"], mesh_files=md["mesh_files"], missing_models=len(md["missing_models"]),
               collision_fallbacks=md["collision_fallbacks"], z_shift=round(report.z_shift, 3),
               repair_messages=list(report.messages), levels=[], import_seconds=round(time.perf_counter() - t0, 1))
    map_cfg, smp_cfg = WalkableMapConfig(), EpisodeSamplerConfig()
    for i, lv in enumerate(scene.levels):
        r = check_level(scene, i, args.radius, args.height, args.episodes, args.min_area, 0, map_cfg, smp_cfg)
        r["level"], r["floor_z"] = lv.name, round(lv.floor_z, 3)
        row["levels"].append(r)
    row["usable"] = all(r["usable"] for r in row["levels"])
    row["seconds"] = round(time.perf_counter() - t0, 1)
    return row


def markdown(rows: list[dict], args) -> str:
    """The table: one line per level (worlds that failed: one line with the error)."""
    lines = [f"Agent radius {args.radius} m, height {args.height} m; `navol scenes check` numbers.", "",
             "| world | triangles | level (floor z) | walkable m² | free m² | islands | largest island m² "
             "| usable | notes |", "|---|---:|---|---:|---:|---:|---:|---|---|"]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['world']} | – | – | – | – | – | – | no | import failed: {r['error']} |")
            continue
        notes = []
        if r["missing_models"]:
            notes.append(f"{r['missing_models']} missing models skipped")
        if r["collision_fallbacks"]:
            notes.append(f"{r['collision_fallbacks']} visual meshes replaced by collision")
        for k, lv in enumerate(r["levels"]):
            first = k == 0
            note = "; ".join(([*notes] if first else []) + ([lv["problem"]] if lv.get("problem") else []))
            if "walkable_area_m2" not in lv:
                lines.append(f"| {r['world'] if first else ''} | {r['triangles'] if first else ''} | {lv['level']} "
                             f"({lv['floor_z']} m) | – | – | – | – | no | {note} |")
                continue
            lines.append(f"| {r['world'] if first else ''} | {r['triangles'] if first else ''} | {lv['level']} "
                         f"({lv['floor_z']} m) | {lv['walkable_area_m2']:.1f} | {lv['free_area_m2']:.1f} | "
                         f"{lv['islands']} | {lv['largest_island_m2']:.1f} | {'yes' if lv['usable'] else 'no'} "
                         f"| {note} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", type=Path, help="directory holding the world repositories")
    ap.add_argument("--out", type=Path, default=Path("aws_worlds_out"), help="output directory")
    ap.add_argument("--worlds", default="", help="comma-separated world names (file stems); default all")
    ap.add_argument("--extra-models", action="append", default=[], help="more model directories (e.g. fuel_models)")
    ap.add_argument("--radius", type=float, default=0.2)
    ap.add_argument("--height", type=float, default=1.0)
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--min-area", type=float, default=4.0)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    args.out.mkdir(parents=True, exist_ok=True)
    worlds = find_worlds(args.root, set(filter(None, args.worlds.split(","))) or None)
    if not worlds:
        print(f"no */worlds/*.world under {args.root}", file=sys.stderr)
        return 1
    rows = []
    for world, models in worlds:
        print(f"{world} ...", file=sys.stderr, flush=True)
        rows.append(import_world(world, models, args.extra_models, args.out, args))
        (args.out / "aws_worlds.json").write_text(json.dumps(rows, indent=2))
    table = markdown(rows, args)
    (args.out / "aws_worlds.md").write_text(table)
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
