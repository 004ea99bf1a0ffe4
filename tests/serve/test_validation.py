"""Bad requests of every kind get a 4xx naming the field, and the next good request succeeds."""

from __future__ import annotations

import base64
import copy
import io
import json

import httpx
import numpy as np
import pytest
from PIL import Image

from navol.serve.client import NativeClient
from navol.serve.codec import encode_depth_png, encode_jpeg_stack
from navol.serve.server import ServerThread, create_app
from navol.serve.service import PolicyService, ServiceConfig

from .conftest import B, H, INTR, W, frames


def _files(rgb_frames, depth_frames, **override):
    files = {"image": ("image.jpg", encode_jpeg_stack(rgb_frames), "image/jpeg"),
             "depth": ("depth.png", encode_depth_png(depth_frames), "image/png")}
    files.update(override)
    return {k: v for k, v in files.items() if v is not None}


def _goal(b=B, **override):
    g = {"goal_x": [1.0] * b, "goal_y": [0.0] * b}
    g.update(override)
    return {"goal_data": json.dumps(g)}


def _png8(arr) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(arr.astype(np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


def _good_navdp(url: str) -> None:
    rgb, depth = frames()
    r = httpx.post(f"{url}/pointgoal_step", files=_files(rgb, depth), data=_goal(), timeout=60)
    assert r.status_code == 200, r.text
    assert np.asarray(r.json()["trajectory"]).shape == (B, 24, 3)


rgb0, depth0 = frames()
NAVDP_BAD = [
    ("missing image", _files(rgb0, depth0, image=None), _goal(), "image"),
    ("missing depth", _files(rgb0, depth0, depth=None), _goal(), "depth"),
    ("missing goal_data", _files(rgb0, depth0), {}, "goal_data"),
    ("goal_data not JSON", _files(rgb0, depth0), {"goal_data": "{goal_x: 1"}, "goal_data"),
    ("goal_x wrong length", _files(rgb0, depth0), _goal(goal_x=[1.0]), "goal_data.goal_x"),
    ("goal_y not numbers", _files(rgb0, depth0), _goal(goal_y=["a", "b"]), "goal_data.goal_y"),
    ("corrupt JPEG", _files(rgb0, depth0, image=("image.jpg", b"\xff\xd8\xff garbage", "image/jpeg")), _goal(),
     "image"),
    ("corrupt PNG", _files(rgb0, depth0, depth=("depth.png", b"\x89PNG\r\n\x1a\n broken", "image/png")), _goal(),
     "depth"),
    ("8-bit depth PNG", _files(rgb0, depth0, depth=("depth.png", _png8(depth0.reshape(-1, W) * 50), "image/png")),
     _goal(), "depth"),
    ("depth in metres, not x 10000", _files(rgb0, depth0 / 10000.0), _goal(), "depth"),
    ("depth in millimetres x 10000", _files(rgb0, depth0 * 1000.0), _goal(), "depth"),
    ("depth size differs from image", _files(rgb0, depth0[:, :, :-4]), _goal(), "depth"),
    ("stack height not a multiple of B", _files(rgb0[:1, :-1], depth0[:1, :-1]),
     _goal(), "image"),
]


@pytest.mark.parametrize("name,files,data,field", NAVDP_BAD, ids=[c[0] for c in NAVDP_BAD])
def test_navdp_bad_request_is_4xx_and_server_recovers(server, name, files, data, field):
    httpx.post(f"{server.url}/navigator_reset", json={"intrinsic": INTR.matrix().tolist(), "stop_threshold": -3.0,
                                                      "batch_size": B})
    r = httpx.post(f"{server.url}/pointgoal_step", files=files, data=data, timeout=60)
    assert 400 <= r.status_code < 500, r.text[:300]
    assert r.json()["field"] == field, r.json()
    _good_navdp(server.url)


def test_navdp_reset_errors(server):
    for body in ({"intrinsic": [[1, 0], [0, 1]], "batch_size": 1}, {"intrinsic": INTR.matrix().tolist(),
                                                                    "batch_size": 0}, {"batch_size": 2}):
        r = httpx.post(f"{server.url}/navigator_reset", json=body)
        assert 400 <= r.status_code < 500, r.text[:300]
    r = httpx.post(f"{server.url}/navigator_reset", content=b"not json", headers={"content-type": "application/json"})
    assert r.status_code == 422 and r.json()["field"] == "body"
    httpx.post(f"{server.url}/navigator_reset", json={"intrinsic": INTR.matrix().tolist(), "batch_size": B})
    r = httpx.post(f"{server.url}/navigator_reset_env", json={"env_id": B})
    assert r.status_code == 409 and r.json()["field"] == "env_id"
    _good_navdp(server.url)


def test_step_before_reset_is_409(checkpoint_dir, service):
    fresh = PolicyService(service.policy, ServiceConfig(num_samples=2, torch_threads=0))
    with ServerThread(create_app(fresh)) as st:
        rgb, depth = frames()
        r = httpx.post(f"{st.url}/pointgoal_step", files=_files(rgb, depth), data=_goal(), timeout=60)
        assert r.status_code == 409 and "navigator_reset" in r.json()["error"]


def _native_body(b=B):
    rgb, depth = frames(b)
    return NativeClient.request(rgb, depth, INTR, "point", np.ones((b, 2)), num_samples=2, steps=2, session="val")


def _b64(arr) -> str:
    return base64.b64encode(np.ascontiguousarray(arr).tobytes()).decode()


def _set(body, path, value):
    body = copy.deepcopy(body)
    *head, last = path.split(".")
    node = body
    for k in head:
        node = node[k]
    if value is _DELETE:
        del node[last]
    else:
        node[last] = value
    return body


_DELETE = object()
_, depth_b = frames()
NATIVE_BAD = [
    ("missing depth", "depth", _DELETE, "depth"),
    ("missing goal", "goal", _DELETE, "goal"),
    ("depth dtype uint8", "depth.dtype", "uint8", "depth.dtype"),
    ("depth dtype unknown", "depth.dtype", "float16", "depth.dtype"),
    ("depth shape differs from rgb", "depth.shape", [B, H, W - 1], "depth.data"),
    ("depth bytes do not match shape", "depth.data", _b64(depth_b[:, :-1]), "depth.data"),
    ("depth not base64", "depth.data", "***", "depth.data"),
    ("depth in millimetres", "depth.data", _b64(depth_b * 1000.0), "depth"),
    ("depth NaN", "depth.data", _b64(np.full_like(depth_b, np.nan)), "depth"),
    ("depth negative", "depth.data", _b64(-depth_b), "depth"),
    ("rgb 2-D", "rgb.shape", [B * H * W, 3], "rgb.shape"),
    ("rgb float", "rgb.dtype", "float32", "rgb.dtype"),
    ("unknown goal type", "goal.type", "object", "goal.type"),
    ("point goal missing", "goal.point", None, "goal.point"),
    ("point goal wrong batch", "goal.point", [[1.0, 0.0]], "goal.point"),
    ("world frame without pose", "goal.frame", "world", "goal.base_pose"),
    ("unknown frame", "goal.frame", "camera", "goal.frame"),
    ("unknown sampler", "sampler", "euler", "sampler"),
    ("too many steps", "steps", 50, "steps"),
    ("principal point outside", "intrinsics.cx", 1e4, "intrinsics"),
    ("zero focal length", "intrinsics.fx", 0.0, "intrinsics.fx"),
    ("reset flags wrong length", "reset", [True], "reset"),
    ("unknown field", "colour", "red", "colour"),
    ("bad session name", "session", "../etc", "session"),
]


@pytest.mark.parametrize("name,path,value,field", NATIVE_BAD, ids=[c[0] for c in NATIVE_BAD])
def test_native_bad_request_is_4xx_and_server_recovers(server, name, path, value, field):
    r = httpx.post(f"{server.url}/v1/plan", json=_set(_native_body(), path, value), timeout=60)
    assert 400 <= r.status_code < 500, r.text[:300]
    assert r.json()["field"] == field, r.json()
    good = httpx.post(f"{server.url}/v1/plan", json=_native_body(), timeout=60)
    assert good.status_code == 200, good.text
    assert np.asarray(good.json()["trajectory"]).shape == (B, 24, 3)


def test_native_non_json_and_oversized_bodies(server):
    r = httpx.post(f"{server.url}/v1/plan", content=b"\x00\x01", headers={"content-type": "application/json"})
    assert r.status_code == 422
    r = httpx.post(f"{server.url}/v1/plan", content=b"x" * (5 << 20), headers={"content-type": "application/json"})
    assert r.status_code == 413 and r.json()["field"] == "body"
    assert httpx.post(f"{server.url}/v1/plan", json=_native_body(), timeout=60).status_code == 200
