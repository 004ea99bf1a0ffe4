"""Top-down episode map."""

from __future__ import annotations

import numpy as np

from navol.nav import WalkableMap
from navol.viz.topdown import TopdownLayers, map_rgb, topdown_image
from tests.conftest import make_room


def test_topdown_draws_layers(tmp_path):
    wmap = WalkableMap.build(make_room(6.0, boxes=[((2.5, 2.5, 0), (3.5, 3.5, 1.0))]), 0, 0.2, 1.0)
    base = map_rgb(wmap)
    assert base.shape == wmap.shape + (3,) and (base == 255).all(-1).any() and (base == 60).all(-1).any()
    layers = TopdownLayers(expert_path=np.array([[1, 1], [2, 4.5], [5, 5]]),
                           executed=np.array([[1, 1], [1.5, 2.5], [2, 4]]), start=np.array([1.0, 1.0, 0.5]),
                           goal=np.array([5.0, 5.0]), collisions=np.array([[1.5, 2.5]]), title="test")
    img = topdown_image(wmap, layers, size_px=320)
    empty = topdown_image(wmap, TopdownLayers(), size_px=320, crop=False)
    assert img.shape == (320, 320, 3) and img.dtype == np.uint8
    orange = (img[..., 0] > 200) & (img[..., 1] > 100) & (img[..., 1] < 160) & (img[..., 2] < 60)
    red = (img[..., 0] > 200) & (img[..., 1] < 40) & (img[..., 2] < 40)
    assert orange.sum() > 50 and red.sum() > 5  # executed path, collision marker
    assert np.abs(img.astype(int) - empty).sum() > 0
