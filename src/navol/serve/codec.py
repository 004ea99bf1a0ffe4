"""Wire encodings of the policy server: NavDP's image files and NavOL's typed arrays.

NavDP protocol (what its Flask server and ``client_utils`` do):

* ``image``: one JPEG of every env's RGB frame stacked vertically, shape
  (B·H, W, 3). NavDP's clients call ``cv2.imencode`` on the simulator's RGB
  array, so the file's channel order is the array's reversed (cv2 assumes BGR);
  NavDP's server decodes with PIL and reverses the channels again. Both ends
  here follow that convention (``bgr=True``), so arrays round-trip unchanged.
* ``depth``: one 16-bit greyscale PNG of the stacked depth (B·H, W) in units of
  0.1 mm (metres × 10000, clipped to 65535, i.e. at most 6.5535 m).
* ``goal``: a JPEG like ``image`` (image goals).

Native protocol: an array is ``{"shape": [...], "dtype": "float32"|"uint8",
"encoding": "base64"|"list", "data": ...}``; base64 holds the raw C-order
little-endian bytes. Nothing is ever pickled.

Every decoder raises :class:`~navol.errors.InputError` whose message starts
with the field name.
"""

from __future__ import annotations

import base64
import binascii
import io
from typing import Any

import numpy as np

from navol.errors import InputError

__all__ = ["DEPTH_PNG_SCALE", "PayloadTooLarge", "encode_jpeg_stack", "decode_jpeg_stack", "encode_depth_png", "decode_depth_png",
           "encode_array", "decode_array", "ARRAY_DTYPES"]

#: NavDP depth PNG unit: stored value = depth [m] × 10000.
DEPTH_PNG_SCALE = 10000.0
#: dtypes the native protocol carries.
ARRAY_DTYPES = {"float32": np.dtype("<f4"), "uint8": np.dtype("u1")}


class PayloadTooLarge(InputError):
    """A request part is larger than the server accepts (HTTP 413); the message names the field."""


def _open_image(data: bytes, field: str, max_pixels: int, formats: tuple[str, ...]):
    """Parse only the header of a JPEG/PNG and check its size; pixels are not decoded yet.

    Raises PayloadTooLarge for images above ``max_pixels`` (PIL's decompression-bomb
    guard included: it fires inside ``Image.open``) and InputError for anything
    that is not a readable image of ``formats``.
    """
    from PIL import Image

    if not data:
        raise InputError(f"{field}: empty file")
    try:
        img = Image.open(io.BytesIO(data), formats=formats)
    except Image.DecompressionBombError as e:
        raise PayloadTooLarge(f"{field}: image exceeds the server's {max_pixels}-pixel limit ({e})") from None
    except Exception as e:  # noqa: BLE001 - PIL's header parsers raise many types on hostile input
        raise InputError(f"{field}: not a decodable {'/'.join(formats)} image ({type(e).__name__}: {e})") from None
    w, h = img.size
    if w * h > max_pixels:
        raise PayloadTooLarge(f"{field}: {w}x{h} image exceeds the server's {max_pixels}-pixel limit")
    return img


def _decoded(img, field: str, mode: str | None = None) -> np.ndarray:
    """Decode the pixels of a checked image (converted to ``mode``) -> numpy array; InputError names the field."""
    try:
        img.load()
        return np.asarray(img.convert(mode) if mode else img)
    except Exception as e:  # noqa: BLE001 - truncated or corrupt data: any decoder error is a bad file
        raise InputError(f"{field}: not a decodable image ({type(e).__name__}: {e})") from None


def _check_stack(h: int, batch_size: int, field: str) -> None:
    if batch_size < 1 or h % batch_size != 0:
        raise InputError(f"{field}: stacked height {h} is not a multiple of batch_size {batch_size}")


def encode_jpeg_stack(frames: np.ndarray, quality: int = 95, bgr: bool = True) -> bytes:
    """(B, H, W, 3) uint8 RGB -> JPEG bytes of the vertical stack (B·H, W, 3).

    ``bgr=True`` writes the channels reversed, as NavDP's ``cv2.imencode`` clients do.
    """
    from PIL import Image

    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        raise InputError(f"image: expected (B, H, W, 3) uint8, got {frames.shape} {frames.dtype}")
    stack = frames.reshape(-1, frames.shape[2], 3)
    if bgr:
        stack = stack[..., ::-1]
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(stack), "RGB").save(buf, format="JPEG", quality=int(quality))
    return buf.getvalue()


def decode_jpeg_stack(data: bytes, batch_size: int, field: str = "image", bgr: bool = True,
                      max_pixels: int = 1 << 26) -> np.ndarray:
    """JPEG/PNG bytes of a vertical stack -> (B, H, W, 3) uint8 RGB (channel order as the client's array).

    The size is checked from the header before any pixel is decoded (PayloadTooLarge).
    """
    img = _open_image(data, field, max_pixels, ("JPEG", "PNG"))
    w, h = img.size
    _check_stack(h, batch_size, field)
    arr = _decoded(img, field, "RGB")
    if bgr:
        arr = arr[..., ::-1]
    return np.ascontiguousarray(arr.reshape(batch_size, h // batch_size, w, 3))


def encode_depth_png(depth: np.ndarray) -> bytes:
    """(B, H, W) float depth [m] -> 16-bit PNG bytes of the stack × 10000 (clipped to 65535)."""
    from PIL import Image

    depth = np.asarray(depth, np.float64)
    if depth.ndim != 3:
        raise InputError(f"depth: expected (B, H, W), got {depth.shape}")
    raw = np.clip(np.nan_to_num(depth.reshape(-1, depth.shape[2]) * DEPTH_PNG_SCALE, nan=0.0), 0, 65535)
    buf = io.BytesIO()
    Image.fromarray(raw.astype(np.uint16)).save(buf, format="PNG")
    return buf.getvalue()


def decode_depth_png(data: bytes, batch_size: int, field: str = "depth", max_pixels: int = 1 << 26) -> np.ndarray:
    """16-bit PNG bytes (metres × 10000) -> (B, H, W) float32 depth [m].

    Raises InputError for 8-bit or colour images (wrong encoding) and stacks
    whose height is not a multiple of ``batch_size``, PayloadTooLarge (from the
    header, before decoding) for images above ``max_pixels``.
    """
    img = _open_image(data, field, max_pixels, ("PNG",))
    w, h = img.size
    if img.mode not in ("I;16", "I;16B", "I;16L", "I"):
        raise InputError(f"{field}: expected a 16-bit greyscale PNG of depth x 10000, got a {img.format} "
                         f"image in mode {img.mode!r}")
    _check_stack(h, batch_size, field)
    raw = _decoded(img, field).astype(np.float32)
    if raw.ndim != 2:
        raise InputError(f"{field}: expected one greyscale channel, got shape {raw.shape}")
    return (raw / np.float32(DEPTH_PNG_SCALE)).reshape(batch_size, h // batch_size, w)


def encode_array(arr: np.ndarray, encoding: str = "base64") -> dict[str, Any]:
    """float32/uint8 array -> {"shape", "dtype", "encoding", "data"} (base64 of little-endian bytes, or lists)."""
    arr = np.asarray(arr)
    name = "float32" if arr.dtype.kind == "f" else ("uint8" if arr.dtype == np.uint8 else None)
    if name is None:
        raise InputError(f"array: only float32 and uint8 arrays are sent, got {arr.dtype}")
    arr = np.ascontiguousarray(arr, ARRAY_DTYPES[name])
    if encoding == "base64":
        data: Any = base64.b64encode(arr.tobytes()).decode("ascii")
    elif encoding == "list":
        data = arr.tolist()
    else:
        raise InputError(f"array.encoding: must be 'base64' or 'list', got {encoding!r}")
    return {"shape": list(arr.shape), "dtype": name, "encoding": encoding, "data": data}


def decode_array(payload: dict[str, Any], field: str, dtype: str, ndim: int, max_elements: int = 1 << 26,
                 last_dim: int | None = None) -> np.ndarray:
    """Native array payload -> numpy array of ``dtype`` with ``ndim`` dims; InputError names ``field``."""
    shape = payload.get("shape")
    if not isinstance(shape, (list, tuple)) or not all(isinstance(s, int) and not isinstance(s, bool)
                                                       for s in shape):
        raise InputError(f"{field}.shape: expected a list of integers, got {shape!r}")
    if len(shape) != ndim or any(s < 1 for s in shape) or (last_dim is not None and shape[-1] != last_dim):
        want = f"{ndim} positive dims" + (f" ending in {last_dim}" if last_dim else "")
        raise InputError(f"{field}.shape: expected {want}, got {list(shape)}")
    count = int(np.prod(shape, dtype=np.int64))
    if count > max_elements:
        raise InputError(f"{field}.shape: {count} elements exceed the server's limit of {max_elements}")
    if payload.get("dtype") != dtype:
        raise InputError(f"{field}.dtype: expected {dtype!r}, got {payload.get('dtype')!r}")
    enc, data = payload.get("encoding", "base64"), payload.get("data")
    if enc == "base64":
        if not isinstance(data, str):
            raise InputError(f"{field}.data: expected a base64 string")
        try:
            raw = base64.b64decode(data, validate=True)
        except (binascii.Error, ValueError) as e:
            raise InputError(f"{field}.data: invalid base64 ({e})") from None
        itemsize = ARRAY_DTYPES[dtype].itemsize
        if len(raw) != count * itemsize:
            raise InputError(f"{field}.data: {len(raw)} bytes do not match shape {list(shape)} x {dtype} "
                             f"({count * itemsize} bytes)")
        return np.frombuffer(raw, ARRAY_DTYPES[dtype]).reshape(shape).astype(dtype)
    if enc == "list":
        try:
            arr = np.asarray(data, dtype=np.float64)
        except (ValueError, TypeError) as e:
            raise InputError(f"{field}.data: not a rectangular numeric list ({e})") from None
        if arr.shape != tuple(shape):
            raise InputError(f"{field}.data: list of shape {list(arr.shape)} does not match shape {list(shape)}")
        if dtype == "uint8":
            if not np.all(np.isfinite(arr)) or arr.min() < 0 or arr.max() > 255 or np.any(arr != np.round(arr)):
                raise InputError(f"{field}.data: uint8 values must be integers in [0, 255]")
        return arr.astype(dtype)
    raise InputError(f"{field}.encoding: must be 'base64' or 'list', got {enc!r}")
