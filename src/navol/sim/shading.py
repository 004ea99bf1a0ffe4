"""``Shader``: colour of ray hits from face colours, material patterns and a Lambert light.

Shared by every renderer backend so all produce the same images. Per hit:
``albedo = mix(face colour, pattern colour, m) * tint`` where ``m`` in [0, 1] is the
material pattern (:data:`navol.scenes.scene.PATTERNS`) evaluated at the hit point
on the face's dominant plane; ``rgb = albedo * (ambient + intensity * max(0, n.l))``
with the normal flipped towards the camera (two-sided Lambert).

``Lighting`` holds one directional light per camera; ``LightingConfig`` gives the
ranges it is randomised over (the paper's lighting randomisation).
"""

from __future__ import annotations

import copy

from dataclasses import dataclass

import numpy as np

from navol.config import check, check_range
from navol.scenes.scene import PATTERNS

__all__ = ["Lighting", "LightingConfig", "Shader", "pattern_mix"]


@dataclass(frozen=True)
class LightingConfig:
    """Ranges of the per-episode light randomisation (uniform draws)."""

    elevation_deg: tuple[float, float] = (25.0, 85.0)  # light elevation above the horizon [deg] (azimuth is uniform)
    intensity: tuple[float, float] = (0.55, 1.0)  # directional light intensity range
    ambient: tuple[float, float] = (0.2, 0.5)  # ambient term range

    def __post_init__(self) -> None:
        for f in ("elevation_deg", "intensity", "ambient"):
            lo, hi = getattr(self, f)
            check(lo <= hi, "LightingConfig", f, f"low {lo} must be <= high {hi}")
        check(-90.0 <= self.elevation_deg[0] and self.elevation_deg[1] <= 90.0, "LightingConfig",
              "elevation_deg", "must lie in [-90, 90]")
        check(self.intensity[0] >= 0 and self.ambient[0] >= 0, "LightingConfig", "intensity",
              "intensity and ambient must be >= 0")


@dataclass
class Lighting:
    """One directional light per camera.

    direction: (N, 3) float32 unit vector pointing **towards** the light, world frame;
    intensity: (N,) float32; ambient: (N,) float32.
    """

    direction: np.ndarray
    intensity: np.ndarray
    ambient: np.ndarray

    def __post_init__(self) -> None:
        d = np.asarray(self.direction, np.float32).reshape(-1, 3)
        self.direction = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        self.intensity = np.asarray(self.intensity, np.float32).reshape(-1)
        self.ambient = np.asarray(self.ambient, np.float32).reshape(-1)
        if not (len(self.intensity) == len(self.ambient) == len(self.direction)):
            raise ValueError("Lighting: direction, intensity and ambient must have the same length N")

    @property
    def num(self) -> int:
        """Number of cameras N."""
        return int(self.direction.shape[0])

    @classmethod
    def default(cls, n: int) -> "Lighting":
        """A fixed light from above-front-left: direction (0.3, 0.4, 0.866), intensity 0.75, ambient 0.35."""
        return cls(np.tile(np.float32([0.3, 0.4, 0.866]), (n, 1)), np.full(n, 0.75), np.full(n, 0.35))

    @classmethod
    def sample(cls, rng: np.random.Generator, n: int, cfg: LightingConfig | None = None) -> "Lighting":
        """N lights drawn from ``cfg``'s ranges with ``rng``."""
        cfg = cfg or LightingConfig()
        az = rng.uniform(-np.pi, np.pi, n)
        el = np.radians(rng.uniform(*cfg.elevation_deg, n))
        d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], 1)
        return cls(d, rng.uniform(*cfg.intensity, n), rng.uniform(*cfg.ambient, n))

    def take(self, idx: np.ndarray) -> "Lighting":
        """The lights of cameras ``idx``, bit for bit (not normalised again: a second
        normalisation may move a direction by an ulp, and a camera rendered in a subset must
        see what it sees in the whole batch)."""
        out = copy.copy(self)
        out.direction, out.intensity, out.ambient = self.direction[idx], self.intensity[idx], self.ambient[idx]
        return out


def _hash01(ix: np.ndarray, iy: np.ndarray, iz: np.ndarray) -> np.ndarray:
    """Deterministic hash of lattice cells (float32 integer coordinates) -> float32 in [0, 1)."""
    h = np.sin(ix * np.float32(12.9898) + iy * np.float32(78.233) + iz * np.float32(37.719))
    h *= np.float32(43758.5453)
    return h - np.floor(h)


def _parity(x: np.ndarray) -> np.ndarray:
    """x - 2 floor(x / 2) for float32 integers x: 0 or 1."""
    return x - np.float32(2.0) * np.floor(x * np.float32(0.5))


def pattern_mix(pattern: str, u: np.ndarray, v: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Pattern weight m in [0, 1] (0 = base colour, 1 = pattern colour), float32.

    u, v: (R,) float32 in-plane coordinates divided by the material's ``pattern_scale``
    (one period = 1); w: (R,) float32 third lattice coordinate of the noise (the shader
    passes the plane axis / 4, so each axis-aligned plane family gets its own noise).
    """
    if pattern == "solid":
        return np.zeros_like(u)
    if pattern == "stripes":
        return _parity(np.floor(u))
    if pattern == "checker":
        return _parity(np.floor(u) + np.floor(v))
    if pattern == "grid":
        line = np.float32(0.06)
        return ((u - np.floor(u) < line) | (v - np.floor(v) < line)).astype(np.float32)
    if pattern == "noise":
        q = np.float32(4.0)
        return _hash01(np.floor(u * q), np.floor(v * q), np.floor(w * q)) * np.float32(0.8)
    if pattern == "wood":
        ring = np.sin(np.float32(2 * np.pi) * (u + np.float32(0.15) * np.sin(np.float32(2.1) * v)))
        ring += np.float32(1.0)
        ring *= np.float32(0.5)
        return ring * ring
    raise ValueError(f"unknown pattern {pattern!r}; patterns are {PATTERNS}")


class Shader:
    """Shades ray hits of a scene (see module doc).

    Per-face tables are built once and packed so each ray needs two row gathers; row
    ``F`` (one past the last face) stands for misses, so no compaction is needed.
    """

    def __init__(self, scene, background=(0, 0, 0)):
        self.num_materials = len(scene.materials)
        self.num_faces = nf = scene.num_triangles
        n = scene.face_normals().astype(np.float64)
        v0 = scene.vertices[scene.faces[:, 0]].astype(np.float64)
        mats = scene.materials
        mat_pattern = np.array([PATTERNS.index(m.pattern) for m in mats], np.int8)
        mat_pcolor = np.array([m.pattern_color for m in mats], np.float32)
        mat_inv_scale = np.array([1.0 / m.pattern_scale for m in mats], np.float32)
        fm = scene.face_material
        base = scene.face_colors.astype(np.float32)
        # geometry row: normal (3), plane offset n.v0
        self.face_geom = np.zeros((nf + 1, 4), np.float32)
        self.face_geom[:nf, :3] = n
        self.face_geom[:nf, 3] = np.einsum("ij,ij->i", n, v0)
        # appearance row: base rgb (3), pattern rgb - base rgb (3), 1/scale, dominant axis
        self.face_look = np.zeros((nf + 1, 8), np.float32)
        self.face_look[:nf, :3] = base
        self.face_look[:nf, 3:6] = mat_pcolor[fm] - base
        self.face_look[:nf, 6] = mat_inv_scale[fm]
        self.face_look[:nf, 7] = np.argmax(np.abs(n), axis=1)
        self.face_material = np.concatenate([fm, [0]]).astype(np.int32)
        self.face_pattern = np.concatenate([mat_pattern[fm], [0]]).astype(np.int8)  # misses: solid
        self.patterns_present = [int(p) for p in np.unique(mat_pattern) if PATTERNS[p] != "solid"]
        self.background = np.asarray(background, np.uint8)

    def _pattern_weight(self, fi: np.ndarray, look: np.ndarray, origins: np.ndarray,
                        dirs: np.ndarray, t: np.ndarray) -> np.ndarray | None:
        """(M,) float32 pattern weight per ray (None if the scene has no patterns).

        A pattern covering more than a third of the rays is evaluated on the whole chunk
        (cheaper than gathering); rarer ones only on their own rays."""
        if not self.patterns_present:
            return None
        n, r = t.shape
        tt = np.where(t < np.float32(np.inf), t, np.float32(0.0))
        inv = look[:, 6].reshape(n, r)
        xyz = [((origins[:, k:k + 1] + dirs[..., k] * tt) * inv).reshape(-1) for k in range(3)]
        ax = look[:, 7]
        ax0, ax2 = ax == 0, ax == 2
        u = np.where(ax0, xyz[1], xyz[0])
        v = np.where(ax2, xyz[1], xyz[2])
        pat = self.face_pattern.take(fi)
        m = np.zeros(fi.shape[0], np.float32)
        total = fi.shape[0]
        for pid in self.patterns_present:
            name = PATTERNS[pid]
            sel = np.flatnonzero(pat == pid)
            if sel.size == 0:
                continue
            # third lattice coordinate: the plane's axis, not the out-of-plane hit coordinate
            # (that one sits on the plane, often exactly on a lattice boundary, where the
            # last bit of t would pick the cell)
            if sel.size * 3 > total:        # a common pattern: evaluate everywhere, keep its rays
                w = ax * np.float32(0.25) if name == "noise" else u
                full = pattern_mix(name, u, v, w)
                m[sel] = full.take(sel)
            else:                           # a rare one: gather its rays first
                us, vs = u.take(sel), v.take(sel)
                ws = ax.take(sel) * np.float32(0.25) if name == "noise" else us
                m[sel] = pattern_mix(name, us, vs, ws)
        return m

    def shade(self, origins: np.ndarray, dirs: np.ndarray, t: np.ndarray, face: np.ndarray,
              lighting: Lighting, tint: np.ndarray | None = None) -> np.ndarray:
        """RGB of N cameras' rays.

        origins (N, 3), dirs (N, R, 3) float32 world; t (N, R) float32 ray parameter
        (``inf`` = miss); face (N, R) int32 (-1 = miss); lighting for the N cameras;
        tint optional (N, M, 3) per-material gain. Returns (N, R, 3) uint8.
        """
        n, r = face.shape
        miss = face < 0
        fi = np.where(miss, np.int32(self.num_faces), face).reshape(-1)
        geom = self.face_geom.take(fi, axis=0).reshape(n, r, 4)
        # One batched matmul gives n.l and n.o - n.v0 per ray; the camera is in front of
        # the face when the latter is > 0, and the normal is flipped towards it (two-sided).
        lo = np.zeros((n, 4, 2), np.float32)
        lo[:, :3, 0] = lighting.direction
        lo[:, :3, 1] = origins
        lo[:, 3, 1] = -1.0
        nl = np.matmul(geom, lo)
        ndl = nl[..., 0]
        lam = np.maximum(np.where(nl[..., 1] > 0, ndl, -ndl), np.float32(0.0))
        lam *= lighting.intensity[:, None]
        lam += lighting.ambient[:, None]
        look = self.face_look.take(fi, axis=0)
        m = self._pattern_weight(fi, look, origins, dirs, t)
        if m is not None:
            col = np.multiply(look[:, 3:6], m[:, None])
            col += look[:, 0:3]
        else:
            col = look[:, 0:3].copy()
        if tint is not None:
            cam = np.repeat(np.arange(n, dtype=np.int64) * self.num_materials, r)
            col *= tint.reshape(-1, 3).take(cam + self.face_material.take(fi), axis=0)
        col *= lam.reshape(-1, 1)
        np.clip(col, 0.0, 255.0, out=col)
        out = col.astype(np.uint8).reshape(n, r, 3)
        if miss.any():
            out[miss] = self.background
        return out
