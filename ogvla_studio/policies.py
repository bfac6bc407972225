"""Policies by name, as the CLI and the studio take them: 'demo' (the shipped checkpoint), a
checkpoint folder, or a model server URL. ('oracle' needs the expert, so its callers build it.)"""

from __future__ import annotations

from pathlib import Path

from ogvla_model.cloud import Workspace

DEMO_CHECKPOINT = Path(__file__).resolve().parents[1] / "checkpoints" / "demo"
VALID = "'oracle', 'demo', a checkpoint folder or a model server URL (http://HOST:PORT)"


def is_remote(name: str) -> bool:
    return str(name).startswith(("http://", "https://"))


def check_name(name: str) -> None:
    """Raise ValueError unless `name` names a policy (without loading it)."""
    if name == "oracle" or is_remote(name):
        return
    if name == "demo" and not (DEMO_CHECKPOINT / "model.safetensors").exists():
        raise ValueError(f"the demo checkpoint is missing from {DEMO_CHECKPOINT}; `bash scripts/train_demo.sh` regenerates it")
    if name != "demo" and not Path(name).is_dir():
        raise ValueError(f"unknown policy {name!r}; valid: {VALID}")


def learned_policy(name: str, steps: int = 20, guidance: float = 7.0, workspace: Workspace | None = None):
    """'demo', a checkpoint folder or a model server URL -> a policy ('oracle' is not learned)."""
    from ogvla_model.policy import OGVLAPolicy

    if name == "oracle":
        raise ValueError("the oracle is built from the expert, not loaded")
    check_name(name)
    if is_remote(name):
        from .remote import RemotePolicy

        return RemotePolicy(name, workspace)
    return OGVLAPolicy(DEMO_CHECKPOINT if name == "demo" else Path(name), steps=steps, guidance=guidance, workspace=workspace)
