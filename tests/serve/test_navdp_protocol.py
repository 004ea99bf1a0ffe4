"""NavDP-compatible endpoints, driven by requests built exactly as NavDP's client_utils builds them."""

from __future__ import annotations

import io
import json
import time

import cv2
import numpy as np
import requests
import torch

from navol.serve.client import NavDPClient
from navol.serve.codec import decode_depth_png, decode_jpeg_stack, encode_depth_png, encode_jpeg_stack
from navol.serve.server import NAVDP_SESSION

from .conftest import B, INTR, frames


def navdp_reset(url: str, batch_size: int, stop_threshold: float = -3.0) -> str:
    r = requests.post(f"{url}/navigator_reset", json={"intrinsic": INTR.matrix().tolist(),
                                                      "stop_threshold": stop_threshold, "batch_size": batch_size})
    assert r.status_code == 200, r.text
    return json.loads(r.text)["algo"]


def navdp_files(rgb_images, depth_images, goal_images=None) -> dict:
    """NavDP's client: cv2.imencode of the vertical stacks, depth x 10000 as uint16 PNG."""
    _, rgb_image = cv2.imencode(".jpg", np.concatenate(list(rgb_images), axis=0))
    depth_image = np.clip(np.concatenate(list(depth_images), axis=0) * 10000.0, 0, 65535.0).astype(np.uint16)
    _, depth_png = cv2.imencode(".png", depth_image)
    files = {"image": ("image.jpg", io.BytesIO(rgb_image).getvalue(), "image/jpeg"),
             "depth": ("depth.png", io.BytesIO(depth_png).getvalue(), "image/png")}
    if goal_images is not None:
        _, goal = cv2.imencode(".jpg", np.concatenate(list(goal_images), axis=0))
        files["goal"] = ("goal.jpg", io.BytesIO(goal).getvalue(), "image/jpeg")
    return files


def navdp_post(url: str, path: str, files: dict, goals=None) -> requests.Response:
    data = {"depth_time": time.time(), "rgb_time": time.time()}
    if goals is not None:
        data["goal_data"] = json.dumps({"goal_x": goals[:, 0].tolist(), "goal_y": goals[:, 1].tolist()})
    return requests.post(f"{url}{path}", files=files, data=data)


def check_reply(r: requests.Response, b: int) -> None:
    assert r.status_code == 200, r.text
    out = json.loads(r.text)
    traj, allt, vals = (np.array(out[k]) for k in ("trajectory", "all_trajectory", "all_values"))
    assert traj.shape == (b, 24, 3) and allt.shape == (b, 16, 24, 3) and vals.shape == (b, 16)
    assert np.isfinite(traj).all() and np.isfinite(allt).all() and np.isfinite(vals).all()
    steps = np.diff(np.concatenate([np.zeros((b, 16, 1, 3)), allt], 2), axis=2)
    assert np.abs(steps[..., :2]).max() <= 0.25 + 1e-5  # NavDP's clip: |delta| <= 0.25 m per step


def test_every_goal_endpoint_answers_navdp_json(server):
    assert navdp_reset(server.url, B) == "navol"
    rgb, depth = frames()
    goals = np.array([[2.0, 0.5], [1.0, -1.0]])
    check_reply(navdp_post(server.url, "/pointgoal_step", navdp_files(rgb, depth), goals), B)
    check_reply(navdp_post(server.url, "/nogoal_step", navdp_files(rgb, depth)), B)
    check_reply(navdp_post(server.url, "/pixelgoal_step", navdp_files(rgb, depth), np.array([[8, 12], [20, 5]])), B)
    check_reply(navdp_post(server.url, "/imagegoal_step", navdp_files(rgb, depth, rgb[::-1])), B)
    r = requests.post(f"{server.url}/navigator_reset_env", json={"env_id": 1})
    assert r.status_code == 200 and r.json()["algo"] == "navol"


def test_reset_accepts_a_4x4_intrinsic(server):
    k4 = np.eye(4)
    k4[:3, :3] = INTR.matrix()
    r = requests.post(f"{server.url}/navigator_reset", json={"intrinsic": k4.tolist(), "stop_threshold": -3.0,
                                                            "batch_size": 1})
    assert r.status_code == 200, r.text
    rgb, depth = frames(1)
    check_reply(navdp_post(server.url, "/nogoal_step", navdp_files(rgb, depth)), 1)


def test_wire_conventions_match_navdp_cv2():
    """cv2 (BGR-assuming) JPEG of an RGB array decodes back to the same RGB array; PNG x 10000 to metres."""
    rgb = np.zeros((2, 16, 16, 3), np.uint8)
    rgb[0, ..., 0] = 250  # env 0 red, env 1 blue
    rgb[1, ..., 2] = 250
    _, jpg = cv2.imencode(".jpg", rgb.reshape(-1, 16, 3))
    back = decode_jpeg_stack(jpg.tobytes(), 2)
    inner = np.s_[:, 4:-4]  # away from the env boundary, where JPEG's chroma subsampling bleeds
    assert back.shape == rgb.shape and np.abs(back[inner].astype(int) - rgb[inner]).max() < 12
    ours = decode_jpeg_stack(encode_jpeg_stack(rgb), 2)
    assert np.abs(ours[inner].astype(int) - rgb[inner]).max() < 12
    depth = np.random.default_rng(0).uniform(0, 6, (2, 8, 8)).astype(np.float32)
    _, png = cv2.imencode(".png", np.clip(depth.reshape(-1, 8) * 10000, 0, 65535).astype(np.uint16))
    assert np.abs(decode_depth_png(png.tobytes(), 2) - depth).max() <= 1e-4
    assert np.abs(decode_depth_png(encode_depth_png(depth), 2) - depth).max() <= 1e-4


def test_memory_is_per_env_and_per_session(server, service):
    client = NavDPClient(server.url)
    client.reset(INTR.matrix(), B)
    rgb, depth = frames(seed=1)
    for _ in range(2):
        client.pointgoal_step(np.ones((B, 2)), rgb, depth)
    mem = service.session(NAVDP_SESSION).memory.clone()
    blank = service.policy._blank_tokens()
    assert not torch.allclose(mem[0, -1], blank) and not torch.allclose(mem[1, -1], blank)
    service.reset_session("probe-other", B)  # a second session with memory: must not be touched
    service.session("probe-other").memory = torch.randn_like(mem)
    others = {k: service.session(k).memory.clone() for k in list(service._sessions)
              if k != NAVDP_SESSION and service.session(k).memory is not None}  # copies, not live tensors
    client.reset_env(1)
    after = service.session(NAVDP_SESSION).memory
    assert torch.equal(after[0], mem[0])  # env 0 untouched
    assert torch.allclose(after[1], blank.expand_as(after[1]))  # env 1 cleared
    assert "probe-other" in others
    for k, m in others.items():  # other sessions untouched
        assert torch.equal(service.session(k).memory, m)
    del service._sessions["probe-other"]
    client.reset(INTR.matrix(), B)
    assert service.session(NAVDP_SESSION).memory is None
    client.close()
