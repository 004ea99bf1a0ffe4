"""The benchmark manifest: what pins a benchmark so that it is reproducible.

``manifest.json`` in a benchmark directory records the scenes (a procedural
spec to regenerate each one, or a file path, plus its content hash), every
episode's difficulty (keypoint count, geodesic and Euclidean length), the
agent (radius, height), camera, planner version and seeds used to build it,
and the success rule. :class:`BenchmarkManifest` reads and writes it; the
hash check itself happens where scenes are loaded (:mod:`navol.bench.benchmark`).
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from navol.atomic import write_atomic
from navol.errors import InputError, NotFoundError
from navol.jsonfile import read_json

__all__ = ["MANIFEST_FORMAT_VERSION", "MANIFEST_FILE", "SceneEntry", "EpisodeInfo", "BenchmarkManifest",
           "DIFFICULTIES"]

MANIFEST_FORMAT_VERSION = 1
MANIFEST_FILE = "manifest.json"
#: Difficulty bins, from the keypoint count of the raw shortest path.
DIFFICULTIES = ("easy", "medium", "hard")


@dataclass(frozen=True)
class SceneEntry:
    """One benchmark scene.

    name: unique label (used in file names and records); content_hash:
    ``Scene.content_hash()`` of the scene the episodes were built on; spec:
    JSON-able procedural generator spec to regenerate it (or None); path:
    scene file, relative to the benchmark directory or absolute (or None);
    level: the level (index or name) the episodes live on; floor_z: that
    level's floor height [m]; episodes_hash:
    :meth:`navol.bench.episodes.EpisodeSet.content_hash` of the scene's
    episodes ("" in manifests written before episodes were hashed: such a
    benchmark loads with a warning and fails ``navol bench verify``).
    """

    name: str
    content_hash: str
    spec: dict[str, Any] | None = None
    path: str | None = None
    level: int | str = 0
    floor_z: float = 0.0
    episodes_hash: str = ""

    def __post_init__(self) -> None:
        if not self.name or "/" in self.name or self.name.startswith("."):
            raise InputError(f"SceneEntry.name: must be a plain file-name label, got {self.name!r}")
        if self.spec is None and self.path is None:
            raise InputError(f"SceneEntry {self.name!r}: needs a generator spec or a path")
        if len(self.content_hash) != 64:
            raise InputError(f"SceneEntry {self.name!r}: content_hash must be a 64-hex SHA-256")
        if self.episodes_hash and not _is_sha256(self.episodes_hash):
            raise InputError(f"SceneEntry {self.name!r}: episodes_hash must be a 64-hex SHA-256 (or empty)")


def _is_sha256(text: object) -> bool:
    return isinstance(text, str) and len(text) == 64 and all(c in "0123456789abcdef" for c in text)


@dataclass(frozen=True)
class EpisodeInfo:
    """Per-episode facts recorded at build time.

    scene: scene name; episode_id: index within the scene's episode file
    (row number); keypoints: corner count of the raw (string-pulled) shortest
    path; geodesic_length: shortest-path length L [m] on the planner's map
    (SPL's L); euclidean_length: straight start-goal distance [m];
    difficulty: one of :data:`DIFFICULTIES`.
    """

    scene: str
    episode_id: int
    keypoints: int
    geodesic_length: float
    euclidean_length: float
    difficulty: str

    def __post_init__(self) -> None:
        if self.difficulty not in DIFFICULTIES:
            raise InputError(f"EpisodeInfo {self.scene}/{self.episode_id}: difficulty must be one of "
                             f"{DIFFICULTIES}, got {self.difficulty!r}")
        if not (self.geodesic_length >= 0 and self.euclidean_length >= 0):
            raise InputError(f"EpisodeInfo {self.scene}/{self.episode_id}: lengths must be >= 0 and finite")
        if self.geodesic_length == float("inf"):
            raise InputError(f"EpisodeInfo {self.scene}/{self.episode_id}: goal unreachable (L = inf)")


@dataclass
class BenchmarkManifest:
    """Contents of ``manifest.json``.

    name, version: benchmark label and version string; scenes: list of
    :class:`SceneEntry`; episodes: list of :class:`EpisodeInfo` (all scenes);
    agent_radius, agent_height: the robot [m] the episodes were checked for;
    camera: JSON-able camera description (resolution, intrinsics, height [m],
    pitch [rad]); planner: planner version and config used for L and
    feasibility; seeds: named seeds used to build it; success_radius [m],
    stop_speed [m/s], max_episode_seconds [s]: the success rule and time limit;
    navol_version: the package version that wrote it.
    """

    name: str
    version: str
    scenes: list[SceneEntry]
    episodes: list[EpisodeInfo]
    agent_radius: float
    agent_height: float
    camera: dict[str, Any] = field(default_factory=dict)
    planner: dict[str, Any] = field(default_factory=dict)
    seeds: dict[str, Any] = field(default_factory=dict)
    success_radius: float = 1.0
    stop_speed: float = 0.5
    max_episode_seconds: float = 120.0
    navol_version: str = ""
    format_version: int = MANIFEST_FORMAT_VERSION

    def __post_init__(self) -> None:
        names = [s.name for s in self.scenes]
        if len(set(names)) != len(names):
            raise InputError(f"BenchmarkManifest {self.name!r}: duplicate scene names {names}")
        known = set(names)
        seen: set[tuple[str, int]] = set()
        for e in self.episodes:
            if e.scene not in known:
                raise InputError(f"BenchmarkManifest {self.name!r}: episode {e.episode_id} names unknown "
                                 f"scene {e.scene!r}")
            if (e.scene, e.episode_id) in seen:
                raise InputError(f"BenchmarkManifest {self.name!r}: episode {e.scene}/{e.episode_id} twice")
            seen.add((e.scene, e.episode_id))
        if not (self.agent_radius > 0 and self.agent_height > 0 and self.success_radius > 0):
            raise InputError(f"BenchmarkManifest {self.name!r}: agent radius/height and success radius "
                             "must be > 0")

    def scene(self, name: str) -> SceneEntry:
        """The entry of scene ``name`` (:class:`~navol.errors.NotFoundError`, a KeyError, naming the choices)."""
        for s in self.scenes:
            if s.name == name:
                return s
        raise NotFoundError(f"benchmark {self.name!r} has no scene {name!r}; scenes: {[s.name for s in self.scenes]}")

    def episodes_of(self, scene: str) -> list[EpisodeInfo]:
        """Episodes of ``scene`` in id order."""
        return sorted((e for e in self.episodes if e.scene == scene), key=lambda e: e.episode_id)

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict (the ``manifest.json`` contents)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<manifest>") -> "BenchmarkManifest":
        """Rebuild from :meth:`to_dict` output; errors (:class:`InputError`) name ``source``."""
        if data.get("format_version") != MANIFEST_FORMAT_VERSION:
            raise InputError(f"{source}: unsupported manifest format_version {data.get('format_version')!r} "
                             f"(this NavOL reads {MANIFEST_FORMAT_VERSION})")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise InputError(f"{source}: unknown manifest fields {unknown}")
        try:
            kw = dict(data)
            kw["scenes"] = [SceneEntry(**s) for s in data["scenes"]]
            kw["episodes"] = [EpisodeInfo(**e) for e in data["episodes"]]
            return cls(**kw)
        except (KeyError, TypeError) as e:
            raise InputError(f"{source}: malformed manifest ({type(e).__name__}: {e})") from None
        except InputError as e:
            raise InputError(f"{source}: {e}") from None

    def save(self, directory: str | os.PathLike) -> Path:
        """Write ``<directory>/manifest.json`` atomically (sorted keys); returns its path."""
        text = json.dumps(self.to_dict(), indent=1, sort_keys=True) + "\n"
        return write_atomic(Path(directory) / MANIFEST_FILE, text)

    @classmethod
    def load(cls, directory: str | os.PathLike) -> "BenchmarkManifest":
        """Read ``<directory>/manifest.json`` (or a manifest file path given directly)."""
        path = Path(directory)
        if path.is_dir():
            path = path / MANIFEST_FILE
        if not path.exists():
            raise InputError(f"{path}: no benchmark manifest here")
        data = read_json(path, InputError, "manifest")
        return cls.from_dict(data, source=str(path))
