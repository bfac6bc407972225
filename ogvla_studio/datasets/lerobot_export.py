"""`export --format lerobot`: a LeRobot v3 dataset, written with pyarrow and PyAV (the `lerobot`
package pins versions that conflict with rerun-sdk), one episode per session:

    meta/info.json, meta/stats.json, meta/tasks.parquet, meta/episodes/chunk-000/file-000.parquet
    data/chunk-000/file-000.parquet      every frame of every episode
    videos/observation.images.<cam>/chunk-000/file-<episode>.mp4   H.264, no B-frames

Per frame: `observation.state` and `action` are [x, y, z, qx, qy, qz, qw, gripper_open] (the end
effector now, and the annotated keyframe it is heading to: OG-VLA's action), `is_keyframe` marks
annotated frames. Frames a recording check marks invalid are left out.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import Sequence

import av
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from tqdm import tqdm

from ogvla_model import atomic
from ogvla_model.session import Session

from ..annotation.validate import check_recording

CODEBASE_VERSION = "v3.0"
STATE_NAMES = ["x", "y", "z", "qx", "qy", "qz", "qw", "gripper_open"]


def _encode_video(path: Path, frames: np.ndarray, fps: float) -> None:
    """(N, H, W, 3) uint8 -> H.264 mp4, every frame's timestamp exactly index / fps."""
    path.parent.mkdir(parents=True, exist_ok=True)
    h, w = frames.shape[1:3]
    with av.open(str(path), "w") as out:
        stream = out.add_stream("libx264", rate=int(round(fps)), options={"bf": "0", "crf": "18", "g": "30"})
        stream.width, stream.height, stream.pix_fmt = w + w % 2, h + h % 2, "yuv420p"
        for img in frames:
            if w % 2 or h % 2:  # yuv420p needs even sizes
                img = np.pad(img, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
            out.mux(stream.encode(av.VideoFrame.from_ndarray(img, format="rgb24")))
        out.mux(stream.encode())


def _stats(x: np.ndarray) -> dict:
    x = x.reshape(len(x), -1).astype(np.float64)
    return {"min": x.min(0).tolist(), "max": x.max(0).tolist(), "mean": x.mean(0).tolist(), "std": x.std(0).tolist(),
            "count": [len(x)]}


def _image_stats(frames: list[np.ndarray]) -> dict:
    x = np.concatenate([f.reshape(-1, 3) for f in frames]).astype(np.float64) / 255
    per = lambda v: [[[float(c)]] for c in v]  # LeRobot's (C, 1, 1) layout
    return {"min": per(x.min(0)), "max": per(x.max(0)), "mean": per(x.mean(0)), "std": per(x.std(0)), "count": [len(frames)]}


def export_lerobot(sessions: Sequence[str | Path], out: str | Path, robot_type: str = "panda", progress: bool = True) -> dict:
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise FileExistsError(f"{out}: exists and is not empty; choose a new folder")
    loaded = [Session(p) for p in sessions]
    if not loaded:
        raise ValueError("no sessions to export")
    cams, fps = loaded[0].cameras, loaded[0].fps
    for s in loaded[1:]:
        if s.cameras != cams or s.fps != fps:
            raise ValueError(f"{s.root}: cameras {s.cameras} at {s.fps} fps differ from {loaded[0].root}'s {cams} at {fps} fps")
    # build in a temp folder beside `out`, then rename: a failed export leaves nothing half-written
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}."))
    try:
        summary = _write(loaded, tmp, cams, fps, robot_type, progress)
        if out.exists():
            out.rmdir()
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {"out": str(out), **summary}


def _write(sessions: list[Session], root: Path, cams: list[str], fps: float, robot_type: str, progress: bool) -> dict:
    tasks: dict[str, int] = {}
    data_cols: dict[str, list] = {k: [] for k in ("observation.state", "action", "is_keyframe", "timestamp", "frame_index",
                                                  "episode_index", "index", "task_index")}
    episodes, image_samples = [], {c: [] for c in cams}
    shapes: dict[str, tuple] = {}
    index = 0
    total = sum(len(s) for s in sessions)
    bar = tqdm(total=total, desc="export lerobot", unit="frame", disable=not progress)
    for ep, s in enumerate(sessions):
        report = check_recording(s)
        traj = s.trajectory
        if traj is None:
            raise ValueError(f"{s.root}: no trajectory.npz; LeRobot needs the end-effector state per frame")
        if not report.images_ok:
            raise ValueError(f"{s.root}: frames cannot be read ({report.problems[-1]})")
        kfs = s.keyframes()
        if not kfs:
            raise ValueError(f"{s.root}: no annotated keyframes (annotate it first: ogvla-studio annotate {s.root})")
        task = kfs[0].instruction or s.instruction
        task_index = tasks.setdefault(task, len(tasks))
        frames = np.flatnonzero(report.valid)
        n = len(frames)
        kf_frames = np.array([k.frame for k in kfs])
        kf_vec = np.array([[*k.keyframe.position, *k.keyframe.quaternion, float(k.keyframe.gripper_open)] for k in kfs])
        # the next keyframe after each frame (at a keyframe the arm is there: the one after is next)
        heading = np.minimum(np.searchsorted(kf_frames, frames, side="right"), len(kfs) - 1)
        state = np.concatenate([traj.position[frames], traj.quaternion[frames], traj.gripper_open[frames, None]], 1)
        videos = {c: [] for c in cams}
        for f in frames:
            obs = s.observation(int(f))
            for c in cams:
                videos[c].append(obs.frame(c).rgb)
            bar.update(1)
        bar.update(len(s) - n)
        video_cols = {}
        for c in cams:
            key = f"observation.images.{c}"
            stack = np.stack(videos[c])
            shapes[key] = stack.shape[1:]
            _encode_video(root / "videos" / key / "chunk-000" / f"file-{ep:03d}.mp4", stack, fps)
            image_samples[c] += videos[c][:: max(1, n // 10)]
            video_cols.update({f"videos/{key}/chunk_index": 0, f"videos/{key}/file_index": ep,
                               f"videos/{key}/from_timestamp": 0.0, f"videos/{key}/to_timestamp": n / fps})
        data_cols["observation.state"] += state.astype(np.float32).tolist()
        data_cols["action"] += kf_vec[heading].astype(np.float32).tolist()
        data_cols["is_keyframe"] += np.isin(frames, kf_frames).astype(float).tolist()
        data_cols["timestamp"] += (np.arange(n) / fps).astype(np.float32).tolist()
        data_cols["frame_index"] += list(range(n))
        data_cols["episode_index"] += [ep] * n
        data_cols["index"] += list(range(index, index + n))
        data_cols["task_index"] += [task_index] * n
        episodes.append({"episode_index": ep, "tasks": [task], "length": n, "dataset_from_index": index,
                         "dataset_to_index": index + n, "data/chunk_index": 0, "data/file_index": 0, **video_cols,
                         "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0,
                         "ogvla/session": s.name, "ogvla/source_frames": frames.tolist()})
        index += n
    bar.close()

    vec = pa.list_(pa.float32(), len(STATE_NAMES))
    data = pa.table({
        "observation.state": pa.array(data_cols["observation.state"], vec),
        "action": pa.array(data_cols["action"], vec),
        "is_keyframe": pa.array(data_cols["is_keyframe"], pa.float32()),  # 0/1: rerun loads neither bool nor int features
        "timestamp": pa.array(data_cols["timestamp"], pa.float32()),
        **{k: pa.array(data_cols[k], pa.int64()) for k in ("frame_index", "episode_index", "index", "task_index")},
    })
    (root / "data/chunk-000").mkdir(parents=True)
    pq.write_table(data, root / "data/chunk-000/file-000.parquet")
    (root / "meta/episodes/chunk-000").mkdir(parents=True)
    pq.write_table(pa.Table.from_pylist(episodes), root / "meta/episodes/chunk-000/file-000.parquet")
    pq.write_table(pa.table({"task_index": pa.array(list(tasks.values()), pa.int64()),
                             "task": pa.array(list(tasks), pa.string())}), root / "meta/tasks.parquet")

    features = {f"observation.images.{c}": {
        "dtype": "video", "shape": list(shapes[f"observation.images.{c}"]), "names": ["height", "width", "channels"],
        "info": {"video.fps": fps, "video.height": shapes[f"observation.images.{c}"][0],
                 "video.width": shapes[f"observation.images.{c}"][1], "video.channels": 3, "video.codec": "h264",
                 "video.pix_fmt": "yuv420p", "video.is_depth_map": False, "has_audio": False}} for c in cams}
    features.update({
        "observation.state": {"dtype": "float32", "shape": [len(STATE_NAMES)], "names": STATE_NAMES},
        "action": {"dtype": "float32", "shape": [len(STATE_NAMES)], "names": STATE_NAMES},
        "is_keyframe": {"dtype": "float32", "shape": [1], "names": None},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        **{k: {"dtype": "int64", "shape": [1], "names": None} for k in ("frame_index", "episode_index", "index", "task_index")},
    })
    info = {"codebase_version": CODEBASE_VERSION, "robot_type": robot_type, "total_episodes": len(episodes),
            "total_frames": index, "total_tasks": len(tasks), "chunks_size": 1000, "data_files_size_in_mb": 100,
            "video_files_size_in_mb": 500, "fps": fps, "splits": {"train": f"0:{len(episodes)}"},
            "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
            "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4", "features": features}
    atomic.write_json(root / "meta/info.json", info)
    stats = {"observation.state": _stats(np.array(data_cols["observation.state"])),
             "action": _stats(np.array(data_cols["action"])),
             **{f"observation.images.{c}": _image_stats(image_samples[c]) for c in cams}}
    atomic.write_json(root / "meta/stats.json", stats)
    return {"episodes": len(episodes), "frames": index, "tasks": list(tasks)}
