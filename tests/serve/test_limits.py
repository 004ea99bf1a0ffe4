"""No request can make the server fail: decompression bombs and oversize images are 4xx from
their headers, chunked bodies are limited while they stream, hostile multipart parts are 4xx;
the NavDP-compatibility mode plans on frames NavDP plans on while /v1/plan stays strict."""

from __future__ import annotations

import io
import json
import logging
import socket
import struct
import zlib

import httpx
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from PIL import Image

from navol.serve.client import NativeClient
from navol.serve.codec import encode_depth_png, encode_jpeg_stack
from navol.serve.server import ServerConfig, ServerThread, create_app

from .conftest import B, H, INTR, W, frames
from .test_fuzz import FUZZ


def png_header(width: int, height: int) -> bytes:
    """A tiny PNG whose header claims width x height RGB pixels (the data is a few bytes)."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\x00" * 16)) \
        + chunk(b"IEND", b"")


def jpeg_claiming(width: int, height: int) -> bytes:
    """A small real JPEG with its SOF0 frame header rewritten to claim width x height."""
    buf = io.BytesIO()
    Image.fromarray(np.zeros((16, 16, 3), np.uint8)).save(buf, format="JPEG")
    data = bytearray(buf.getvalue())
    sof = data.index(b"\xff\xc0")
    data[sof + 5:sof + 9] = struct.pack(">HH", height, width)
    return bytes(data)


def _reset(url, batch=B, intrinsic=None):
    k = INTR.matrix().tolist() if intrinsic is None else intrinsic
    r = httpx.post(f"{url}/navigator_reset", json={"intrinsic": k, "stop_threshold": -3.0, "batch_size": batch})
    assert r.status_code == 200, r.text


def _step(url, image: bytes, depth: bytes, path="/pointgoal_step", b=B) -> httpx.Response:
    files = {"image": ("image.jpg", image, "image/jpeg"), "depth": ("depth.png", depth, "image/png")}
    goal = {"goal_data": json.dumps({"goal_x": [1.0] * b, "goal_y": [0.0] * b})}
    return httpx.post(f"{url}{path}", files=files, data=goal, timeout=60)


rgb0, depth0 = frames()
GOOD_IMAGE, GOOD_DEPTH = encode_jpeg_stack(rgb0), encode_depth_png(depth0)
BOMBS = [
    ("PNG header claims 20000x20000 (60 bytes)", "depth", GOOD_IMAGE, png_header(20000, 20000)),
    ("JPEG claims 16000x12000 (above PIL's bomb limit)", "image", jpeg_claiming(16000, 12000), GOOD_DEPTH),
    ("JPEG claims 5000x4000 (above the server's pixel limit)", "image", jpeg_claiming(5000, 4000), GOOD_DEPTH),
    ("PNG image part claims 30000x30000", "image", png_header(30000, 30000), GOOD_DEPTH),
]


@pytest.mark.parametrize("name,field,image,depth", BOMBS, ids=[b[0] for b in BOMBS])
def test_decompression_bombs_are_413_from_the_header(server, name, field, image, depth):
    _reset(server.url)
    r = _step(server.url, image, depth)
    assert r.status_code == 413, r.text[:300]
    assert r.json()["field"] == field and "pixel limit" in r.json()["error"]
    assert _step(server.url, GOOD_IMAGE, GOOD_DEPTH).status_code == 200


def _raw_chunked(url: str, path: str, chunks, headers: str) -> int:
    """POST a chunked body over a raw socket; returns the status the server answers with."""
    host, port = url.split("//")[1].split(":")
    with socket.create_connection((host, int(port)), timeout=60) as sock:
        sock.sendall(f"POST {path} HTTP/1.1\r\nHost: {host}\r\nTransfer-Encoding: chunked\r\n{headers}\r\n".encode())
        try:
            for c in chunks:
                sock.sendall(b"%x\r\n%s\r\n" % (len(c), c))
            sock.sendall(b"0\r\n\r\n")
        except OSError:  # the server may answer and close before the whole body is sent
            pass
        reply = sock.recv(65536)
    return int(reply.split(b" ", 2)[1])


@pytest.fixture(scope="module")
def small_body_server(service):
    with ServerThread(create_app(service, ServerConfig(max_body_mb=0.25))) as st:
        yield st


def test_chunked_bodies_are_limited_while_streaming(small_body_server):
    url = small_body_server.url
    big = [b"x" * 65536] * 64  # 4 MiB, no content-length
    part = b'--zz\r\nContent-Disposition: form-data; name="image"; filename="a.jpg"\r\n\r\n'
    multipart = "Content-Type: multipart/form-data; boundary=zz\r\n"
    for path, headers, body in (("/pointgoal_step", multipart, [part, *big]),
                                ("/v1/plan", "Content-Type: application/json\r\n", big),
                                ("/navigator_reset", "Content-Type: application/json\r\n", big)):
        assert _raw_chunked(url, path, body, headers) == 413, path
    _reset(url)
    with httpx.Client(base_url=url, timeout=60) as c:  # a streamed body under the limit still works
        rgb, depth = frames(1)
        body = json.dumps(NativeClient.request(rgb, depth, INTR, "point", [[1.0, 0.0]], num_samples=2, steps=2,
                                               session="chunked", reset=[True]))
        r = c.post("/v1/plan", content=iter([body[:100].encode(), body[100:].encode()]),
                   headers={"content-type": "application/json"})
        assert r.status_code == 200 and "content-length" not in r.request.headers, r.text[:300]
        r = c.post("/v1/plan", content=b"x" * 300_000, headers={"content-type": "application/json"})
        assert r.status_code == 413 and r.json()["field"] == "body"


image_parts = st.sampled_from([GOOD_IMAGE, GOOD_IMAGE[:40], png_header(8, 8), png_header(1, 1 << 20),
                               jpeg_claiming(1, 1), jpeg_claiming(65535, 65535), b"GIF89a" + b"\x00" * 20,
                               b"BM" + b"\x00" * 60, b"\x00"]) | st.binary(max_size=64)


def test_hostile_navdp_parts_never_5xx(server):
    codes = []

    @FUZZ
    @given(image_parts, image_parts | st.just(GOOD_DEPTH), st.text(max_size=40) | st.just('{"goal_x": [1e999, 0], '
                                                                                            '"goal_y": [1, 2]}'),
           st.sampled_from(["/pointgoal_step", "/nogoal_step", "/imagegoal_step", "/pixelgoal_step",
                            "/navdp_step_ip_mixgoal"]))
    def run(image, depth, goal_text, path):
        files = {"image": ("i.jpg", image, "image/jpeg"), "depth": ("d.png", depth, "image/png"),
                 "goal": ("g.jpg", image, "image/jpeg"), "image_goal": ("g.jpg", image, "image/jpeg")}
        r = httpx.post(f"{server.url}{path}", files=files, data={"goal_data": goal_text}, timeout=60)
        assert r.status_code < 500, r.text[:300]
        codes.append(r.status_code)
    _reset(server.url)
    run()
    r = httpx.post(f"{server.url}/pointgoal_step", data={"goal_data": json.dumps({"goal_x": [10 ** 400] * B,
                                                                                   "goal_y": [0] * B})},
                   files={"image": ("i.jpg", GOOD_IMAGE), "depth": ("d.png", GOOD_DEPTH)}, timeout=60)
    assert r.status_code == 422 and r.json()["field"] == "goal_data", r.text
    assert set(codes) <= {200, 409, 413, 422} and 413 in codes and 422 in codes, codes


@pytest.fixture(scope="module")
def compat_server(service):
    with ServerThread(create_app(service, ServerConfig(navdp_compat=True))) as st:
        yield st


WALL = np.full((B, H, W), 0.05, np.float32)  # a robot against a wall: every depth below 0.1 m
FAR = np.full((B, H, W), 9.0, np.float32)  # open space: every pixel beyond the PNG's 6.55 m
BLIND = np.zeros((B, H, W), np.float32)  # a covered sensor: no valid pixel at all


@pytest.mark.parametrize("name,depth,intrinsic", [
    ("all depth below 0.1 m", WALL, None),
    ("> 90 % of depth saturated", FAR, None),
    ("principal point outside the image", depth0, [[20.0, 0, 1e4], [0, 20.0, 12.0], [0, 0, 1]]),
    ("no valid depth pixel", BLIND, None),
], ids=["wall", "saturated", "principal point", "no valid pixel"])
def test_compat_mode_plans_on_frames_navdp_accepts(server, compat_server, caplog, name, depth, intrinsic):
    strict = (_reset(server.url, intrinsic=intrinsic), _step(server.url, GOOD_IMAGE, encode_depth_png(depth)))[1]
    assert strict.status_code == 422, strict.text
    _reset(compat_server.url, intrinsic=intrinsic)
    with caplog.at_level(logging.WARNING, logger="navol.serve.server"):
        r = _step(compat_server.url, GOOD_IMAGE, encode_depth_png(depth))
    assert r.status_code == 200, r.text[:300]
    assert np.asarray(r.json()["trajectory"]).shape == (B, 24, 3)
    assert any("compatibility mode" in m for m in caplog.messages), caplog.messages
    _reset(server.url)


def test_compat_mode_keeps_native_endpoint_strict(compat_server):
    rgb, depth = frames()
    body = NativeClient.request(rgb, np.full_like(depth, 25.0), INTR, "point", np.ones((B, 2)), num_samples=2,
                                steps=2, session="strict", reset=[True] * B)
    r = httpx.post(f"{compat_server.url}/v1/plan", json=body, timeout=60)
    assert r.status_code == 422 and r.json()["field"] == "depth"


def test_native_depth_without_a_valid_pixel_is_422(server):
    rgb, depth = frames()
    depth[1] = 0.0  # env 1's frame holds no valid pixel
    body = NativeClient.request(rgb, depth, INTR, "point", np.ones((B, 2)), num_samples=2, steps=2,
                                session="blind", reset=[True] * B)
    r = httpx.post(f"{server.url}/v1/plan", json=body, timeout=60)
    assert r.status_code == 422 and r.json()["field"] == "depth", r.text
    assert "no valid pixel" in r.json()["error"] and "[1]" in r.json()["error"]


def test_native_pixel_goal_outside_the_image_is_422(server):
    rgb, depth = frames(1)
    for uv in ([1e6, 1e6], [-1.0, 3.0], [3.0, H + 0.5]):
        body = NativeClient.request(rgb, depth, INTR, "pixel", [uv], num_samples=2, steps=2, session="px",
                                    reset=[True])
        r = httpx.post(f"{server.url}/v1/plan", json=body, timeout=60)
        assert r.status_code == 422 and r.json()["field"] == "goal.pixel", r.text
        assert "outside the 32x24 image" in r.json()["error"]
    body = NativeClient.request(rgb, depth, INTR, "pixel", [[W, H]], num_samples=2, steps=2, session="px",
                                reset=[True])  # the image's edge is inside
    assert httpx.post(f"{server.url}/v1/plan", json=body, timeout=60).status_code == 200
