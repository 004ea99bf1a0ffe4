"""Weight files: reading ``.safetensors`` / torch files without running code, and strict key checks.

Shared by the policy checkpoint (:mod:`navol.policy.checkpoint`), the pretrained ViT
encoders (:mod:`navol.policy.encoder`) and the NavDP import (:mod:`navol.policy.navdp_import`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping

import torch

from navol.errors import CheckpointError

__all__ = ["check_state_dict", "read_weights_file", "read_state_dict", "build_for_loading"]


def check_state_dict(expected: Mapping[str, Any], got: Mapping[str, Any], source: str) -> None:
    """Raise CheckpointError unless ``got`` has exactly ``expected``'s keys and shapes.

    Values may be tensors or anything with ``.shape``. The message lists missing,
    unexpected and shape-mismatched keys (up to 20 of each, with counts).
    """
    missing = sorted(set(expected) - set(got))
    unexpected = sorted(set(got) - set(expected))
    mismatched = [f"{k}: checkpoint {tuple(got[k].shape)} vs model {tuple(expected[k].shape)}"
                  for k in sorted(set(expected) & set(got)) if tuple(got[k].shape) != tuple(expected[k].shape)]
    if not (missing or unexpected or mismatched):
        return
    parts = []
    for label, items in (("missing", missing), ("unexpected", unexpected), ("shape mismatch", mismatched)):
        if items:
            more = f" ... (+{len(items) - 20} more)" if len(items) > 20 else ""
            parts.append(f"{label} ({len(items)}): " + ", ".join(items[:20]) + more)
    raise CheckpointError(f"{source}: state dict does not match the model; " + "; ".join(parts))


def read_weights_file(path: str | os.PathLike) -> Any:
    """The object stored in a ``.safetensors`` file (a dict of tensors) or a torch file
    (``weights_only=True``: no code runs). CheckpointError names the file on any failure."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such file")
    try:
        if path.suffix == ".safetensors":
            from safetensors.torch import load_file
            return dict(load_file(str(path)))
    except Exception as e:  # noqa: BLE001 - any reader failure is a bad checkpoint
        raise CheckpointError(f"{path}: not a readable .safetensors file ({type(e).__name__}: {e})") from None
    with open(path, "rb") as fh:
        head = fh.read(2)
    if head != b"PK" and head[:1] != b"\x80":  # torch.save writes a zip archive; old files are a pickle
        raise CheckpointError(f"{path}: not a PyTorch checkpoint (neither torch.save's zip archive nor a "
                              "pickle) nor a .safetensors file")
    try:
        return torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - any reader failure is a bad checkpoint
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        if "weights_only" in str(e) or "Unsupported global" in str(e):
            raise CheckpointError(f"{path}: the PyTorch file holds Python objects besides tensors and "
                                  "containers; NavOL reads weights only and runs no code from a file (save "
                                  "the state dict alone: torch.save(model.state_dict(), path))") from None
        raise CheckpointError(f"{path}: cannot read the PyTorch checkpoint ({type(e).__name__}: {first})") from None


def read_state_dict(path: str | os.PathLike) -> dict[str, torch.Tensor]:
    """Tensors of a ``.safetensors`` file or a torch file (:func:`read_weights_file`).

    A torch file holding {"state_dict": ...} or {"model": ...} is unwrapped.
    """
    path = Path(path)
    obj = read_weights_file(path)
    for key in ("state_dict", "model", "model_state_dict"):
        if isinstance(obj, dict) and isinstance(obj.get(key), dict):
            obj = obj[key]
    if not isinstance(obj, dict) or not all(isinstance(v, torch.Tensor) for v in obj.values()):
        raise CheckpointError(f"{path}: not a state dict of tensors")
    return dict(obj)


def build_for_loading(cls, cfg):
    """``cls(cfg)`` without random initialisation (built on the meta device, then
    given empty CPU storage): every tensor is about to be overwritten by a strict load."""
    with torch.device("meta"):
        model = cls(cfg)
    return model.to_empty(device="cpu")
