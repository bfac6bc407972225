"""Session format v1: a folder per recording or scene (documented in docs/SESSION_FORMAT.md).

    NAME/manifest.json        format, version, cameras, workspace, fps, instruction, source, num_frames
    NAME/frames/000000.npz    per camera: "<cam>.rgb" (H,W,3) uint8, "<cam>.depth" (H,W) float32 metres
                              (or uint16 with manifest "depth_scale_m"), "<cam>.K", "<cam>.T_world_cam";
                              "timestamp" () float64
    NAME/trajectory.npz       optional: "position" (N,3), "quaternion" (N,4) xyzw, "gripper_open" (N,) bool
    NAME/keyframes.json       optional: {"keyframes": [{"frame": i, <Keyframe JSON>, "instruction"?}]}

Frames load lazily, one file each. Every write goes through `atomic` (temp, fsync, rename), and
nothing is ever unpickled.
"""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from . import atomic
from .cloud import Workspace
from .frame import Frame, Observation, depth_from_units
from .keyframe import Keyframe

FORMAT_NAME = "ogvla-session"
FORMAT_VERSION = 1


class SessionError(ValueError):
    """A session on disk is malformed; the message names the file and field or frame."""


@dataclass(frozen=True, eq=False)
class Trajectory:
    """End-effector path at the control rate: position (N,3), quaternion (N,4) xyzw, gripper_open (N,)."""

    position: np.ndarray
    quaternion: np.ndarray
    gripper_open: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.position)
        if np.shape(self.position) != (n, 3) or np.shape(self.quaternion) != (n, 4) or np.shape(self.gripper_open) != (n,):
            raise ValueError(
                "trajectory needs position (N,3), quaternion (N,4), gripper_open (N,); got "
                f"{np.shape(self.position)}, {np.shape(self.quaternion)}, {np.shape(self.gripper_open)}"
            )

    def __len__(self) -> int:
        return len(self.position)


@dataclass(frozen=True, eq=False)
class AnnotatedKeyframe:
    frame: int
    keyframe: Keyframe
    instruction: str | None = None


def _frame_path(root: Path, index: int) -> Path:
    return root / "frames" / f"{index:06d}.npz"


def _load_npz(path: Path) -> dict[str, np.ndarray]:
    if not path.exists():
        raise SessionError(f"{path}: missing file")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as e:
        raise SessionError(f"{path}: not a readable npz file ({e})") from None


class Session:
    """Read access to a session folder. Frames are read on demand (`session[i]`)."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)
        manifest_path = self.root / "manifest.json"
        if not manifest_path.exists():
            raise SessionError(f"{manifest_path}: missing (is {self.root} a session folder?)")
        try:
            m = json.loads(manifest_path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise SessionError(f"{manifest_path}: not valid JSON ({e})") from None
        if not isinstance(m, dict) or m.get("format") != FORMAT_NAME:
            raise SessionError(f"{manifest_path}: field 'format' must be '{FORMAT_NAME}', got {m.get('format')!r}")
        if m.get("version") != FORMAT_VERSION:
            raise SessionError(
                f"{manifest_path}: unknown format version {m.get('version')!r} (this reader knows version {FORMAT_VERSION})"
            )
        for field in ("cameras", "workspace", "fps", "num_frames"):
            if field not in m:
                raise SessionError(f"{manifest_path}: missing field '{field}'")
        try:
            self.workspace = Workspace(tuple(m["workspace"]))
        except (ValueError, TypeError) as e:
            raise SessionError(f"{manifest_path}: field 'workspace': {e}") from None
        if not isinstance(m["cameras"], list) or not all(isinstance(c, str) for c in m["cameras"]):
            raise SessionError(f"{manifest_path}: field 'cameras' must be a list of names")
        if not isinstance(m["num_frames"], int) or m["num_frames"] < 0:
            raise SessionError(f"{manifest_path}: field 'num_frames' must be a non-negative integer")
        self.manifest: dict[str, Any] = m

    @property
    def name(self) -> str:
        return self.manifest.get("name", self.root.name)

    @property
    def cameras(self) -> list[str]:
        return list(self.manifest["cameras"])

    @property
    def fps(self) -> float:
        return float(self.manifest["fps"])

    @property
    def instruction(self) -> str:
        return str(self.manifest.get("instruction", ""))

    def __len__(self) -> int:
        return int(self.manifest["num_frames"])

    def __getitem__(self, index: int) -> Observation:
        return self.observation(index)

    def observation(self, index: int, cameras: Sequence[str] | None = None) -> Observation:
        n = len(self)
        if not -n <= index < n:
            raise IndexError(f"{self.root}: frame {index} out of range (session has {n} frames)")
        index %= n
        path = _frame_path(self.root, index)
        data = _load_npz(path)
        scale = self.manifest.get("depth_scale_m")
        frames = []
        for cam in cameras or self.cameras:
            keys = [f"{cam}.{k}" for k in ("rgb", "depth", "K", "T_world_cam")]
            missing = [k for k in keys if k not in data]
            if missing:
                raise SessionError(f"{path}: frame {index}: camera '{cam}' lacks {missing}")
            rgb, depth, K, T = (data[k] for k in keys)
            try:
                depth = depth_from_units(depth, scale, where=f"camera '{cam}'")
                frames.append(Frame(cam, rgb, depth, K, T))
            except ValueError as e:
                hint = " — declare it as the manifest.json field 'depth_scale_m'" if scale is None and "scale" in str(e) else ""
                raise SessionError(f"{path}: frame {index}: {e}{hint}") from None
        ts = float(data["timestamp"]) if "timestamp" in data else index / self.fps
        state = {}
        traj = self.trajectory
        if traj is not None and index < len(traj):
            state = {"ee_position": traj.position[index], "ee_quaternion": traj.quaternion[index],
                     "gripper_open": np.asarray(traj.gripper_open[index])}
        return Observation(tuple(frames), self.instruction, ts, state)

    def __iter__(self):
        return (self.observation(i) for i in range(len(self)))

    @property
    def trajectory(self) -> Trajectory | None:
        if not hasattr(self, "_trajectory"):
            path = self.root / "trajectory.npz"
            traj = None
            if path.exists():
                d = _load_npz(path)
                try:
                    traj = Trajectory(d["position"], d["quaternion"], d["gripper_open"].astype(bool))
                except (KeyError, ValueError) as e:
                    raise SessionError(f"{path}: {e}") from None
            self._trajectory = traj
        return self._trajectory

    def keyframe_after(self, frame: int) -> Keyframe | None:
        """The first annotated keyframe after `frame`: what a policy should predict there (at a
        keyframe's own frame the arm has reached it, and the next one is the target)."""
        return next((k.keyframe for k in self.keyframes() if k.frame > frame), None)

    def keyframes(self) -> list[AnnotatedKeyframe]:
        path = self.root / "keyframes.json"
        if not path.exists():
            return []
        try:
            d = json.loads(path.read_text())
            items = d["keyframes"]
        except (json.JSONDecodeError, KeyError, TypeError) as e:
            raise SessionError(f"{path}: expected {{\"keyframes\": [...]}} ({e})") from None
        return parse_keyframes(items, str(path))


def parse_keyframes(items, where: str) -> list[AnnotatedKeyframe]:
    """keyframes.json's "keyframes" list -> AnnotatedKeyframes; SessionError names the entry."""
    if not isinstance(items, list):
        raise SessionError(f"{where}: field 'keyframes' must be a list")
    out = []
    for i, item in enumerate(items):
        w = f"{where}: keyframes[{i}]"
        if not isinstance(item, dict) or not isinstance(item.get("frame"), int):
            raise SessionError(f"{w}: field 'frame' must be an integer")
        try:
            out.append(AnnotatedKeyframe(item["frame"], Keyframe.from_json(item, w), item.get("instruction")))
        except ValueError as e:
            raise SessionError(str(e)) from None
    return out


def is_session(path: str | os.PathLike) -> bool:
    return (Path(path) / "manifest.json").exists()


def find_sessions(paths: Iterable[str | os.PathLike]) -> list[Path]:
    """Each path that is a session, and the sessions directly inside each path that is not."""
    found: list[Path] = []
    for p in map(Path, paths):
        if is_session(p):
            found.append(p)
        elif p.is_dir():
            found += sorted(q for q in p.iterdir() if is_session(q))
    return found


class SessionWriter:
    """Writes a session folder frame by frame; the manifest is rewritten atomically after each frame,
    so a reader (or a crash) always sees a consistent session of the frames written so far."""

    def __init__(
        self,
        root: str | os.PathLike,
        cameras: Sequence[str],
        workspace: Workspace,
        fps: float,
        instruction: str = "",
        source: str = "",
        depth_scale_m: float | None = None,
        extra: dict[str, Any] | None = None,
    ):
        self.root = Path(root)
        if (self.root / "manifest.json").exists():
            raise FileExistsError(f"{self.root}: a session already exists here")
        self.cameras = list(cameras)
        self.depth_scale_m = depth_scale_m
        self.manifest = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "name": self.root.name,
            "cameras": self.cameras,
            "workspace": list(workspace.bounds),
            "fps": float(fps),
            "instruction": instruction,
            "source": source,
            "num_frames": 0,
            **({"depth_scale_m": depth_scale_m} if depth_scale_m else {}),
            **(extra or {}),
        }
        (self.root / "frames").mkdir(parents=True, exist_ok=True)
        atomic.write_json(self.root / "manifest.json", self.manifest)

    def append(self, observation: Observation) -> int:
        index = self.manifest["num_frames"]
        arrays: dict[str, np.ndarray] = {"timestamp": np.float64(observation.timestamp)}
        for cam in self.cameras:
            f = observation.frame(cam)
            depth = f.depth
            if self.depth_scale_m:
                d = np.where(f.valid, f.depth, 0) / self.depth_scale_m
                depth = np.clip(np.round(d), 0, 65535).astype(np.uint16)
            arrays.update({f"{cam}.rgb": f.rgb, f"{cam}.depth": depth, f"{cam}.K": f.K, f"{cam}.T_world_cam": f.T_world_cam})
        atomic.write_npz(_frame_path(self.root, index), arrays)
        self.manifest["num_frames"] = index + 1
        atomic.write_json(self.root / "manifest.json", self.manifest)
        return index

    def write_trajectory(self, trajectory: Trajectory) -> None:
        write_trajectory(self.root, trajectory)

    def write_keyframes(self, keyframes: Iterable[AnnotatedKeyframe]) -> None:
        write_keyframes(self.root, keyframes)


def write_trajectory(root: str | os.PathLike, trajectory: Trajectory) -> None:
    atomic.write_npz(Path(root) / "trajectory.npz", {
        "position": np.asarray(trajectory.position, np.float64),
        "quaternion": np.asarray(trajectory.quaternion, np.float64),
        "gripper_open": np.asarray(trajectory.gripper_open, bool),
    })


def write_keyframes(root: str | os.PathLike, keyframes: Iterable[AnnotatedKeyframe]) -> None:
    items = []
    for k in keyframes:
        item: dict[str, Any] = {"frame": int(k.frame), **k.keyframe.to_json()}
        if k.instruction:
            item["instruction"] = k.instruction
        items.append(item)
    atomic.write_json(Path(root) / "keyframes.json", {"keyframes": items})
