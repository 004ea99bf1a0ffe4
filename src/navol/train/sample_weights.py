"""Minibatch sampling weights of offline pretraining: near-obstacle states drawn more often.

Few of an expert dataset's samples see an obstacle close ahead (in the cpu-small-v2 recipe's recovery
data, 3.7 % have the median depth of the image's central half under 0.5 m), yet that is where the trained
policies fail: pressed against an obstacle. :func:`centre_depth` measures each sample from its own depth
image (what the policy sees, no scene needed); :func:`draw_probabilities` gives the samples under
``near_depth`` ``near_weight`` times the probability of the others in every minibatch draw. The labels and
the loss are unchanged; only how often each state is visited changes.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

__all__ = ["centre_depth", "draw_probabilities"]


def centre_depth(depth: Any, indices: np.ndarray, chunk: int = 4096) -> np.ndarray:
    """(len(indices),) float32 [m]: the median depth of the central half (rows and columns) of each sample's
    depth image; ``depth`` is indexable by sample (an (n, H, W) array or a memory-mapped ShardedArray),
    read ``chunk`` samples at a time. Non-finite pixels (no return) are ignored; an image with none finite
    counts as far (inf)."""
    indices = np.asarray(indices, np.int64)
    out = np.empty(len(indices), np.float32)
    for lo in range(0, len(indices), chunk):
        img = np.asarray(depth[indices[lo:lo + chunk]], np.float32)
        h, w = img.shape[1:3]
        win = img[:, h // 4:h - h // 4, w // 4:w - w // 4].reshape(len(img), -1)
        win = np.where(np.isfinite(win), win, np.nan)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # an image without a finite pixel: nan, then inf
            med = np.nanmedian(win, axis=1) if win.size else np.full(len(img), np.nan)
        out[lo:lo + chunk] = np.where(np.isnan(med), np.inf, med)
    return out


def draw_probabilities(centre: np.ndarray, near_depth: float, near_weight: float) -> np.ndarray:
    """(n,) float64 summing to 1: each sample's probability in a draw, ``near_weight`` for those whose
    ``centre`` depth [m] is under ``near_depth`` against 1 for the others."""
    w = np.where(np.asarray(centre) < near_depth, float(near_weight), 1.0)
    return w / w.sum()
