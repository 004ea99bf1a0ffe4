"""Pinhole ``Intrinsics``, the ``CameraConfig`` mount and float32 ray generation.

Conventions (docs/sim.md): pixel (u right, v down); camera optical frame x right,
y down, z forward; the camera sits on the base at ``height`` above the floor
with ``pitch`` (negative looks down) and no roll (:func:`navol.geometry.camera_pose`).

Ray directions are generated with optical-frame z = 1 (not unit length), so a
ray parameter ``t`` *is* the z-depth of the hit: depth = distance to the image
plane, not ray length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from navol.config import check, check_range
from navol.errors import ConfigError
from navol.geometry import camera_pose

__all__ = ["Intrinsics", "CameraConfig", "ANCHOR_FX", "ANCHOR_HFOV_DEG", "INTRINSICS_PRESETS",
           "intrinsics_preset", "optical_ray_directions", "world_rays", "mount_poses"]

#: Focal length [px] of the anchors' 640x360 camera (NavDP / NavOL evaluation camera).
ANCHOR_FX = 476.6
#: Its horizontal field of view [deg] = 2 atan(320 / 476.6) ~= 67.76 deg.
ANCHOR_HFOV_DEG = math.degrees(2.0 * math.atan(320.0 / ANCHOR_FX))


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics: focal lengths ``fx, fy`` and principal point ``cx, cy`` [px],
    image ``width`` x ``height`` [px]. Pixel centres are at integer + 0.5 coordinates,
    so the ray of pixel (row v, col u) passes through image point (u + 0.5, v + 0.5)."""

    width: int  # image width [px]
    height: int  # image height [px]
    fx: float  # focal length x [px]
    fy: float  # focal length y [px]
    cx: float  # principal point x [px]
    cy: float  # principal point y [px]

    def __post_init__(self) -> None:
        check_range(self, "width", 1)
        check_range(self, "height", 1)
        check_range(self, "fx", 0.0, lo_open=True)
        check_range(self, "fy", 0.0, lo_open=True)

    @classmethod
    def from_hfov(cls, width: int, height: int, hfov_deg: float = ANCHOR_HFOV_DEG) -> "Intrinsics":
        """Square pixels, centred principal point, horizontal field of view ``hfov_deg`` [deg]."""
        if not 0.0 < hfov_deg < 180.0:
            raise ConfigError(f"Intrinsics.from_hfov: hfov_deg must be in (0, 180), got {hfov_deg}")
        f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(int(width), int(height), f, f, width / 2.0, height / 2.0)

    @property
    def hfov_deg(self) -> float:
        """Horizontal field of view [deg]."""
        return math.degrees(2.0 * math.atan(self.width / (2.0 * self.fx)))

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view [deg]."""
        return math.degrees(2.0 * math.atan(self.height / (2.0 * self.fy)))

    def matrix(self) -> np.ndarray:
        """(3, 3) float64 K matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def scaled(self, width: int, height: int) -> "Intrinsics":
        """Same field of view at another resolution (focal lengths scale with width/height)."""
        sx, sy = width / self.width, height / self.height
        return Intrinsics(int(width), int(height), self.fx * sx, self.fy * sy, self.cx * sx, self.cy * sy)


#: Named intrinsics: the anchors' camera and small CPU resolutions with the same HFOV.
INTRINSICS_PRESETS: dict[str, Intrinsics] = {
    "anchor": Intrinsics(640, 360, ANCHOR_FX, ANCHOR_FX, 320.0, 180.0),
    "cpu-64": Intrinsics.from_hfov(64, 64),
    "cpu-96": Intrinsics.from_hfov(96, 96),
    "cpu-128": Intrinsics.from_hfov(128, 128),
    "paper-224": Intrinsics.from_hfov(224, 224),
}


def intrinsics_preset(name: str) -> Intrinsics:
    """Look up :data:`INTRINSICS_PRESETS`; the error names the choices."""
    if name not in INTRINSICS_PRESETS:
        raise ConfigError(f"unknown camera (intrinsics) preset {name!r}; choose from {sorted(INTRINSICS_PRESETS)}")
    return INTRINSICS_PRESETS[name]


@dataclass(frozen=True)
class CameraConfig:
    """The ego camera: resolution, field of view and nominal mount.

    ``mount_height`` and ``pitch_deg`` are the nominal mount; NavEnv may randomise them
    per episode (``NavEnvConfig``)."""

    width: int = 96  # image width [px]
    height: int = 96  # image height [px]
    hfov_deg: float = ANCHOR_HFOV_DEG  # horizontal field of view [deg] (anchors: 67.76)
    mount_height: float = 0.3  # mount height of the optical centre above the floor [m]
    pitch_deg: float = 0.0  # mount pitch [deg], negative looks down

    def __post_init__(self) -> None:
        check_range(self, "width", 1, 4096)
        check_range(self, "height", 1, 4096)
        check_range(self, "hfov_deg", 1.0, 179.0)
        check_range(self, "mount_height", 0.0, 5.0)
        check_range(self, "pitch_deg", -90.0, 90.0)

    @property
    def intrinsics(self) -> Intrinsics:
        """Pinhole intrinsics of this camera."""
        return Intrinsics.from_hfov(self.width, self.height, self.hfov_deg)

    @classmethod
    def preset(cls, name: str) -> "CameraConfig":
        """``anchor`` (640x360), ``cpu-64``, ``cpu-96``, ``cpu-128``, ``paper-224``."""
        intr = intrinsics_preset(name)
        return replace(cls(), width=intr.width, height=intr.height, hfov_deg=intr.hfov_deg)


def optical_ray_directions(intr: Intrinsics) -> np.ndarray:
    """(H, W, 3) float32 ray directions in the optical frame with z = 1.

    Pixel (v, u) -> ((u + 0.5 - cx) / fx, (v + 0.5 - cy) / fy, 1). With these
    (non-unit) directions a ray parameter equals z-depth [m].
    """
    u = (np.arange(intr.width, dtype=np.float64) + 0.5 - intr.cx) / intr.fx
    v = (np.arange(intr.height, dtype=np.float64) + 0.5 - intr.cy) / intr.fy
    d = np.empty((intr.height, intr.width, 3), np.float32)
    d[..., 0] = u[None, :]
    d[..., 1] = v[:, None]
    d[..., 2] = 1.0
    return d


def world_rays(cam_poses: np.ndarray, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Origins and directions of every pixel ray of N cameras.

    cam_poses: (N, 4, 4) camera(optical)-to-world transforms. Returns
    origins (N, 3) float32 [m] and directions (N, H*W, 3) float32 world frame,
    scaled so the ray parameter is the z-depth [m]. Row-major pixel order.
    """
    cam_poses = np.asarray(cam_poses)
    check(cam_poses.ndim == 3 and cam_poses.shape[1:] == (4, 4), "world_rays", "cam_poses",
          f"must be (N, 4, 4), got {cam_poses.shape}")
    d_opt = optical_ray_directions(intr).reshape(-1, 3)
    rot_t = np.ascontiguousarray(cam_poses[:, :3, :3].transpose(0, 2, 1), dtype=np.float32)
    dirs = np.matmul(d_opt[None], rot_t)  # (N, HW, 3): d_world = R @ d_opt
    return cam_poses[:, :3, 3].astype(np.float32), dirs


def mount_poses(base_poses: np.ndarray, floor_z: np.ndarray | float, height: np.ndarray | float,
                pitch: np.ndarray | float) -> np.ndarray:
    """(N, 4, 4) float64 optical-to-world camera transforms for bases (N, 3) (x, y, yaw)
    at floor height ``floor_z`` [m], mount ``height`` [m] and ``pitch`` [rad] (scalars or (N,))."""
    return camera_pose(base_poses, floor_z, height, pitch)
