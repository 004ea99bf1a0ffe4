"""Policy checkpoints: a directory, written atomically, with no pickle.

Layout::

    DIR/config.json            {"schema_version", "format": "navol.policy", "config": NavPolicyConfig}
    DIR/model.safetensors      every parameter and buffer (the RGB normaliser included)
    DIR/training_state/        optional: optimizer.safetensors + optimizer.json,
                               rng.safetensors (torch), state.json (iteration,
                               numpy RNG state, extra JSON), weights.safetensors
                               (the trained weights when the model is their average)

The directory is first written next to ``DIR`` under a hidden temporary name,
flushed to disk and renamed into place (:func:`navol.atomic.replace_dir`), so a
crash never leaves a half-written checkpoint. Loading
is strict: a :class:`~navol.errors.CheckpointError` lists missing, unexpected
and shape-mismatched keys.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import torch

from navol.atomic import normal_permissions, replace_dir, temp_sibling
from navol.config import dumps, from_dict, to_dict
from navol.errors import CheckpointError, ConfigError
from navol.policy.policy import NavPolicy, NavPolicyConfig
from navol.policy.trajectory import NAVDP_TARGET
from navol.policy.weights import build_for_loading, check_state_dict

__all__ = ["SCHEMA_VERSION", "TrainingState", "save_checkpoint", "load_checkpoint", "flatten_optimizer_state",
           "unflatten_optimizer_state"]

logger = logging.getLogger(__name__)

#: Version of the on-disk layout; loading refuses newer versions.
SCHEMA_VERSION = 2  # 2: config.target (version-1 checkpoints used NavDP's target encoding)
FORMAT = "navol.policy"


@dataclass
class TrainingState:
    """What the training loop needs to resume.

    iteration: completed iterations; optimizer: a torch ``optimizer.state_dict()``;
    torch_rng: ``torch.get_rng_state()`` (uint8 tensor); numpy_rng: a
    ``np.random.Generator.bit_generator.state`` dict; extra: any JSON-able data;
    weights: the trained weights by state-dict key when ``model.safetensors`` holds their
    running average (``navol.train.weight_average``), else None.
    """

    iteration: int = 0
    optimizer: dict[str, Any] | None = None
    torch_rng: torch.Tensor | None = None
    numpy_rng: dict[str, Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    weights: dict[str, torch.Tensor] | None = None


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
    if ts.weights is not None:
        save_file({k: v.detach().cpu().contiguous() for k, v in ts.weights.items()}, str(d / "weights.safetensors"))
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
        weights = load_file(str(d / "weights.safetensors")) if (d / "weights.safetensors").exists() else None
        iteration = int(state["iteration"])
    except Exception as e:  # noqa: BLE001 - any reader failure (SafetensorError included) is a bad checkpoint
        raise CheckpointError(f"{d}: unreadable training state ({type(e).__name__}: {e})") from None
    return TrainingState(iteration, opt, rng, state.get("numpy_rng"), state.get("extra", {}), weights)


def save_checkpoint(directory: str | os.PathLike, policy, training_state: TrainingState | None = None) -> Path:
    """Write ``policy`` (and optionally ``training_state``) to ``directory`` atomically.

    An existing checkpoint at ``directory`` is replaced. Returns the path.
    """
    from safetensors.torch import save_file

    target = Path(directory)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_sibling(target)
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
        replace_dir(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    logger.info("saved policy checkpoint %s", target)
    return target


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
