"""Observation checking and preprocessing: env obs dict -> network tensors.

Networks never see the raw observation dict. :class:`ObsPreprocessor` checks
every field (shape, dtype, units) and raises :class:`~navol.errors.InputError`
naming the field, then letterboxes images to a square ``image_size`` (scale
the longer side to ``image_size``, pad the shorter one symmetrically with 0,
as NavDP), normalises RGB with mean/std buffers stored in the model, and sets
depth outside ``[depth_min, depth_max]`` to 0 (invalid) before scaling it.
"""

from __future__ import annotations

import math

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from navol.config import check, check_range
from navol.errors import InputError

__all__ = ["PreprocessConfig", "ObsPreprocessor", "as_tensor", "letterbox"]

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


@dataclass(frozen=True)
class PreprocessConfig:
    """How observations become network inputs."""

    image_size: int = 64  # square network input side after letterboxing [px] (NavDP: 224)
    rgb_mean: tuple[float, float, float] = IMAGENET_MEAN  # RGB mean after /255 (ImageNet)
    rgb_std: tuple[float, float, float] = IMAGENET_STD  # RGB std after /255 (ImageNet)
    depth_min: float = 0.1  # depth below this is set to 0 (invalid) [m] (NavDP: 0.1)
    depth_max: float = 5.0  # depth above this is set to 0 (invalid) [m] (NavDP: 5.0)
    depth_scale: float = 0.2  # network depth = metres × depth_scale (NavDP: 1.0, metres)
    depth_input_limit: float = 100.0  # larger depth values are rejected as wrong units (e.g. mm) [m]

    def __post_init__(self) -> None:
        check_range(self, "image_size", 8, 2048)
        check_range(self, "depth_min", 0.0)
        check_range(self, "depth_max", self.depth_min, lo_open=True)
        check_range(self, "depth_scale", 0.0, lo_open=True)
        check_range(self, "depth_input_limit", self.depth_max)
        check(all(s > 0 for s in self.rgb_std), "PreprocessConfig", "rgb_std", "must be > 0")


def as_tensor(x: Any, field: str) -> torch.Tensor:
    """numpy array or tensor -> tensor (no copy when possible); InputError names the field."""
    if isinstance(x, torch.Tensor):
        return x
    if isinstance(x, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(x))
    raise InputError(f"{field}: expected a numpy array or torch tensor, got {type(x).__name__}")


def letterbox(img: torch.Tensor, size: int, mode: str = "bilinear") -> torch.Tensor:
    """(N, C, H, W) float -> (N, C, size, size): longer side scaled to ``size``, zero padding."""
    _, _, h, w = img.shape
    scale = size / max(h, w)
    nh, nw = max(1, round(h * scale)), max(1, round(w * scale))
    if (nh, nw) != (h, w):
        kw = {"align_corners": False} if mode == "bilinear" else {}
        img = F.interpolate(img, size=(nh, nw), mode=mode, **kw)
    top, left = (size - nh) // 2, (size - nw) // 2
    return F.pad(img, (left, size - nw - left, top, size - nh - top))


def _check(t: torch.Tensor, field: str, ndim: int, last: int | None, dtype: torch.dtype, n: int | None) -> None:
    shape = "(N, H, W, 3)" if last == 3 else ("(N, 2)" if last == 2 else "(N, H, W)")
    if t.ndim != ndim or (last is not None and t.shape[-1] != last):
        raise InputError(f"{field}: expected shape {shape}, got {tuple(t.shape)}")
    if t.dtype != dtype:
        raise InputError(f"{field}: expected dtype {str(dtype).replace('torch.', '')}, got "
                         f"{str(t.dtype).replace('torch.', '')}")
    if n is not None and t.shape[0] != n:
        raise InputError(f"{field}: batch size {t.shape[0]} does not match rgb's {n}")


class ObsPreprocessor(nn.Module):
    """Checks an observation dict and returns network-ready tensors.

    The RGB mean/std are buffers, so they travel with the model's weights.
    """

    def __init__(self, cfg: PreprocessConfig):
        super().__init__()
        self.cfg = cfg
        self.register_buffer("rgb_mean", torch.tensor(cfg.rgb_mean, dtype=torch.float32).view(1, 3, 1, 1))
        self.register_buffer("rgb_std", torch.tensor(cfg.rgb_std, dtype=torch.float32).view(1, 3, 1, 1))

    def rgb(self, obs: Mapping[str, Any], field: str = "rgb", normalise: bool = True) -> torch.Tensor:
        """obs[field]: (N, H, W, 3) uint8 -> (N, 3, S, S) float32 (/255, then mean/std if normalise)."""
        t = as_tensor(obs[field], field) if field in obs else None
        if t is None:
            raise InputError(f"{field}: missing from the observation (keys: {sorted(obs)})")
        _check(t, field, 4, 3, torch.uint8, None)
        x = t.to(self.rgb_mean.device).permute(0, 3, 1, 2).float().div_(255.0)
        x = letterbox(x, self.cfg.image_size)
        return (x - self.rgb_mean) / self.rgb_std if normalise else x

    def depth(self, obs: Mapping[str, Any], n: int) -> torch.Tensor:
        """obs["depth"]: (N, H, W) float32 z-depth [m], 0 = invalid -> (N, 1, S, S) float32 scaled.

        Raises InputError for NaN, negative values or values above
        ``depth_input_limit`` (wrong units). +inf (a miss) counts as invalid.
        """
        if "depth" not in obs:
            raise InputError(f"depth: missing from the observation (keys: {sorted(obs)})")
        t = as_tensor(obs["depth"], "depth")
        _check(t, "depth", 3, None, torch.float32, n)
        t = t.to(self.rgb_mean.device)
        if torch.isnan(t).any():
            raise InputError("depth: contains NaN (use 0 for invalid pixels)")
        # min/max over the finite values without gathering them (a boolean index costs more than the checks)
        finite = torch.isfinite(t)
        lo = float(torch.where(finite, t, math.inf).min()) if t.numel() else math.inf
        valid = torch.where(finite, t, 0.0)
        hi = float(valid.max()) if t.numel() else 0.0
        if lo < 0:
            raise InputError(f"depth: negative values (min {lo:.3g}); expected z-depth in metres")
        if hi > self.cfg.depth_input_limit:
            raise InputError(f"depth: values up to {hi:.4g} exceed "
                             f"{self.cfg.depth_input_limit} m; expected metres (millimetres given?)")
        c = self.cfg
        d = letterbox(valid[:, None], c.image_size)
        d = torch.where((d < c.depth_min) | (d > c.depth_max), torch.zeros_like(d), d)
        return d * c.depth_scale

    def point_goal(self, obs: Mapping[str, Any], n: int) -> torch.Tensor:
        """obs["goal"]: (N, 2) float32 (x, y) [m] in the base frame -> (N, 2) float32."""
        if "goal" not in obs:
            raise InputError(f"goal: missing from the observation (keys: {sorted(obs)})")
        t = as_tensor(obs["goal"], "goal")
        _check(t, "goal", 2, 2, torch.float32, n)
        if not torch.isfinite(t).all():
            raise InputError("goal: contains NaN or inf")
        return t.to(self.rgb_mean.device)

    def pixel_goal(self, obs: Mapping[str, Any], n: int, height: int, width: int,
                   half: int = 10) -> torch.Tensor:
        """obs["pixel_goal"]: (N, 2) float (u, v) [px] of the rgb image -> (N, 1, S, S) mask in {0, 1}.

        NavDP's marker: a (2·half)² square around the pixel; a goal outside the
        image marks a ``half``-pixel band along the nearest border.
        """
        if "pixel_goal" not in obs:
            raise InputError(f"pixel_goal: missing from the observation (keys: {sorted(obs)})")
        t = as_tensor(obs["pixel_goal"], "pixel_goal")
        if t.ndim != 2 or t.shape[1] != 2 or t.shape[0] != n:
            raise InputError(f"pixel_goal: expected shape ({n}, 2), got {tuple(t.shape)}")
        if not t.dtype.is_floating_point and t.dtype not in (torch.int32, torch.int64):
            raise InputError(f"pixel_goal: expected a float or int dtype, got {t.dtype}")
        uv = t.double().cpu().numpy()
        mask = np.zeros((n, 1, height, width), np.float32)
        for i, (u, v) in enumerate(uv):
            u, v = int(round(u)), int(round(v))
            if u - half <= 0:
                mask[i, 0, :, :half] = 1
            elif v - half <= 0:
                mask[i, 0, :half, :] = 1
            elif u + half >= width:
                mask[i, 0, :, width - half:] = 1
            elif v + half >= height:
                mask[i, 0, height - half:, :] = 1
            else:
                mask[i, 0, v - half:v + half, u - half:u + half] = 1
        m = torch.from_numpy(mask).to(self.rgb_mean.device)
        return letterbox(m, self.cfg.image_size, mode="nearest")
