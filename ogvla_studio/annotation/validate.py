"""What part of a recording can be annotated: per-frame validity and a message per problem.

A recording is annotated from its end-effector trajectory; frames also need readable images for
the cloud and the views. Problems never stop annotation of the rest: a frame with a missing file,
a timestamp that goes backwards or a pose whose quaternion is not unit is marked invalid (no
suggestion lands there), and a depth scale that was never declared disables the 3D views only.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ogvla_model.session import Session, SessionError, _frame_path

QUATERNION_TOLERANCE = 1e-3  # |‖q‖ − 1| above this is a bad pose, not rounding


@dataclass
class RecordingReport:
    timestamps: np.ndarray  # (N,) seconds; NaN where unknown
    valid: np.ndarray  # (N,) bool: the frame's pose (and files) can be used
    problems: list[str] = field(default_factory=list)
    images_ok: bool = True  # False: frames cannot be fused (e.g. undeclared depth scale)

    @property
    def num_valid(self) -> int:
        return int(self.valid.sum())

    def summary(self) -> str:
        n = len(self.valid)
        head = f"{self.num_valid}/{n} frames usable"
        return head if not self.problems else head + "; " + "; ".join(self.problems)


def _ranges(indices: np.ndarray) -> str:
    """[3, 4, 5, 9] -> '3–5, 9' (for messages about many frames)."""
    out, idx = [], list(map(int, indices))
    while idx:
        a = b = idx.pop(0)
        while idx and idx[0] == b + 1:
            b = idx.pop(0)
        out.append(f"{a}" if a == b else f"{a}–{b}")
    return ", ".join(out[:8]) + (" …" if len(out) > 8 else "")


def _timestamp(path: Path, index: int, fps: float) -> float:
    """The frame's timestamp; NaN when its file is missing or unreadable."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return float(z["timestamp"]) if "timestamp" in z.files else index / fps
    except (OSError, ValueError, zipfile.BadZipFile, EOFError):
        return float("nan")


def check_recording(session: Session) -> RecordingReport:
    n = len(session)
    where = session.root
    ts = np.array([_timestamp(_frame_path(session.root, i), i, session.fps) for i in range(n)])
    valid = np.isfinite(ts)
    problems = []
    if (~valid).any():
        problems.append(f"{where}/frames: frame(s) {_ranges(np.flatnonzero(~valid))} missing or unreadable")
    # non-monotonic: a frame not later than the latest valid frame before it
    latest = np.maximum.accumulate(np.where(valid, ts, -np.inf))
    backwards = valid & (np.r_[False, ts[1:] <= latest[:-1]])
    if backwards.any():
        problems.append(f"{where}/frames: timestamps not increasing at frame(s) {_ranges(np.flatnonzero(backwards))}")
    valid &= ~backwards
    try:
        traj = session.trajectory
    except SessionError as e:
        traj, _ = None, problems.append(str(e))
    if traj is None:
        problems.append(f"{where}/trajectory.npz: no end-effector poses; keyframes must be placed by hand")
    else:
        m = min(len(traj), n)
        if len(traj) != n:
            problems.append(f"{where}/trajectory.npz: {len(traj)} poses for {n} frames")
            valid[m:] = False
        norms = np.linalg.norm(traj.quaternion[:m], axis=1)
        bad = np.flatnonzero(~np.isfinite(norms) | (np.abs(norms - 1) > QUATERNION_TOLERANCE)
                             | ~np.isfinite(traj.position[:m]).all(axis=1))
        if len(bad):
            problems.append(f"{where}/trajectory.npz: field 'quaternion' is not unit at frame(s) {_ranges(bad)} "
                            f"(norms {', '.join(f'{v:.3f}' for v in norms[bad[:3]])}{' …' if len(bad) > 3 else ''})")
            valid[bad] = False
    images_ok = True
    first = np.flatnonzero(valid)
    if len(first):
        try:
            session.observation(int(first[0]))
        except SessionError as e:
            images_ok = False
            problems.append(f"{e} — the cloud and views are off; the trajectory can still be annotated")
    return RecordingReport(ts, valid, problems, images_ok)
