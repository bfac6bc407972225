"""Checkpoints: a folder with config.json, tokenizer.json, model.safetensors (+ optimizer.safetensors
and trainer.json for resuming). Loading validates the config and never unpickles."""

from __future__ import annotations

import json
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

from .. import atomic
from .config import OGVLAConfig
from .model import OGVLA
from .tokenizer import load_tokenizer

FORMAT = "ogvla-checkpoint"


class CheckpointError(ValueError):
    pass


def _write_safetensors(path: Path, tensors: dict[str, torch.Tensor]) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    save_file({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, str(tmp))
    with open(tmp, "rb") as f:
        atomic.write_bytes(path, f.read())
    tmp.unlink()


def save(model: OGVLA, folder: str | Path, optimizer: torch.optim.Optimizer | None = None, trainer: dict | None = None) -> Path:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    atomic.write_json(folder / "config.json", {"format": FORMAT, **model.cfg.to_json()})
    atomic.write_bytes(folder / "tokenizer.json", model.tokenizer.to_str().encode())
    _write_safetensors(folder / "model.safetensors", model.state_dict())
    if optimizer is not None:
        state = optimizer.state_dict()
        tensors, meta = {}, {"param_groups": state["param_groups"], "scalars": {}}
        for idx, s in state["state"].items():
            for k, v in s.items():
                if torch.is_tensor(v):
                    tensors[f"{idx}.{k}"] = v
                else:
                    meta["scalars"][f"{idx}.{k}"] = v
        _write_safetensors(folder / "optimizer.safetensors", tensors)
        atomic.write_json(folder / "optimizer.json", meta)
    if trainer is not None:
        atomic.write_json(folder / "trainer.json", trainer)
    return folder


def load_config(folder: str | Path) -> OGVLAConfig:
    folder = Path(folder)
    if not folder.is_dir():
        raise CheckpointError(f"{folder}: not a checkpoint folder")
    path = folder / "config.json"
    if not path.exists():
        raise CheckpointError(f"{path}: missing (is {folder} a checkpoint?)")
    try:
        d = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise CheckpointError(f"{path}: not valid JSON ({e})") from None
    if d.pop("format", None) != FORMAT:
        raise CheckpointError(f"{path}: field 'format' must be '{FORMAT}'")
    try:
        return OGVLAConfig.from_json(d, str(path))
    except ValueError as e:
        raise CheckpointError(str(e)) from None


def load(folder: str | Path, device: str = "cpu") -> OGVLA:
    folder = Path(folder)
    cfg = load_config(folder)
    try:
        tokenizer = load_tokenizer(folder / "tokenizer.json")
    except ValueError as e:
        raise CheckpointError(str(e)) from None
    model = OGVLA(cfg, tokenizer)
    weights = folder / "model.safetensors"
    if not weights.exists():
        raise CheckpointError(f"{weights}: missing")
    try:
        state = load_file(str(weights), device=device)
    except Exception as e:  # safetensors raises its own error types for corrupt files
        raise CheckpointError(f"{weights}: not a readable safetensors file ({e})") from None
    expected = model.state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    wrong = [k for k in expected if k in state and state[k].shape != expected[k].shape]
    if missing or unexpected or wrong:
        raise CheckpointError(
            f"{weights} does not match {folder / 'config.json'}: {len(missing)} missing (e.g. {missing[:2]}), "
            f"{len(unexpected)} unexpected (e.g. {unexpected[:2]}), {len(wrong)} of the wrong shape (e.g. {wrong[:2]})")
    model.load_state_dict(state)
    return model.to(device).eval()


def load_optimizer(folder: str | Path, optimizer: torch.optim.Optimizer) -> None:
    folder = Path(folder)
    meta = json.loads((folder / "optimizer.json").read_text())
    tensors = load_file(str(folder / "optimizer.safetensors"))
    state: dict = {}
    for key, v in list(tensors.items()) + list(meta["scalars"].items()):
        idx, name = key.split(".", 1)
        state.setdefault(int(idx), {})[name] = v
    optimizer.load_state_dict({"state": state, "param_groups": meta["param_groups"]})
