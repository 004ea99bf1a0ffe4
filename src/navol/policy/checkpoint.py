"""Policy checkpoints: a directory, written atomically, with no pickle.

Layout::

    DIR/config.json            {"schema_version", "format": "navol.policy", "config": NavPolicyConfig}
    DIR/model.safetensors      every parameter and buffer (the RGB normaliser included)
    DIR/training_state/        optional: optimizer.safetensors + optimizer.json,
                               rng.safetensors (torch), state.json (iteration,
                               numpy RNG state, extra JSON)

The directory is first written next to ``DIR`` under a temporary name and then
renamed into place, so a crash never leaves a half-written checkpoint. Loading
is strict: a :class:`~navol.errors.CheckpointError` lists missing, unexpected
and shape-mismatched keys.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import shutil
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import torch

from navol.atomic import normal_permissions
from navol.config import from_dict, to_dict
from navol.errors import CheckpointError, ConfigError
from navol.policy.trajectory import NAVDP_TARGET

__all__ = ["SCHEMA_VERSION", "TrainingState", "save_checkpoint", "load_checkpoint", "check_state_dict",
           "read_weights_file", "read_state_dict", "build_for_loading", "flatten_optimizer_state", "unflatten_optimizer_state"]

logger = logging.getLogger(__name__)

#: Version of the on-disk layout; loading refuses newer versions.
SCHEMA_VERSION = 2  # 2: config.target (version-1 checkpoints used NavDP's target encoding)
FORMAT = "navol.policy"


@dataclass
class TrainingState:
    """What the training loop needs to resume.

    iteration: completed iterations; optimizer: a torch ``optimizer.state_dict()``;
    torch_rng: ``torch.get_rng_state()`` (uint8 tensor); numpy_rng: a
    ``np.random.Generator.bit_generator.state`` dict; extra: any JSON-able data.
    """

    iteration: int = 0
    optimizer: dict[str, Any] | None = None
    torch_rng: torch.Tensor | None = None
    numpy_rng: dict[str, Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def flatten_optimizer_state(sd: Mapping[str, Any]) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Split an optimizer state dict into tensors ("state.<param>.<key>") and JSON (the rest)."""
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, dict[str, Any]] = {}
    for pid, st in sd.get("state", {}).items():
        for key, val in st.items():
            if isinstance(val, torch.Tensor):
                tensors[f"state.{pid}.{key}"] = val.detach().cpu().contiguous()
            else:
                scalars.setdefault(str(pid), {})[key] = val
    meta = {"param_groups": sd.get("param_groups", []), "scalars": scalars,
            "param_ids": [str(p) for p in sd.get("state", {})]}
    return tensors, meta


def unflatten_optimizer_state(tensors: Mapping[str, torch.Tensor], meta: Mapping[str, Any]) -> dict[str, Any]:
    """Inverse of :func:`flatten_optimizer_state`."""
    state: dict[Any, dict[str, Any]] = {}
    for pid in meta.get("param_ids", []):
        state[int(pid) if pid.lstrip("-").isdigit() else pid] = {}
    for name, val in tensors.items():
        _, pid, key = name.split(".", 2)
        state[int(pid) if pid.lstrip("-").isdigit() else pid][key] = val
    for pid, vals in meta.get("scalars", {}).items():
        state[int(pid) if pid.lstrip("-").isdigit() else pid].update(vals)
    return {"state": state, "param_groups": meta.get("param_groups", [])}


def _write_training_state(d: Path, ts: TrainingState) -> None:
    from safetensors.torch import save_file

    d.mkdir()
    state = {"iteration": int(ts.iteration), "numpy_rng": ts.numpy_rng, "extra": ts.extra,
             "has_optimizer": ts.optimizer is not None}
    if ts.optimizer is not None:
        tensors, meta = flatten_optimizer_state(ts.optimizer)
        save_file(tensors, str(d / "optimizer.safetensors"))
        (d / "optimizer.json").write_text(json.dumps(meta, indent=1))
    if ts.torch_rng is not None:
        save_file({"torch_rng": ts.torch_rng.contiguous()}, str(d / "rng.safetensors"))
    (d / "state.json").write_text(json.dumps(state, indent=1, default=_json_default))


def _json_default(o: Any) -> Any:
    if hasattr(o, "tolist"):
        return o.tolist()
    if hasattr(o, "item"):
        return o.item()
    raise TypeError(f"not JSON-able: {type(o).__name__}")


def _read_training_state(d: Path) -> TrainingState:
    from safetensors.torch import load_file

    try:
        state = json.loads((d / "state.json").read_text())
        opt = None
        if state.get("has_optimizer"):
            meta = json.loads((d / "optimizer.json").read_text())
            opt = unflatten_optimizer_state(load_file(str(d / "optimizer.safetensors")), meta)
        rng = load_file(str(d / "rng.safetensors"))["torch_rng"] if (d / "rng.safetensors").exists() else None
        iteration = int(state["iteration"])
    except Exception as e:  # noqa: BLE001 - any reader failure (SafetensorError included) is a bad checkpoint
        raise CheckpointError(f"{d}: unreadable training state ({type(e).__name__}: {e})") from None
    return TrainingState(iteration, opt, rng, state.get("numpy_rng"), state.get("extra", {}))


def save_checkpoint(directory: str | os.PathLike, policy, training_state: TrainingState | None = None) -> Path:
    """Write ``policy`` (and optionally ``training_state``) to ``directory`` atomically.

    An existing checkpoint at ``directory`` is replaced. Returns the path.
    """
    from safetensors.torch import save_file

    from navol.config import dumps

    target = Path(directory)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.parent / f".{target.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    try:
        cfg_json = json.loads(dumps(policy.cfg))
        meta = {"schema_version": SCHEMA_VERSION, "format": FORMAT, "config": cfg_json}
        (tmp / "config.json").write_text(json.dumps(meta, indent=2, sort_keys=True))
        sd = {k: v.detach().cpu().contiguous() for k, v in policy.state_dict().items()}
        save_file(sd, str(tmp / "model.safetensors"), metadata={"format": FORMAT})
        if training_state is not None:
            _write_training_state(tmp / "training_state", training_state)
        normal_permissions(tmp)
        old = None
        if target.exists():
            old = target.parent / f".{target.name}.old-{uuid.uuid4().hex[:8]}"
            os.replace(target, old)
        os.replace(tmp, target)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    logger.info("saved policy checkpoint %s", target)
    return target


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
        return torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - any reader failure is a bad checkpoint
        raise CheckpointError(f"{path}: cannot read weights: {e}") from None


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


def _drop_weight_files(cfg):
    """The config with encoders' local weight-file paths cleared (weights come from the checkpoint)."""
    repl = {}
    for f in ("rgb_encoder", "depth_encoder", "goal_encoder"):
        enc = getattr(cfg, f)
        if enc.weights:
            repl[f] = dataclasses.replace(enc, weights="")
    return dataclasses.replace(cfg, **repl) if repl else cfg


def load_checkpoint(directory: str | os.PathLike, map_location: str | torch.device = "cpu"):
    """Load a checkpoint directory -> (NavPolicy, TrainingState or None). Strict."""
    from safetensors.torch import load_file

    from navol.policy.policy import NavPolicy, NavPolicyConfig

    d = Path(directory)
    cfg_path = d / "config.json"
    if not cfg_path.is_file():
        raise CheckpointError(f"{d}: not a policy checkpoint (no config.json)")
    try:
        meta = json.loads(cfg_path.read_text())
    except ValueError as e:
        raise CheckpointError(f"{cfg_path}: invalid JSON: {e}") from None
    if not isinstance(meta, dict):
        raise CheckpointError(f"{cfg_path}: not a checkpoint config (a JSON object expected)")
    version = meta.get("schema_version")
    if not isinstance(version, int) or version > SCHEMA_VERSION or meta.get("format") != FORMAT:
        raise CheckpointError(f"{cfg_path}: unsupported checkpoint (format {meta.get('format')!r}, "
                              f"schema_version {version!r}; this NavOL reads {FORMAT!r} <= {SCHEMA_VERSION})")
    try:
        raw = dict(meta["config"])
        if version < 2 and "target" not in raw:  # written before config.target: NavDP's encoding, uniform loss
            raw["target"] = to_dict(NAVDP_TARGET)
            raw["loss"] = {**raw.get("loss", {}), "near_waypoints": 0, "near_weight": 1.0}
        cfg = from_dict(NavPolicyConfig, raw)
    except (ConfigError, KeyError, TypeError) as e:
        raise CheckpointError(f"{cfg_path}: bad config: {e}") from None
    policy = build_for_loading(NavPolicy, _drop_weight_files(cfg))
    weights = d / "model.safetensors"
    if not weights.is_file():
        raise CheckpointError(f"{d}: missing model.safetensors")
    try:
        sd = load_file(str(weights))
    except Exception as e:  # noqa: BLE001 - SafetensorError, OSError: a corrupt or truncated file
        raise CheckpointError(f"{weights}: corrupt or truncated weights file ({type(e).__name__}: {e})") from None
    check_state_dict(policy.state_dict(), sd, str(weights))
    policy.load_state_dict(sd, strict=True)
    policy.to(map_location)
    ts = _read_training_state(d / "training_state") if (d / "training_state").is_dir() else None
    return policy, ts
