"""Suggested keyframes from a demonstration's trajectory: PerAct's heuristic (a keyframe where the
gripper state changes, where the arm comes to rest, and at the last frame), read on end-effector
poses with timestamps.

A demonstrator stops at each keyframe: a rest is a run of frames reached by motion slower than
`speed` (m/s) and `angular_speed` (rad/s), at least `min_rest` frames long, and its keyframe is the
rest's last frame, the pose the arm settled on before moving on. A gripper change followed by a
rest within `gripper_wait` seconds belongs to that rest (the hand closes, then the arm moves on);
any other change is a keyframe of its own. The rest the recording starts in is the start pose.
A rest the arm creeps on from, less than `same_place` metres and degrees, to the next rest (with
no gripper change between) is one stop, kept at its later end.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ogvla_model.session import Trajectory


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[(first, last)] of each run of True."""
    edges = np.diff(np.r_[0, mask.astype(np.int8), 0])
    return list(zip(np.flatnonzero(edges == 1).tolist(), (np.flatnonzero(edges == -1) - 1).tolist()))


def suggest_keyframes(trajectory: Trajectory, timestamps: np.ndarray, valid: np.ndarray | None = None,
                      speed: float = 0.012, angular_speed: float = 0.06, min_rest: int = 4,
                      gripper_wait: float = 2.0, same_place: tuple[float, float] = (0.02, 5.0)) -> list[int]:
    """Frame indices, ascending. Invalid frames are never suggested and split rests."""
    n = min(len(trajectory), len(timestamps), len(trajectory) if valid is None else len(valid))
    valid = np.ones(n, bool) if valid is None else np.asarray(valid, bool)[:n]
    t = np.asarray(timestamps, np.float64)[:n]
    if n < 2 or valid.sum() < 2:
        return []
    position, gripper = trajectory.position[:n], trajectory.gripper_open[:n]
    q = trajectory.quaternion[:n] / np.linalg.norm(trajectory.quaternion[:n], axis=1, keepdims=True).clip(1e-9)
    dt = np.diff(t)
    ok = valid[1:] & valid[:-1] & (dt > 0)
    dt = np.where(ok, dt, 1.0)
    v = np.linalg.norm(np.diff(position, axis=0), axis=1) / dt
    w = (Rotation.from_quat(q[1:]).inv() * Rotation.from_quat(q[:-1])).magnitude() / dt
    slow = ok & (v < speed) & (w < angular_speed)  # the motion from frame i to i + 1
    at_rest = np.r_[slow[0], slow] & valid  # reached by slow motion (frame 0: leaves slowly)
    rests = [(a, b) for a, b in _runs(at_rest) if b - a + 1 >= min_rest and a > 0]
    changes = np.flatnonzero(ok & (gripper[1:] != gripper[:-1])) + 1
    rot = Rotation.from_quat(q)
    merged: list[tuple[int, int]] = []
    for a, b in rests:
        if merged:
            pa, pb = merged[-1]
            near = (np.linalg.norm(position[b] - position[pb]) < same_place[0]
                    and np.degrees((rot[pb].inv() * rot[b]).magnitude()) < same_place[1])
            if near and not ((changes > pb) & (changes <= b)).any():
                merged[-1] = (pa, b)
                continue
        merged.append((a, b))
    rests = merged
    picks = {b for _, b in rests}
    for c in changes.tolist():
        after = [(a, b) for a, b in rests if b >= c]
        if not after or t[after[0][0]] - t[c] > gripper_wait:
            picks.add(c)
    picks.add(int(np.flatnonzero(valid)[-1]))
    out: list[int] = []  # picks closer than `min_rest` frames are one event: keep the later
    for f in sorted(picks):
        if out and f - out[-1] < min_rest:
            out[-1] = f
        else:
            out.append(f)
    return out
