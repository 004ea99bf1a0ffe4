"""Per-episode domain randomisation of NavEnv: ``RandomizationConfig`` and ``sample_params``.

Each factor can be switched off, in which case the nominal value is used:
start-goal pair (off: episodes come from a fixed list), initial yaw offset,
camera height U(0.25, 1.25) m, camera pitch U(-30, 0) deg, agent radius and
height (the walkable map follows them), lighting, appearance palette (a
per-material RGB gain). All draws come from the generator passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navol.config import check
from navol.sim.shading import Lighting, LightingConfig

__all__ = ["RandomizationConfig", "EpisodeParams", "sample_params"]


def _check_pair(obj, field: str, lo: float, hi: float) -> None:
    a, b = getattr(obj, field)
    check(lo <= a <= b <= hi, type(obj).__name__, field,
          f"must be a (low, high) pair with {lo} <= low <= high <= {hi}, got {(a, b)!r}")


@dataclass(frozen=True)
class RandomizationConfig:
    """Switches and ranges of the per-episode randomisation (uniform draws)."""

    start_goal: bool = True  # sample start-goal pairs (off: episodes come from the env's fixed list)
    yaw_offset: bool = True  # initial yaw = path heading + U(-yaw_offset_deg, +yaw_offset_deg) (off: path heading)
    yaw_offset_deg: float = 45.0  # largest initial yaw offset [deg]
    camera_height: bool = True  # randomise the camera mount height (off: the camera config's)
    camera_height_range: tuple[float, float] = (0.25, 1.25)  # mount height range [m] above the floor
    camera_pitch: bool = True  # randomise the camera pitch (off: the camera config's)
    camera_pitch_range_deg: tuple[float, float] = (-30.0, 0.0)  # pitch range [deg], negative looks down
    agent_size: bool = True  # randomise agent radius and height; the walkable map follows
    agent_radius_range: tuple[float, float] = (0.15, 0.3)  # agent radius range [m]
    agent_height_range: tuple[float, float] = (0.4, 1.4)  # agent height range [m] (raised to
                                                          # the camera height + 0.05 m)
    agent_radius: float = 0.25  # nominal agent radius [m] (used when agent_size is off)
    agent_height: float = 0.8  # nominal agent height [m] (used when agent_size is off)
    lighting: bool = True  # randomise the light (direction, intensity, ambient)
    light: LightingConfig = LightingConfig()
    palette: bool = True  # randomise the appearance palette (per-material RGB gain)
    palette_strength: float = 0.3  # gain drawn from U(1 - s, 1 + s) per material and channel

    def __post_init__(self) -> None:
        check(0.0 <= self.yaw_offset_deg <= 180.0, "RandomizationConfig", "yaw_offset_deg",
              f"must be in [0, 180], got {self.yaw_offset_deg}")
        _check_pair(self, "camera_height_range", 0.0, 5.0)
        _check_pair(self, "camera_pitch_range_deg", -90.0, 90.0)
        _check_pair(self, "agent_radius_range", 0.0, 2.0)
        _check_pair(self, "agent_height_range", 0.05, 5.0)
        check(0.0 < self.agent_radius <= 2.0, "RandomizationConfig", "agent_radius",
              f"must be in (0, 2], got {self.agent_radius}")
        check(0.05 <= self.agent_height <= 5.0, "RandomizationConfig", "agent_height",
              f"must be in [0.05, 5], got {self.agent_height}")
        check(0.0 <= self.palette_strength < 1.0, "RandomizationConfig", "palette_strength",
              f"must be in [0, 1), got {self.palette_strength}")

    @property
    def yaw_offset_rad(self) -> float:
        """Largest initial yaw offset [rad] (0 when the switch is off)."""
        return math.radians(self.yaw_offset_deg) if self.yaw_offset else 0.0


@dataclass
class EpisodeParams:
    """Randomised parameters of M new episodes.

    camera_height: (M,) [m]; camera_pitch: (M,) [rad]; agent_radius, agent_height: (M,) [m];
    lighting: :class:`Lighting` of M cameras; tint: (M, num_materials, 3) float32 gains.
    """

    camera_height: np.ndarray
    camera_pitch: np.ndarray
    agent_radius: np.ndarray
    agent_height: np.ndarray
    lighting: Lighting
    tint: np.ndarray


def sample_params(cfg: RandomizationConfig, rng: np.random.Generator, m: int, num_materials: int,
                  nominal_height: float, nominal_pitch_deg: float) -> EpisodeParams:
    """Draw the parameters of ``m`` episodes (fixed nominal values where switched off).

    nominal_height [m] / nominal_pitch_deg [deg]: the camera config's mount.
    """
    h = rng.uniform(*cfg.camera_height_range, m) if cfg.camera_height else np.full(m, nominal_height)
    p = rng.uniform(*cfg.camera_pitch_range_deg, m) if cfg.camera_pitch else np.full(m, nominal_pitch_deg)
    if cfg.agent_size:
        # radius quantised to 1 cm so walkable maps can be shared between episodes
        r = np.round(rng.uniform(*cfg.agent_radius_range, m), 2)
        ah = np.maximum(rng.uniform(*cfg.agent_height_range, m), h + 0.05)
    else:
        r = np.full(m, cfg.agent_radius)
        ah = np.maximum(np.full(m, cfg.agent_height), h + 0.05)
    light = Lighting.sample(rng, m, cfg.light) if cfg.lighting else Lighting.default(m)
    if cfg.palette:
        s = cfg.palette_strength
        tint = rng.uniform(1.0 - s, 1.0 + s, (m, num_materials, 3)).astype(np.float32)
    else:
        tint = np.ones((m, num_materials, 3), np.float32)
    return EpisodeParams(h, np.radians(p), r, ah, light, tint)
