"""``load_scene_any``: any supported scene file into a :class:`~navol.scenes.scene.Scene`, by extension.

After checking that the file exists, is not empty and that its first bytes match
the extension (:func:`navol.scenes.importers.check_file`) it dispatches: ``.npz``
(NavOL native, :meth:`Scene.load`, returned exactly as saved), mesh files
(GLB/GLTF/OBJ/PLY, :func:`navol.scenes.importers.load_mesh_file`),
``.usd/.usda/.usdc`` (:mod:`navol.scenes.usd`, needs the ``usd`` extra),
3D-FRONT ``.json`` (:mod:`navol.scenes.front3d`) and Gazebo ``.world/.sdf``
(:mod:`navol.scenes.sdf`; DAE meshes need the ``gazebo`` extra). Every problem is one
:class:`~navol.errors.SceneError` naming the file. Imported scenes are raw: run
:func:`navol.scenes.repair.repair_scene` to clean them and put the floor at z = 0.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

from navol.errors import ConfigError
from navol.scenes.front3d import Front3DConfig, load_front3d
from navol.scenes.importers import SDF_SUFFIXES, USD_SUFFIXES, ImportConfig, check_file, load_mesh_file
from navol.scenes.scene import Scene
from navol.scenes.sdf import SdfConfig, load_sdf
from navol.scenes.usd import load_usd  # pxr (the usd extra) is imported only when a USD file is read

__all__ = ["load_scene_any"]


def load_scene_any(path: str | os.PathLike, cfg: ImportConfig | None = None, front3d_cfg=None,
                   sdf_cfg: SdfConfig | None = None, **kw: Any) -> Scene:
    """Load any supported scene file by extension (see the module docstring).

    ``kw`` may name fields of :class:`ImportConfig` (``up``, ``scale``, ...), of
    :class:`navol.scenes.front3d.Front3DConfig` (``future_dir``, ...) for 3D-FRONT
    files or of :class:`navol.scenes.sdf.SdfConfig` (``model_paths``, ...) for SDF
    files. Returns a raw (unrepaired) Scene; ``.npz`` files are returned exactly as saved.
    """
    cfg = cfg or ImportConfig()
    own = {f.name for f in dataclasses.fields(ImportConfig)}
    mine = {k: v for k, v in kw.items() if k in own}
    rest = {k: v for k, v in kw.items() if k not in own}
    cfg = dataclasses.replace(cfg, **mine) if mine else cfg
    p = check_file(path)
    suffix = p.suffix.lower()
    if suffix == ".json":
        fcfg = front3d_cfg or Front3DConfig()
        bad = set(rest) - {f.name for f in dataclasses.fields(Front3DConfig)}
        if bad:
            raise ConfigError(f"load_scene_any: unknown options {sorted(bad)}")
        return load_front3d(p, dataclasses.replace(fcfg, **rest) if rest else fcfg, cfg)
    if suffix in SDF_SUFFIXES:
        scfg = sdf_cfg or SdfConfig()
        bad = set(rest) - {f.name for f in dataclasses.fields(SdfConfig)}
        if bad:
            raise ConfigError(f"load_scene_any: unknown options {sorted(bad)} for {suffix} files")
        return load_sdf(p, dataclasses.replace(scfg, **rest) if rest else scfg, cfg)
    if rest:
        raise ConfigError(f"load_scene_any: unknown options {sorted(rest)} for {suffix} files")
    if suffix == ".npz":
        return Scene.load(p)
    if suffix in USD_SUFFIXES:
        return load_usd(p, cfg)
    return load_mesh_file(p, cfg=cfg)
