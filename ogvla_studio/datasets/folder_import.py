"""Import a real-robot folder dump as a session (layout in docs/DATASETS.md):

    DUMP/cameras.json          {"fps": 30, "instruction": "...", "depth_scale_m": 0.001,
                                "workspace": [xmin, ymin, zmin, xmax, ymax, zmax]   (optional),
                                "cameras": {"<cam>": {"K": 3x3, "T_world_cam": 4x4}}}
    DUMP/poses.csv             frame,timestamp,x,y,z,qx,qy,qz,qw,gripper_open
    DUMP/<cam>/rgb/NNNNNN.png  (or .jpg/.jpeg)   8-bit RGB
    DUMP/<cam>/depth/NNNNNN.png                 uint16, metres = value × depth_scale_m

Frames that cannot be used (an image missing or unreadable, a timestamp not after the previous
frame's, a quaternion that is not unit) are skipped with a message each; the rest is imported, and
the messages are kept in the manifest's "import_problems". A depth scale that is not declared is
an error unless one is given: guessing millimetres would silently scale the scene.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from PIL import Image

from ogvla_model import atomic
from ogvla_model.cloud import Workspace
from ogvla_model.frame import Frame, Observation
from ogvla_model.session import SessionWriter, Trajectory, write_trajectory

from ..annotation.validate import QUATERNION_TOLERANCE

POSE_COLUMNS = ("frame", "timestamp", "x", "y", "z", "qx", "qy", "qz", "qw", "gripper_open")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


class FolderImportError(ValueError):
    """The dump cannot be imported at all; the message names the file and field."""


@dataclass
class ImportResult:
    session: Path
    frames: int
    skipped: list[str] = field(default_factory=list)


def _matrix(value, shape, where: str) -> np.ndarray:
    try:
        m = np.asarray(value, np.float64)
    except (TypeError, ValueError):
        m = None
    if m is None or m.shape != shape or not np.isfinite(m).all():
        raise FolderImportError(f"{where} must be a {shape[0]}x{shape[1]} matrix of numbers")
    return m


def read_cameras(dump: Path, depth_scale_m: float | None) -> tuple[dict, dict[str, tuple[np.ndarray, np.ndarray]]]:
    path = dump / "cameras.json"
    if not path.exists():
        raise FolderImportError(f"{path}: missing (see docs/DATASETS.md for the folder layout)")
    try:
        meta = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise FolderImportError(f"{path}: not valid JSON ({e})") from None
    cams = meta.get("cameras") if isinstance(meta, dict) else None
    if not isinstance(cams, dict) or not cams:
        raise FolderImportError(f"{path}: field 'cameras' must map camera names to {{'K', 'T_world_cam'}}")
    scale = depth_scale_m if depth_scale_m is not None else meta.get("depth_scale_m")
    if scale is None:
        raise FolderImportError(f"{path}: field 'depth_scale_m' is not declared (metres per depth unit, e.g. 0.001 for "
                           "millimetres); add it or pass --depth-scale-m")
    if not isinstance(scale, (int, float)) or not 0 < scale < 1:
        raise FolderImportError(f"{path}: field 'depth_scale_m' must be a number in (0, 1), got {scale!r}")
    out = {name: (_matrix(c.get("K") if isinstance(c, dict) else None, (3, 3), f"{path}: cameras.{name}.K"),
                  _matrix(c.get("T_world_cam") if isinstance(c, dict) else None, (4, 4), f"{path}: cameras.{name}.T_world_cam"))
           for name, c in cams.items()}
    return {**meta, "depth_scale_m": float(scale)}, out


def read_poses(dump: Path) -> dict[str, np.ndarray]:
    path = dump / "poses.csv"
    if not path.exists():
        raise FolderImportError(f"{path}: missing (columns {', '.join(POSE_COLUMNS)})")
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    missing = [c for c in POSE_COLUMNS if not rows or c not in rows[0]]
    if missing:
        raise FolderImportError(f"{path}: missing column(s) {missing}" if rows else f"{path}: no rows")
    cols = {}
    for c in POSE_COLUMNS:
        try:
            cols[c] = np.array([float(r[c]) if c != "gripper_open" else r[c].strip().lower() in ("1", "true", "open")
                                for r in rows])
        except ValueError as e:
            raise FolderImportError(f"{path}: column '{c}' is not numeric ({e})") from None
    cols["frame"] = cols["frame"].astype(np.int64)
    return cols


def _image(cam_dir: Path, kind: str, frame: int) -> Path | None:
    for suffix in IMAGE_SUFFIXES if kind == "rgb" else (".png",):
        p = cam_dir / kind / f"{frame:06d}{suffix}"
        if p.exists():
            return p
    return None


def _load_frame(dump: Path, frame: int, cams) -> tuple[Frame, ...]:
    frames = []
    for name, (K, T) in cams.items():
        rgb_path, depth_path = _image(dump / name, "rgb", frame), _image(dump / name, "depth", frame)
        if rgb_path is None or depth_path is None:
            raise ValueError(f"camera '{name}': {'rgb' if rgb_path is None else 'depth'} image missing")
        try:
            rgb = np.asarray(Image.open(rgb_path).convert("RGB"))
            depth = np.asarray(Image.open(depth_path))
        except OSError as e:
            raise ValueError(f"camera '{name}': unreadable image ({e})") from None
        if depth.dtype != np.uint16:
            raise ValueError(f"{depth_path}: depth must be a 16-bit PNG, got {depth.dtype}")
        frames.append((name, rgb, depth, K, T))
    return tuple(frames)


def import_folder(dump: str | Path, out: str | Path, depth_scale_m: float | None = None,
                  progress: Callable[[int, int], None] | None = None) -> ImportResult:
    dump, out = Path(dump), Path(out)
    meta, cams = read_cameras(dump, depth_scale_m)
    poses = read_poses(dump)
    scale = meta["depth_scale_m"]
    n = len(poses["frame"])
    position = np.stack([poses[c] for c in "xyz"], 1)
    quaternion = np.stack([poses[c] for c in ("qx", "qy", "qz", "qw")], 1)
    norms = np.linalg.norm(quaternion, axis=1)
    ws = meta.get("workspace")
    if ws is None:  # the trajectory's box with room for the table and objects around it
        lo, hi = position.min(0) - 0.3, position.max(0) + 0.3
        ws = [*lo, *hi]
    try:
        workspace = Workspace(tuple(ws))
    except (ValueError, TypeError) as e:
        raise FolderImportError(f"{dump / 'cameras.json'}: field 'workspace': {e}") from None
    writer = SessionWriter(out, list(cams), workspace, float(meta.get("fps", 30)), str(meta.get("instruction", "")),
                           source=f"folder:{dump.resolve()}", depth_scale_m=scale)
    kept, skipped, last_t = [], [], -np.inf
    for i in range(n):
        f, t = int(poses["frame"][i]), float(poses["timestamp"][i])
        where = f"{dump / 'poses.csv'}: frame {f}"
        if not t > last_t:
            skipped.append(f"{where}: timestamp {t:.4f} s is not after the previous frame's {last_t:.4f} s")
        elif abs(norms[i] - 1) > QUATERNION_TOLERANCE or not np.isfinite(position[i]).all():
            skipped.append(f"{where}: quaternion norm {norms[i]:.4f} is not 1 (or the position is not finite)")
        else:
            try:
                raw = _load_frame(dump, f, cams)
                frames = tuple(Frame(name, rgb, depth.astype(np.float32) * scale, K, T) for name, rgb, depth, K, T in raw)
            except ValueError as e:
                skipped.append(f"{dump}: frame {f}: {e}")
            else:
                writer.append(Observation(frames, writer.manifest["instruction"], t))
                kept.append(i)
                last_t = t
        if progress:
            progress(i + 1, n)
    if not kept:
        raise FolderImportError(f"{dump}: no usable frames ({len(skipped)} skipped; first: {skipped[0] if skipped else '-'})")
    k = np.array(kept)
    write_trajectory(out, Trajectory(position[k], quaternion[k] / norms[k, None], poses["gripper_open"][k].astype(bool)))
    writer.manifest["import_problems"] = skipped
    writer.manifest["source_frames"] = poses["frame"][k].tolist()
    atomic.write_json(out / "manifest.json", writer.manifest)
    return ImportResult(out, len(kept), skipped)
