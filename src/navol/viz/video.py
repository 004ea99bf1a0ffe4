"""Episode videos: mp4 (H.264 through imageio-ffmpeg) of composed RGB frames."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from navol.errors import InputError

__all__ = ["VideoWriter", "side_by_side"]


def side_by_side(*frames: np.ndarray, pad_value: int = 255) -> np.ndarray:
    """Frames (H_i, W_i, 3) uint8 placed left to right, padded to the tallest, even width/height."""
    if not frames:
        raise InputError("side_by_side: no frames")
    h = max(f.shape[0] for f in frames)
    cols = []
    for f in frames:
        f = np.asarray(f, np.uint8)
        if f.ndim != 3 or f.shape[2] != 3:
            raise InputError(f"side_by_side: frames must be (H, W, 3) uint8, got {f.shape}")
        top = (h - f.shape[0]) // 2
        cols.append(np.pad(f, ((top, h - f.shape[0] - top), (0, 0), (0, 0)), constant_values=pad_value))
    out = np.concatenate(cols, axis=1)
    return np.pad(out, ((0, out.shape[0] % 2), (0, out.shape[1] % 2), (0, 0)), constant_values=pad_value)


class VideoWriter:
    """Write (H, W, 3) uint8 frames of one size to an mp4 at ``fps`` (context manager)."""

    def __init__(self, path: str | os.PathLike, fps: float = 1 / 0.15, quality: int = 7):
        import imageio.v2 as imageio

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = imageio.get_writer(str(self.path), format="FFMPEG", mode="I", fps=float(fps),
                                          codec="libx264", quality=quality, pixelformat="yuv420p",
                                          macro_block_size=2)
        self.shape: tuple[int, ...] | None = None
        self.frames = 0

    def append(self, frame: np.ndarray) -> None:
        frame = np.asarray(frame, np.uint8)
        if self.shape is None:
            self.shape = frame.shape
        elif frame.shape != self.shape:
            raise InputError(f"VideoWriter: frame {self.frames} has shape {frame.shape}, expected {self.shape}")
        self._writer.append_data(frame)
        self.frames += 1

    def close(self) -> None:
        self._writer.close()

    def __enter__(self) -> "VideoWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
