"""Gazebo / SDF worlds (``.world``, ``.sdf``) into a :class:`Scene`.

Follows the SDFormat specification (http://sdformat.org/spec) as Gazebo reads it:

* ``<world>`` holds ``<model>`` and ``<include>`` elements; a ``.sdf`` file whose
  root holds a ``<model>`` (a ``model.sdf``) is read as a world with that model.
  Models nest (``<model>`` and ``<include>`` inside ``<model>``), to any depth.
* ``<include><uri>model://NAME</uri>`` is resolved the ``GAZEBO_MODEL_PATH`` way:
  the first directory ``DIR`` (``SdfConfig.model_paths``, then ``GAZEBO_MODEL_PATH``,
  ``GZ_SIM_RESOURCE_PATH``, ``IGN_GAZEBO_RESOURCE_PATH``) holding ``DIR/NAME`` wins;
  its ``model.config`` names the model file (the ``<sdf>`` entry of the highest
  version; ``model.sdf`` when there is no ``model.config``). ``model://NAME/PATH``
  mesh URIs resolve the same way; ``file://`` and plain paths are absolute, or
  relative to the file that names them, else to a model directory's parent (the
  package root Gazebo's resource path points at: ``file://models/NAME/...``);
  see :mod:`navol.scenes.gazebo_model_path`. An include's ``<pose>`` replaces
  the included model's own ``<pose>`` (sdformat.org/spec, ``include/pose``).
* ``<pose>x y z roll pitch yaw</pose>`` [m, rad]: the rotation is about the fixed
  axes x, then y, then z (extrinsic), ``R = Rz(yaw) Ry(pitch) Rx(roll)``. Poses
  compose parent model -> nested model -> link -> visual/collision: a point p of
  a geometry lies at ``T_model T_link T_visual p`` in the world. ``relative_to``
  (SDF 1.7+) and ``frame`` (SDF 1.5/1.6) attributes naming another frame are not
  supported: they are logged and the pose is taken relative to the parent.
* Geometry: ``<mesh>`` (``<uri>``, ``<scale>`` per axis in the mesh frame; DAE,
  STL, OBJ and whatever else trimesh reads), ``<box>`` (``<size>``), ``<cylinder>``
  (``<radius>``, ``<length>`` along z), ``<sphere>`` (``<radius>``) and ``<plane>``
  (a finite quad, ``<size>`` wide, facing ``<normal>``). Other geometry
  (heightmap, polyline, capsule, ellipsoid, ...) is skipped with a warning.
* Visual geometry is used; a link's collision geometry replaces it when one of its
  visual meshes is missing or unreadable (a warning names the file), and when the
  link has no visual. ``SdfConfig.geometry = "collision"`` reads collision only.
* Meshes are used as Gazebo uses them: in the z-up world frame, with no axis
  conversion (Gazebo classic's ColladaLoader ignores COLLADA's ``<up_axis>``),
  scaled by a DAE's ``<unit meter>``. DAE needs pycollada (the ``gazebo`` extra).
  Colours: a mesh's own materials and textures (trimesh; a texture may lie anywhere
  in the model directory tree, as ``../materials/textures/x.png``); for primitives and for
  meshes without colour, the SDF ``<material>``'s ``<diffuse>``, else ``<ambient>``,
  else a few common ``Gazebo/<Colour>`` material scripts, else the default colour.
* ``model://sun`` (a light) has no geometry; ``model://ground_plane`` (shipped with
  Gazebo, not with worlds) is skipped unless found or ``SdfConfig.ground_plane`` is
  ``"plane"``. Lights, actors, ``<state>`` and physics are ignored.

Bad input is one :class:`SceneError` naming the file and the cause. The scene is
raw: :func:`navol.scenes.repair.repair_scene` finds the floor.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import logging
import os
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from navol.config import check, check_choice
from navol.errors import SceneError
from navol.scenes.gazebo_model_path import ModelPath, model_file, read_xml
from navol.scenes.importers import (SDF_SUFFIXES, ImportConfig, MeshPart, trimesh_parts, check_file,
                                    guess_kind, scene_from_parts)
from navol.scenes.scene import Material, Scene

logger = logging.getLogger(__name__)

__all__ = ["SdfConfig", "load_sdf", "pose_matrix", "SDF_SUFFIXES"]

_MAX_DEPTH = 32  # include nesting deeper than this is taken for a cycle
_PRIMITIVES = ("box", "cylinder", "sphere", "plane")
#: RGB (0..1) of common Gazebo material scripts (gazebo.material), for primitives without <diffuse>.
_SCRIPT_COLORS = {"grey": (0.7, 0.7, 0.7), "gray": (0.7, 0.7, 0.7), "darkgrey": (0.35, 0.35, 0.35),
                  "white": (1.0, 1.0, 1.0), "black": (0.0, 0.0, 0.0), "red": (1.0, 0.0, 0.0),
                  "green": (0.0, 1.0, 0.0), "blue": (0.0, 0.0, 1.0), "yellow": (1.0, 1.0, 0.0),
                  "wood": (0.6, 0.43, 0.26), "woodfloor": (0.6, 0.43, 0.26), "bricks": (0.6, 0.3, 0.2)}


@dataclass(frozen=True)
class SdfConfig:
    """How SDF worlds are read (see the module docstring for the conventions)."""

    model_paths: tuple[str, ...] = ()  # directories searched first for model://NAME (each holds NAME/model.config)
    env_paths: bool = True  # also search GAZEBO_MODEL_PATH, GZ_SIM_RESOURCE_PATH, IGN_GAZEBO_RESOURCE_PATH
    geometry: str = "visual"  # visual (collision where a visual mesh is missing) | collision
    missing_models: str = "error"  # an include that resolves nowhere: error | warn (skip it)
    ground_plane: str = "skip"  # unresolved model://ground_plane: skip | plane (Gazebo's 100 x 100 m quad)
    cylinder_sections: int = 24  # segments around a cylinder primitive
    sphere_subdivisions: int = 2  # icosphere subdivisions of a sphere primitive
    progress: bool = True  # progress bar while reading meshes (when there are 20 or more)

    def __post_init__(self) -> None:
        check(all(isinstance(d, str) and d for d in self.model_paths), "SdfConfig", "model_paths",
              f"must be non-empty directory names, got {self.model_paths!r}")
        check_choice(self, "geometry", ("visual", "collision"))
        check_choice(self, "missing_models", ("error", "warn"))
        check_choice(self, "ground_plane", ("skip", "plane"))
        check(self.cylinder_sections >= 3, "SdfConfig", "cylinder_sections",
              f"must be >= 3, got {self.cylinder_sections}")
        check(0 <= self.sphere_subdivisions <= 5, "SdfConfig", "sphere_subdivisions",
              f"must be in 0..5, got {self.sphere_subdivisions}")


# ------------------------------------------------------------------ poses
def pose_matrix(values) -> np.ndarray:
    """(4, 4) float64 transform of an SDF pose ``(x, y, z, roll, pitch, yaw)`` [m, rad].

    Rotation about the fixed axes x (roll), then y (pitch), then z (yaw):
    ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (sdformat.org/tutorials, "pose").
    """
    x, y, z, r, p, w = (float(v) for v in values)
    cr, sr, cp, sp, cw, sw = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(w), np.sin(w)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cw, -sw, 0], [sw, cw, 0], [0, 0, 1]])
    m = np.eye(4)
    m[:3, :3] = rz @ ry @ rx
    m[:3, 3] = (x, y, z)
    return m


def _floats(text: str | None, n: int, source: str, what: str) -> list[float] | None:
    """``n`` numbers from an element's text, None if absent; SceneError if malformed."""
    if text is None or not text.strip():
        return None
    try:
        vals = [float(t) for t in text.split()]
    except ValueError:
        raise SceneError(source, f"<{what}> must hold {n} numbers, got {text.strip()!r}") from None
    if len(vals) != n or not np.isfinite(vals).all():
        raise SceneError(source, f"<{what}> must hold {n} finite numbers, got {text.strip()!r}")
    return vals


def _pose(elem: ET.Element, source: str, where: str) -> np.ndarray | None:
    """(4, 4) transform of ``elem``'s own ``<pose>`` child, or None if it has none."""
    pe = elem.find("pose")
    if pe is None:
        return None
    ref = pe.get("relative_to") or pe.get("frame")
    if ref and ref not in ("__model__", "world"):
        logger.warning("%s: <pose %s=%r> of %s is not supported; taken relative to its parent",
                       source, "relative_to" if pe.get("relative_to") else "frame", ref, where)
    vals = _floats(pe.text, 6, source, "pose")
    if vals is None:
        return np.eye(4)
    if pe.get("rotation_format", "euler_rpy") != "euler_rpy" or pe.get("degrees", "false") == "true":
        raise SceneError(source, f"<pose> of {where}: only radian euler_rpy poses are supported")
    return pose_matrix(vals)


# ------------------------------------------------------------------ the model tree
@dataclass
class _Geom:
    """One visual or collision: its world transform, ``<geometry>``, ``<material>`` and origin."""

    transform: np.ndarray  # (4, 4) world <- geometry frame
    geometry: ET.Element
    material: ET.Element | None
    file: Path  # the SDF file that holds it (named in errors; relative URIs start from its directory)
    label: str  # model/link/visual names, for materials and messages


@dataclass
class _Link:
    visuals: list[_Geom]
    collisions: list[_Geom]


@dataclass
class _Walk:
    """State of one traversal: the search path, what was found, what was missing."""

    source: str
    cfg: SdfConfig
    path: ModelPath
    links: list[_Link] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    files: dict[Path, ET.Element] = field(default_factory=dict)
    models: int = 0

    def read(self, path: Path) -> ET.Element:
        if path not in self.files:
            self.files[path] = read_xml(path)
        return self.files[path]


def _items(link: ET.Element, tag: str, transform: np.ndarray, file: Path, label: str) -> list[_Geom]:
    """The ``<visual>`` or ``<collision>`` (``tag``) elements of a link, placed in the world."""
    out = []
    for el in link.findall(tag):
        geom = el.find("geometry")
        if geom is None:
            continue
        name = f"{label}/{el.get('name', tag)}"
        pose = _pose(el, str(file), name)
        t = transform if pose is None else transform @ pose
        out.append(_Geom(t, geom, el.find("material"), file, name))
    return out


def _walk_model(model: ET.Element, parent: np.ndarray, file: Path, walk: _Walk, depth: int,
                pose_override: np.ndarray | None = None, label: str = "") -> None:
    """Collect every link of ``model`` (held by SDF ``file``), of its nested models and includes."""
    walk.models += 1
    label = f"{label}/{model.get('name', 'model')}" if label else model.get("name", "model")
    own = pose_override if pose_override is not None else _pose(model, str(file), f"model {label!r}")
    t = parent if own is None else parent @ own
    for link in model.findall("link"):
        name = f"{label}/{link.get('name', 'link')}"
        lp = _pose(link, str(file), f"link {name!r}")
        lt = t if lp is None else t @ lp
        walk.links.append(_Link(_items(link, "visual", lt, file, name), _items(link, "collision", lt, file, name)))
    for sub in model.findall("model"):
        _walk_model(sub, t, file, walk, depth + 1, label=label)
    for inc in model.findall("include"):
        _walk_include(inc, t, file, walk, depth + 1, label)


def _walk_include(inc: ET.Element, parent: np.ndarray, file: Path, walk: _Walk, depth: int,
                  label: str = "") -> None:
    """Resolve an ``<include>`` (held by SDF ``file``) and walk the model it names."""
    uri = (inc.findtext("uri") or "").strip()
    if not uri:
        raise SceneError(str(file), f"<include> without <uri> in {label or 'the world'}")
    if depth > _MAX_DEPTH:
        raise SceneError(walk.source, f"includes nest deeper than {_MAX_DEPTH} at {uri!r} (a cycle?)")
    found = walk.path.find(uri, file.parent)
    if found is None:
        _unresolved(uri, parent, inc, file, walk, label)
        return
    mfile = model_file(found, walk.read)
    root = walk.read(mfile)
    model = root if root.tag == "model" else root.find("model")
    if model is None:
        raise SceneError(str(mfile), f"included by {uri!r} but holds no <model>")
    pose = _pose(inc, str(file), f"include {uri!r}")
    name = inc.findtext("name")
    if name:
        model = _renamed(model, name.strip())
    _walk_model(model, parent, mfile, walk, depth, pose_override=pose, label=label)


def _renamed(model: ET.Element, name: str) -> ET.Element:
    copy = ET.Element(model.tag, dict(model.attrib, name=name))
    copy.extend(list(model))
    return copy


def _unresolved(uri: str, parent: np.ndarray, inc: ET.Element, file: Path, walk: _Walk, label: str) -> None:
    """An include (held by ``file``) that resolves nowhere: Gazebo's built-ins, a warning, or a SceneError."""
    name = uri[len("model://"):].split("/")[0] if uri.startswith("model://") else uri
    if name == "sun":
        logger.info("%s: model://sun is a light; no geometry", walk.source)
        return
    if name == "ground_plane":
        if walk.cfg.ground_plane == "plane":
            pose = _pose(inc, str(file), "ground_plane")
            t = parent if pose is None else parent @ pose
            geom = ET.fromstring("<geometry><plane><normal>0 0 1</normal><size>100 100</size></plane></geometry>")
            mat = ET.fromstring("<material><diffuse>0.8 0.8 0.8 1</diffuse></material>")
            walk.links.append(_Link([_Geom(t, geom, mat, Path(walk.source), "ground_plane")], []))
        else:
            logger.info("%s: model://ground_plane (Gazebo's) skipped (SdfConfig.ground_plane = 'skip')",
                        walk.source)
        return
    remote = "://" in uri and not uri.startswith(("model://", "file://"))
    why = ("is a remote URI (Gazebo Fuel models are not downloaded: put the model in a --models "
           "directory)" if remote else f"was not found in: {walk.path.searched()}")
    if walk.cfg.missing_models == "error":
        raise SceneError(str(file), f"include {uri!r} (in {label or 'the world'}) {why}; "
                                      "or pass --sdf.missing-models warn to skip it")
    if uri not in walk.missing:
        logger.warning("%s: include %r %s; skipped", walk.source, uri, why)
    walk.missing.append(uri)


def _collect(path: Path, walk: _Walk) -> None:
    """Walk the world (or the lone model) of an SDF file into ``walk``."""
    root = walk.read(path)
    if root.tag != "sdf":
        raise SceneError(str(path), f"root element is <{root.tag}>, not <sdf>")
    worlds = root.findall("world")
    if len(worlds) > 1:
        logger.warning("%s: %d worlds; reading the first, %r", path, len(worlds), worlds[0].get("name"))
    if worlds:
        w = worlds[0]
        for model in w.findall("model"):
            _walk_model(model, np.eye(4), path, walk, 0)
        for inc in w.findall("include"):
            _walk_include(inc, np.eye(4), path, walk, 1)
    elif root.find("model") is not None:
        for model in root.findall("model"):
            _walk_model(model, np.eye(4), path, walk, 0)
    else:
        raise SceneError(str(path), "holds neither a <world> nor a <model>")


# ------------------------------------------------------------------ geometry
class _Unreadable(Exception):
    """A mesh file that is missing or cannot be read (the link's collision geometry replaces it)."""


def _sdf_rgb(material: ET.Element | None, source: str) -> np.ndarray | None:
    """(3,) float RGB 0..1 of an SDF <material>: <diffuse>, else <ambient>, else a known script."""
    if material is None:
        return None
    for tag in ("diffuse", "ambient"):
        text = material.findtext(tag)
        if text and text.split():
            n = len(text.split())
            vals = _floats(text, n, source, f"material/{tag}") if n in (3, 4) else None
            if vals is None:
                raise SceneError(source, f"<material><{tag}> must hold 3 or 4 numbers, got {text.strip()!r}")
            return np.clip(np.asarray(vals[:3], np.float64), 0.0, 1.0)
    script = (material.findtext("script/name") or "").strip().lower()
    if script.startswith("gazebo/"):
        rgb = _SCRIPT_COLORS.get(script[len("gazebo/"):])
        return None if rgb is None else np.asarray(rgb, np.float64)
    return None


def _dae_unit(path: Path) -> float:
    """COLLADA ``<asset><unit meter>`` (1.0 when absent): Gazebo scales DAE meshes by it."""
    try:
        for _, el in ET.iterparse(str(path), events=("start",)):
            tag = el.tag.rsplit("}", 1)[-1]
            if tag == "unit" and el.get("meter"):
                return float(el.get("meter"))
            if tag in ("library_geometries", "library_visual_scenes", "geometry"):
                break
    except (ET.ParseError, ValueError) as e:
        raise _Unreadable(f"malformed COLLADA XML ({e})") from None
    return 1.0


def _resolver(path: Path, root: Path):
    """A trimesh resolver for the files a mesh names (textures), relative to its directory and
    allowed anywhere under ``root`` (its model directory tree: ``../materials/textures/x.png``)."""
    from urllib.parse import unquote

    import trimesh

    class _Tree(trimesh.resolvers.FilePathResolver):
        def get(self, name: str) -> bytes:
            name = unquote(name[len("file://"):] if name.startswith("file://") else name)
            p = (path.parent / name).resolve()
            if root not in p.parents:
                raise ValueError(f"{name} lies outside {root}")
            return p.read_bytes()

    return _Tree(str(path))


def _read_mesh(path: Path, cfg: ImportConfig, root: Path) -> list[MeshPart]:
    """Triangles of a mesh file in its own frame [m] (DAE unit applied, no axis change); the
    files it names (textures) are read from under ``root``."""
    import trimesh

    if not path.is_file():
        raise _Unreadable("file does not exist")
    suffix = path.suffix.lower()
    unit = 1.0
    if suffix == ".dae":
        if importlib.util.find_spec("collada") is None:
            raise SceneError(str(path), "reading DAE (COLLADA) meshes needs pycollada: "
                                        "pip install 'navol[gazebo]' (or pip install pycollada)")
        unit = _dae_unit(path)
    try:
        tscene = trimesh.load_scene(str(path), process=False, resolver=_resolver(path, root))
    except Exception as e:  # noqa: BLE001 - any reader failure makes the mesh unreadable
        raise _Unreadable(f"{type(e).__name__}: {e}") from None
    parts = trimesh_parts(tscene, path, "z", unit, cfg)
    if not parts:
        raise _Unreadable("holds no triangles")
    return parts


def _primitive(geom: ET.Element, kind: str, scfg: SdfConfig, source: str):
    """A trimesh of an SDF primitive in its own frame (centred, as the spec defines)."""
    import trimesh

    el = geom.find(kind)
    if kind == "box":
        size = _floats(el.findtext("size"), 3, source, "box/size") or [1.0, 1.0, 1.0]
        return trimesh.creation.box(extents=size)
    if kind == "cylinder":
        r = _floats(el.findtext("radius"), 1, source, "cylinder/radius") or [0.5]
        h = _floats(el.findtext("length"), 1, source, "cylinder/length") or [1.0]
        return trimesh.creation.cylinder(radius=r[0], height=h[0], sections=scfg.cylinder_sections)
    if kind == "sphere":
        r = _floats(el.findtext("radius"), 1, source, "sphere/radius") or [0.5]
        return trimesh.creation.icosphere(subdivisions=scfg.sphere_subdivisions, radius=r[0])
    normal = np.asarray(_floats(el.findtext("normal"), 3, source, "plane/normal") or [0, 0, 1], np.float64)
    sx, sy = _floats(el.findtext("size"), 2, source, "plane/size") or [1.0, 1.0]
    if not np.linalg.norm(normal) > 0:
        raise SceneError(source, "<plane><normal> is the zero vector")
    n = normal / np.linalg.norm(normal)
    u = np.cross([0.0, 1.0, 0.0] if abs(n[1]) < 0.9 else [0.0, 0.0, 1.0], n)  # x for a z normal
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    corners = np.array([-u * sx - v * sy, u * sx - v * sy, u * sx + v * sy, -u * sx + v * sy]) / 2
    return trimesh.Trimesh(corners, [[0, 1, 2], [0, 2, 3]], process=False)


def _placed(part: MeshPart, transform: np.ndarray, scale: np.ndarray | None = None) -> MeshPart:
    """``part`` scaled in its frame, then moved by ``transform`` (4, 4); winding kept outward."""
    m = transform[:3, :3] if scale is None else transform[:3, :3] * scale[None, :]
    v = np.asarray(part.vertices, np.float64) @ m.T + transform[:3, 3]
    faces = part.faces[:, ::-1] if np.linalg.det(m) < 0 else part.faces
    return MeshPart(v, faces, part.material, part.face_colors)


def _model_name(label: str) -> str:
    """The innermost model's name in a ``model/.../link/visual`` label."""
    names = label.split("/")
    return names[-3] if len(names) >= 3 else names[0]


def _kind(material: str, label: str) -> str:
    """Material kind from the material name, else from the label's words, most specific (last) first
    (``hospital_floor_01_walls`` is a wall)."""
    kind = guess_kind(material)
    if kind != "other":
        return kind
    for word in reversed(re.split(r"[/_\-\s.]+", label)):
        kind = guess_kind(word)
        if kind != "other":
            return kind
    return "other"


def _colored(part: MeshPart, rgb: np.ndarray | None, label: str, cfg: ImportConfig) -> MeshPart:
    """Apply an SDF colour to a part that carries none (default colour only); name it (an unnamed
    material takes its model's name) and set its kind."""
    name = part.material.name if part.material.name != "default" else _model_name(label)
    kind = _kind(name, label)
    default = np.asarray(cfg.default_color, np.uint8)
    if rgb is not None and (part.face_colors == default).all():
        c = np.clip(np.rint(rgb * 255), 0, 255).astype(np.uint8)
        mat = Material(name, tuple(int(x) for x in c), kind=kind)
        return MeshPart(part.vertices, part.faces, mat, np.tile(c, (len(part.faces), 1)))
    if part.material.kind != kind or part.material.name != name:
        part = dataclasses.replace(part, material=dataclasses.replace(part.material, name=name, kind=kind))
    return part


class _Builder:
    """Turns collected geometries into MeshParts, reading each mesh file once."""

    def __init__(self, walk: _Walk, scfg: SdfConfig, icfg: ImportConfig):
        self.walk, self.scfg, self.icfg = walk, scfg, icfg
        self.cache: dict[Path, list[MeshPart] | str] = {}
        self.fallbacks: list[str] = []
        self.skipped: dict[str, int] = {}
        self.skipped_collisions: set[str] = set()

    def mesh(self, g: _Geom) -> list[MeshPart]:
        """Parts of a <mesh> geometry in the world; _Unreadable if its file is missing/unreadable."""
        el = g.geometry.find("mesh")
        uri = (el.findtext("uri") or "").strip()
        if not uri:
            raise _Unreadable("<mesh> has no <uri>")
        path = self.walk.path.find(uri, g.file.parent)
        if path is None:
            raise _Unreadable(f"{uri}: not found in {self.walk.path.searched()}")
        if el.find("submesh") is not None:
            logger.warning("%s: <submesh> of %s is not supported; the whole mesh is used", self.walk.source, uri)
        if path not in self.cache:
            try:
                self.cache[path] = _read_mesh(path, self.icfg, self._root(path))
            except _Unreadable as e:
                self.cache[path] = f"{path}: {e}"
        got = self.cache[path]
        if isinstance(got, str):
            raise _Unreadable(got)
        scale = np.asarray(_floats(el.findtext("scale"), 3, str(g.file), "mesh/scale") or [1, 1, 1])
        rgb = _sdf_rgb(g.material, str(g.file))
        return [_colored(_placed(p, g.transform, scale), rgb, g.label, self.icfg) for p in got]

    def _root(self, path: Path) -> Path:
        """The search directory holding ``path`` (else its model directory, two levels up)."""
        full = path.resolve()
        for d in self.walk.path.dirs:
            if d.resolve() in full.parents:
                return d.resolve()
        return full.parent.parent

    def geometry(self, g: _Geom) -> list[MeshPart]:
        """Parts of any geometry (empty, with a warning, for unsupported kinds)."""
        kinds = [c.tag for c in g.geometry]
        if "mesh" in kinds:
            return self.mesh(g)
        kind = next((k for k in kinds if k in _PRIMITIVES), None)
        if kind is None:
            what = kinds[0] if kinds else "(empty)"
            self.skipped[what] = self.skipped.get(what, 0) + 1
            return []
        tm = _primitive(g.geometry, kind, self.scfg, str(g.file))
        rgb = _sdf_rgb(g.material, str(g.file))
        c = np.asarray(self.icfg.default_color if rgb is None else np.rint(rgb * 255), np.float64)
        c8 = np.clip(c, 0, 255).astype(np.uint8)
        name = (g.material.findtext("script/name") or "").strip() if g.material is not None else ""
        name = name or _model_name(g.label)
        mat = Material(name, tuple(int(x) for x in c8), kind=_kind(name, g.label))
        part = MeshPart(np.asarray(tm.vertices, np.float64), np.asarray(tm.faces), mat,
                        np.tile(c8, (len(tm.faces), 1)))
        return [_placed(part, g.transform)]

    def link(self, link: _Link) -> list[MeshPart]:
        """A link's visual parts; its collision parts where a visual fails or there is none."""
        if self.scfg.geometry == "collision" or not link.visuals:
            return [p for g in link.collisions for p in self._safe(g)]
        parts, failed = [], []
        for g in link.visuals:
            try:
                parts += self.geometry(g)
            except _Unreadable as e:
                failed.append(str(e))
        if failed:
            use = "its collision geometry is used" if link.collisions else "it has no collision geometry"
            for why in failed:
                if why not in self.fallbacks:  # each file once (a model may be included many times)
                    logger.warning("%s: visual mesh of %s unreadable (%s); %s", self.walk.source,
                                   link.visuals[0].label.rsplit("/", 1)[0], why, use)
            self.fallbacks += failed
            parts += [p for g in link.collisions for p in self._safe(g)]
        return parts

    def _safe(self, g: _Geom) -> list[MeshPart]:
        """Parts of a collision geometry; none (with a warning, once per file) if unreadable."""
        try:
            return self.geometry(g)
        except _Unreadable as e:
            if str(e) not in self.skipped_collisions:
                logger.warning("%s: collision mesh of %s unreadable (%s); skipped", self.walk.source, g.label, e)
                self.skipped_collisions.add(str(e))
            return []


def load_sdf(path: str | os.PathLike, cfg: SdfConfig | None = None,
             import_cfg: ImportConfig | None = None) -> Scene:
    """Read a Gazebo world (``.world``/``.sdf``) into a one-level z-up Scene [m] (not repaired).

    Vertices: (V, 3) float32 in the world frame of the SDF file, z up (Gazebo's
    frame, no axis conversion), times ``import_cfg.scale`` if given; one Material
    per mesh material or primitive colour. ``import_cfg.up`` is ignored (Gazebo is
    z-up). Raises :class:`SceneError` naming the file and the cause.
    """
    scfg = cfg or SdfConfig()
    icfg = import_cfg or ImportConfig()
    p = check_file(path)
    if p.suffix.lower() not in SDF_SUFFIXES:
        raise SceneError(str(p), f"not an SDF file ({', '.join(SDF_SUFFIXES)})")
    walk = _Walk(str(p), scfg, ModelPath.build(scfg.model_paths, scfg.env_paths))
    _collect(p, walk)
    builder = _Builder(walk, scfg, icfg)
    links = walk.links
    if scfg.progress and len(links) >= 20:
        from tqdm import tqdm

        links = tqdm(links, desc=f"read {p.name}", unit="link", leave=False)
    parts = [part for link in links for part in builder.link(link)]
    if walk.missing:
        logger.warning("%s: %d includes of %d models that resolve nowhere were skipped", p, len(walk.missing),
                       len(set(walk.missing)))
    for what, n in builder.skipped.items():
        logger.warning("%s: %d <%s> geometries are not supported; skipped", p, n, what)
    if icfg.scale is not None:
        parts = [dataclasses.replace(q, vertices=q.vertices * float(icfg.scale)) for q in parts]
    meta: dict[str, Any] = {"source": p.name, "format": "sdf", "up": "z", "scale": float(icfg.scale or 1.0),
                            "models": walk.models, "mesh_files": len(builder.cache),
                            "missing_models": sorted(set(walk.missing)), "collision_fallbacks": len(builder.fallbacks)}
    if not parts:
        raise SceneError(str(p), f"no geometry imported ({walk.models} models, {len(walk.missing)} missing)")
    scene = scene_from_parts(parts, str(p), meta)
    logger.info("%s: %d triangles from %d models, %d mesh files, %d visual fallbacks to collision", p,
                scene.num_triangles, walk.models, len(builder.cache), len(builder.fallbacks))
    return scene
