"""Policies by name, as the CLI and the studio take them: 'demo' (the shipped checkpoint), a
checkpoint folder, or a model server URL. ('oracle' needs the expert, so its callers build it.)"""

from __future__ import annotations

from pathlib import Path

from ogvla_model.cloud import Workspace

DEMO_CHECKPOINT = Path(__file__).resolve().parents[1] / "checkpoints" / "demo"
VALID = "'oracle', 'demo', a checkpoint folder or a model server URL (http://HOST:PORT)"


def is_remote(name: str) -> bool:
    return str(name).startswith(("http://", "https://"))


def learned_policy(name: str, steps: int = 20, guidance: float = 7.0, workspace: Workspace | None = None):
    from ogvla_model.policy import OGVLAPolicy

    if is_remote(name):
        from .remote import RemotePolicy

        return RemotePolicy(name, workspace)
    path = DEMO_CHECKPOINT if name == "demo" else Path(name)
    if name == "demo" and not (path / "model.safetensors").exists():
        raise ValueError(f"the demo checkpoint is missing from {path}; `bash scripts/train_demo.sh` regenerates it")
    if not path.is_dir():
        raise ValueError(f"unknown policy {name!r}; valid: {VALID}")
    return OGVLAPolicy(path, steps=steps, guidance=guidance, workspace=workspace)
