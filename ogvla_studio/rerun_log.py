"""Headless Rerun logging of eval runs and single predictions (`.rrd` files with a default blueprint).

Entity tree:
    world/cloud                       fused point cloud (downsampled)
    world/cameras/<cam>               pinhole frustum + posed image
    world/keyframe/{predicted,expert} gripper frames (axes) at the poses
    views/<view>/{input,annotated}    the orthographic input and the annotated/generated image,
                                      with the decoded point's reprojection and the view's own peak
    metrics/{success,position_error_cm,rotation_error_deg}
    log                               text log
Timelines: `episode` (sequence) and `step` (simulator control steps).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

MAX_POINTS = 60_000


def blueprint(view_names: list[str]) -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="/world", name="scene"),
            rrb.Vertical(
                rrb.Grid(*[rrb.Spatial2DView(origin=f"/views/{v}/input", name=f"{v} input") for v in view_names],
                         *[rrb.Spatial2DView(origin=f"/views/{v}/annotated", name=f"{v} annotated") for v in view_names],
                         grid_columns=len(view_names)),
                rrb.Horizontal(rrb.TimeSeriesView(origin="/metrics", name="metrics"), rrb.TextLogView(origin="/log", name="log")),
                row_shares=[3, 1],
            ),
            column_shares=[1, 1],
        ),
        collapse_panels=True,
    )


def _axes(rec: rr.RecordingStream, path: str, matrix: np.ndarray, length: float = 0.08) -> None:
    rec.log(path, rr.Transform3D(translation=matrix[:3, 3], mat3x3=matrix[:3, :3]))
    rec.log(f"{path}/axes", rr.Arrows3D(vectors=np.eye(3) * length, colors=[(255, 0, 0), (0, 255, 0), (0, 0, 255)]))


class RerunLogger:
    """Implements `ogvla_model.eval.EvalLogger`, writing one `.rrd` file."""

    def __init__(self, path: str | Path, view_names=("front", "top", "left", "right"), application_id: str = "ogvla-eval"):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream(application_id)
        self.rec.save(str(self.path), default_blueprint=blueprint(list(view_names)))
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self.episode = -1

    def log_text(self, text: str, level: str = "INFO") -> None:
        self.rec.log("log", rr.TextLog(text, level=level))

    def episode_start(self, result) -> None:
        self.episode += 1
        self.rec.set_time("episode", sequence=self.episode)
        self.rec.set_time("step", sequence=0)
        self.log_text(f"episode {result.episode} (seed {result.seed}, {result.split}): {result.instruction}")

    def prediction(self, result, index, observation, prediction, expert) -> None:
        self.rec.set_time("step", sequence=int(observation.timestamp * 1000))
        log_prediction(self.rec, observation, prediction, expert)
        err = np.linalg.norm(prediction.keyframe.position - expert.position) * 100
        self.log_text(f"keyframe {index}: predicted {np.round(prediction.keyframe.position, 3).tolist()}, "
                      f"expert {np.round(expert.position, 3).tolist()} ({err:.2f} cm); odd views {prediction.decoded.odd_views}")

    def episode_end(self, result) -> None:
        self.rec.set_time("episode", sequence=self.episode)
        self.rec.log("metrics/success", rr.Scalars(float(result.success)))
        if result.position_errors:
            self.rec.log("metrics/position_error_cm", rr.Scalars(float(np.mean(result.position_errors)) * 100))
            self.rec.log("metrics/rotation_error_deg", rr.Scalars(float(np.mean(result.rotation_errors_deg))))
        self.log_text(f"episode {result.episode}: {result.reason}", "INFO" if result.success else "WARN")

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()


def log_prediction(rec: rr.RecordingStream, observation, prediction, expert=None) -> None:
    """One observation and one prediction: cloud, cameras, views, annotated images, poses."""
    cloud = prediction.cloud
    if cloud is not None and len(cloud):
        keep = np.linspace(0, len(cloud) - 1, min(len(cloud), MAX_POINTS)).astype(np.int64)
        rec.log("world/cloud", rr.Points3D(cloud.points[keep], colors=cloud.colors[keep], radii=0.003))
    for f in observation.frames:
        path = f"world/cameras/{f.name}"
        rec.log(path, rr.Transform3D(translation=f.T_world_cam[:3, 3], mat3x3=f.T_world_cam[:3, :3]))
        h, w = f.shape
        rec.log(path, rr.Pinhole(image_from_camera=f.K, resolution=[w, h], camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.1))
        rec.log(path, rr.Image(f.rgb))
    decoded = prediction.decoded
    for i, cam in enumerate(prediction.views.cameras):
        rec.log(f"views/{cam.name}/input", rr.Image(prediction.views.rgb[i]))
        rec.log(f"views/{cam.name}/annotated", rr.Image(prediction.images[i]))
        v = decoded.views[i]
        rec.log(f"views/{cam.name}/annotated/points", rr.Points2D(
            [v.reprojection, v.translation_peak, v.rotation_peak], colors=[(0, 128, 255), (255, 255, 255), (255, 0, 255)],
            radii=2.0, labels=["decoded", "peak", f"rot {v.rotation_deg:.0f}°"]))
    _axes(rec, "world/keyframe/predicted", prediction.keyframe.matrix)
    if expert is not None:
        _axes(rec, "world/keyframe/expert", expert.matrix, 0.05)
