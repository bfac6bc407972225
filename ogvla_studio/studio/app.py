"""The studio: a viser app to inspect scenes, live frames and predictions.

    ogvla-studio studio [--session DIR] [--policy oracle] [--host 127.0.0.1] [--port 8080]

The app holds one current observation (a session frame, the simulator, or the newest pushed
frame), shows its fused cloud, cameras and four orthographic views, and runs the chosen policy off
the UI thread. Callbacks only call `ogvla_model` stages and update handles; every error becomes a
browser notification and a log line, and the server keeps running.
"""

from __future__ import annotations

import logging
import threading
import time
import traceback
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Callable

import numpy as np
import viser
from scipy.spatial.transform import Rotation

from ogvla_model.cloud import PointCloud, Workspace, fuse
from ogvla_model.codec import IMAGE_MODES, CodecSpec
from ogvla_model.frame import Observation
from ogvla_model.keyframe import Keyframe
from ogvla_model.ortho import canonical_views
from ogvla_model.policy import OraclePolicy, Prediction
from ogvla_model.render import OrthoViews, render_views
from ogvla_model.session import Session, SessionWriter, find_sessions

from ..policies import is_remote, learned_policy
from . import drawing
from .annotate import AnnotatePanel

log = logging.getLogger("ogvla.studio")
MAX_POINTS = 300_000
VIEW_RESOLUTION = 224


def inside(root: Path, name: str, what: str) -> Path:
    """`name` typed in a browser, resolved; it must lie inside `root` (and not be the root)."""
    path = (root / name).resolve()
    if not path.is_relative_to(root) or path == root:
        raise ValueError(f"{name!r} is not a {what} inside {root}")
    return path


class Studio:
    def __init__(self, sessions_root: str | Path = "sessions", session: str | Path | None = None,
                 host: str = "127.0.0.1", port: int = 8080, push_port: int | None = None, policy: str = "oracle",
                 checkpoints_root: str | Path = "checkpoints"):
        self.root = Path(sessions_root).resolve()
        self.checkpoints_root = Path(checkpoints_root).resolve()
        # 'demo', a URL or a folder given on the command line is trusted; a folder typed in the browser is not
        self.cli_checkpoint = None if policy in ("oracle", "demo") or is_remote(policy) else str(policy)
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.server.scene.set_up_direction("+z")
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="predict")
        self._lock = threading.RLock()
        self.busy = False
        self.session: Session | None = None
        self.frame_index = 0
        self.observation: Observation | None = None
        self.workspace: Workspace | None = None
        self.cloud: PointCloud | None = None
        self.views: OrthoViews | None = None
        self.truth: Keyframe | None = None
        self.prediction: Prediction | None = None
        self.errors: list[str] = []
        self.sim = None  # (SimSource, expert) once the simulator tab is used
        self.live_writer: SessionWriter | None = None
        self.pushed = 0
        self._prediction_handles: list = []
        self._truth_handles: list = []
        self._build_gui()
        self.push = None
        if push_port is not None:
            from .live import PushReceiver

            self.push = PushReceiver(host, push_port, self.receive_push)
            self.gui_push_info.content = f"Push frames to `{self.push.url}` (see `ogvla_studio.connect`)."
        if policy == "demo" or is_remote(policy):
            self.gui_policy.value = "demo" if policy == "demo" else "remote"
            self.gui_remote.value = policy if is_remote(policy) else ""
        elif self.cli_checkpoint:
            self.gui_policy.value, self.gui_checkpoint.value = "checkpoint", self.cli_checkpoint
        if session is not None:
            self.guarded("open session", lambda: self.load_session(session))

    # --- errors ------------------------------------------------------------------------
    def notify(self, title: str, body: str, error: bool = False) -> None:
        for client in list(self.server.get_clients().values()):
            try:
                client.add_notification(title, body, color="red" if error else "blue", auto_close_seconds=None if error else 4.0)
            except Exception:  # a client that is going away must not stop the others' notice
                log.debug("could not notify client %s", client.client_id, exc_info=True)

    def fail(self, what: str, message: str) -> None:
        self.errors.append(f"{what}: {message}")
        self.notify(f"Could not {what}", message, error=True)

    def guarded(self, what: str, fn: Callable[[], object]):
        """Run `fn`; an exception becomes a notification and a log line, never a dead server.
        Returns fn's result, or None after an error."""
        try:
            return fn()
        except Exception as e:  # the studio must outlive any bad input or policy
            log.error("%s failed: %s\n%s", what, e, traceback.format_exc())
            self.fail(what, f"{type(e).__name__}: {e}")
            return None

    # --- GUI ---------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.server.gui
        tabs = gui.add_tab_group()
        with tabs.add_tab("Scene", viser.Icon.CUBE):
            self.gui_session = gui.add_dropdown("Session", options=[p.name for p in find_sessions([self.root])] or ["(none)"])
            self.gui_frame = gui.add_slider("Frame", min=0, max=1, step=1, initial_value=0)
            self.gui_play = gui.add_checkbox("Play", initial_value=False)
            self.gui_info = gui.add_markdown("No scene loaded.")
            self.gui_show_cams = gui.add_checkbox("Camera frustums", initial_value=True)
            self.gui_point_size = gui.add_slider("Point size (mm)", min=1, max=10, step=0.5, initial_value=3)
        with tabs.add_tab("Predict", viser.Icon.WAND):
            self.gui_policy = gui.add_dropdown("Policy", options=["oracle", "demo", "checkpoint", "remote"], initial_value="oracle")
            self.gui_checkpoint = gui.add_text("Checkpoint (under checkpoints/)", initial_value="")
            self.gui_remote = gui.add_text("Model server URL (remote)", initial_value="http://127.0.0.1:7860")
            self.gui_instruction = gui.add_text("Instruction", initial_value="")
            self.gui_predict = gui.add_button("Predict", icon=viser.Icon.PLAYER_PLAY)
            self.gui_progress = gui.add_progress_bar(0.0, visible=False, animated=True)
            with gui.add_folder("Debug switches", expand_by_default=False):
                self.gui_combine = gui.add_dropdown("3D decoding", options=["product", "mean"], initial_value="product")
                self.gui_eps = gui.add_number("epsilon", initial_value=1e-3, min=0.0, max=1.0, step=1e-4)
                self.gui_mode = gui.add_dropdown("Image mode", options=list(IMAGE_MODES), initial_value="reconstruction")
                self.gui_noise = gui.add_slider("Oracle image noise (/255)", min=0, max=60, step=1, initial_value=0)
                self.gui_steps = gui.add_slider("Diffusion steps", min=1, max=200, step=1, initial_value=100)
                self.gui_guidance = gui.add_slider("Guidance scale", min=1.0, max=15.0, step=0.5, initial_value=7.0)
                self.gui_volume = gui.add_checkbox("Show 3D score volume", initial_value=False)
            self.gui_result = gui.add_markdown("Press *Predict*.")
        with tabs.add_tab("Live", viser.Icon.ROBOT):
            from ogvla_model.sim.tasks import TASKS

            self.gui_task = gui.add_dropdown("Task", options=sorted(TASKS), initial_value="pickup")
            self.gui_seed = gui.add_number("Seed", initial_value=100_000, step=1)
            self.gui_reset = gui.add_button("Reset simulator")
            self.gui_step = gui.add_button("Step (10 control steps)")
            self.gui_execute = gui.add_button("Execute prediction")
            self.gui_record = gui.add_checkbox("Record live frames", initial_value=False)
            self.gui_push_info = gui.add_markdown("Push receiver off (start with --push-port).")
        with tabs.add_tab("Annotate", viser.Icon.PENCIL):
            self.annotate = AnnotatePanel(self, gui)
        with gui.add_folder("Views", expand_by_default=True):
            blank = np.zeros((2 * VIEW_RESOLUTION + 6, 2 * VIEW_RESOLUTION + 6, 3), np.uint8)
            self.gui_views = gui.add_image(blank, label="orthographic inputs (front top / left right)", format="png")
            self.gui_generated = gui.add_image(blank, label="annotated: blue = decoded point, white = view peak, magenta = rotation peak", format="png")
            self.gui_heat = gui.add_image(blank, label="heatmaps: red translation, green rotation", format="png")
            self.gui_diag = gui.add_markdown("")

        self.gui_session.on_update(lambda _: self.guarded("open session", lambda: self.open_session_by_name(self.gui_session.value)))
        # a browser's move only: show_frame sets the slider itself, which must not render the frame again
        self.gui_frame.on_update(lambda e: self.guarded("show frame", lambda: self.show_frame(int(self.gui_frame.value)))
                                 if e.client is not None else None)
        self.gui_predict.on_click(lambda _: self.request_predict())
        self.gui_reset.on_click(lambda _: self.guarded("reset the simulator", self.sim_reset))
        self.gui_step.on_click(lambda _: self.guarded("step the simulator", self.sim_step))
        self.gui_execute.on_click(lambda _: self.guarded("execute the prediction", self.sim_execute))
        self.gui_show_cams.on_update(lambda _: self.guarded("show cameras", self._draw_cameras))
        self.gui_point_size.on_update(lambda _: self.guarded("redraw", self._draw_cloud))
        self.gui_play.on_update(lambda _: self._start_playback() if self.gui_play.value else None)

    # --- sources -----------------------------------------------------------------------
    def open_session_by_name(self, name: str) -> None:
        """A session chosen in the browser: a name that must resolve inside the sessions root."""
        path = inside(self.root, name, "session")
        if self.session is None or self.session.root.resolve() != path:
            self.load_session(path)

    def load_session(self, path: str | Path) -> None:
        path = Path(path).resolve()
        session = Session(path)
        if len(session) == 0:
            raise ValueError(f"{path}: the session has no frames")
        with self._lock:
            self.session = session
            self.workspace = session.workspace
            if path.parent == self.root and path.name in self.gui_session.options and self.gui_session.value != path.name:
                self.gui_session.value = path.name
            self.gui_frame.max = max(len(session) - 1, 1)
            self.gui_instruction.value = session.instruction
        self.annotate.attach(session)
        usable = np.flatnonzero(self.annotate.report.valid)
        if self.annotate.report.images_ok and len(usable):
            self.show_frame(int(usable[0]))

    def show_frame(self, index: int) -> None:
        if self.session is None:
            raise ValueError("no session is open")
        obs = self.session.observation(index)
        truth = self.session.keyframe_after(index)
        with self._lock:
            self.frame_index = index
            if int(self.gui_frame.value) != index:
                self.gui_frame.value = index
        self.show_observation(obs, self.session.workspace, truth,
                              f"**{self.session.name}** frame {index}/{len(self.session) - 1}")
        self.annotate.on_frame(index)

    def show_observation(self, obs: Observation, workspace: Workspace, truth: Keyframe | None, title: str) -> None:
        """Fuse, render and send: the cloud, the cameras, the workspace and the four views."""
        cloud = fuse(obs.frames, workspace)
        views = render_views(cloud, canonical_views(workspace, resolution=VIEW_RESOLUTION))
        with self._lock:
            self.observation, self.workspace, self.cloud, self.views, self.truth = obs, workspace, cloud, views, truth
            self.prediction = None
            with self.server.atomic():
                self._draw_cloud()
                self._draw_cameras()
                self._draw_workspace()
                self._draw_truth()
                self.gui_views.image = drawing.grid(list(views.rgb))
                for handle in self._prediction_handles:
                    handle.remove()
                self._prediction_handles = []
            cov = ", ".join(f"{k} {v:.0%}" for k, v in views.coverage.items())
            gt = f"; ground truth {np.round(truth.position, 3).tolist()} ({'open' if truth.gripper_open else 'closed'})" if truth else ""
            self.gui_info.content = f"{title}  \n{len(cloud):,} points; coverage {cov}{gt}  \n*{obs.instruction}*"
            if obs.instruction:
                self.gui_instruction.value = obs.instruction
        self.server.flush()

    def _draw_cloud(self) -> None:
        if self.cloud is None:
            return
        pts, cols = self.cloud.points, self.cloud.colors
        if len(pts) > MAX_POINTS:  # software WebGL stays interactive up to ~300k points
            keep = np.linspace(0, len(pts) - 1, MAX_POINTS).astype(np.int64)
            pts, cols = pts[keep], cols[keep]
        self.cloud_handle = self.server.scene.add_point_cloud(
            "world/cloud", pts, cols, point_size=float(self.gui_point_size.value) / 1000, point_shape="square", precision="float32")

    def _draw_cameras(self) -> None:
        if self.observation is None:
            return
        for f in self.observation.frames:
            h, w = f.shape
            fov = 2 * np.arctan2(h / 2, f.K[1, 1])
            self.server.scene.add_camera_frustum(
                f"world/cameras/{f.name}", fov=fov, aspect=w / h, scale=0.08, image=f.rgb, format="jpeg",
                wxyz=drawing.wxyz(Rotation.from_matrix(f.T_world_cam[:3, :3])), position=f.T_world_cam[:3, 3], visible=bool(self.gui_show_cams.value))

    def _draw_workspace(self) -> None:
        ws = self.workspace
        eye = ws.center + ws.side * np.array([1.3, 0.9, 0.8])
        self.server.initial_camera.position, self.server.initial_camera.look_at = eye, ws.center
        self.server.initial_camera.up = (0.0, 0.0, 1.0)
        self.server.scene.add_line_segments("world/workspace", drawing.box_edges(ws), colors=(255, 200, 0), thickness=2.0, thickness_units="screen")
        self.server.scene.add_frame("world/axes", axes_length=0.15, axes_radius=0.004)
        for cam in canonical_views(ws, resolution=VIEW_RESOLUTION):
            T = cam.T_world_cam
            self.server.scene.add_camera_frustum(
                f"world/views/{cam.name}", fov=0.3, aspect=1.0, scale=0.06, color=(255, 120, 0),
                wxyz=drawing.wxyz(Rotation.from_matrix(T[:3, :3])), position=T[:3, 3])
            self.server.scene.add_label(f"world/views/{cam.name}/label", cam.name)

    def _draw_truth(self) -> None:
        for handle in self._truth_handles:
            handle.remove()
        self._truth_handles = self._draw_gripper("world/truth", self.truth, (80, 200, 255)) if self.truth else []

    def _draw_gripper(self, name: str, kf: Keyframe, colour) -> list:
        mesh = self.server.scene.add_mesh_trimesh(name, drawing.gripper_mesh(kf.gripper_open, colour),
                                                  wxyz=drawing.wxyz(kf.rotation), position=kf.position)
        self.server.scene.add_frame(f"{name}/axes", axes_length=0.05, axes_radius=0.002)
        return [mesh]  # removing the mesh removes its axes too

    def _start_playback(self) -> None:
        def run():
            while self.gui_play.value and self.session is not None:
                t0 = time.perf_counter()
                nxt = (self.frame_index + 1) % len(self.session)
                if not self.guarded("play", lambda: self.show_frame(nxt) or True):
                    self.gui_play.value = False
                    break
                time.sleep(max(0.0, 1.0 / self.session.fps - (time.perf_counter() - t0)))

        threading.Thread(target=run, daemon=True, name="playback").start()

    # --- prediction --------------------------------------------------------------------
    def codec_spec(self) -> CodecSpec:
        return CodecSpec(mode=self.gui_mode.value, combine=self.gui_combine.value, eps=float(self.gui_eps.value))

    def make_policy(self):
        name = self.gui_policy.value
        if name in ("checkpoint", "demo", "remote"):
            return self._learned_policy(name)
        if name != "oracle":
            raise ValueError(f"unknown policy {name!r}")
        truth = self.truth  # the session's next keyframe, or the simulator expert's
        if truth is None:
            raise ValueError("the oracle needs a ground-truth keyframe: this frame has none after it")
        return OraclePolicy(lambda: truth, self.workspace, self.codec_spec(), VIEW_RESOLUTION,
                            noise=float(self.gui_noise.value) / 255)

    def _learned_policy(self, kind: str):
        """The demo checkpoint, a checkpoint folder, or a model server; loaded once and cached."""
        if kind == "demo":
            name = "demo"
        elif kind == "remote":
            name = self.gui_remote.value.strip()
            if not is_remote(name):
                raise ValueError(f"the model server URL must start with http:// or https://, got {name!r}")
        else:
            name = self.gui_checkpoint.value.strip()
            if not name:
                raise ValueError("type the checkpoint folder first")
            if name != self.cli_checkpoint:  # typed in a browser: it must stay inside the checkpoints root
                path = inside(self.checkpoints_root, name, "checkpoint")
                if not path.is_dir():
                    raise ValueError(f"{name!r} is not a checkpoint folder inside {self.checkpoints_root}")
                name = str(path)
        cached = getattr(self, "_learned", None)
        if cached is None or cached[0] != name:
            self.notify("Loading", f"policy {name}")
            cached = (name, learned_policy(name))
            self._learned = cached
        policy = cached[1]
        spec = self.codec_spec()
        policy.workspace = self.workspace
        if kind == "remote":
            policy.combine, policy.eps = spec.combine, spec.eps
        else:
            policy.steps, policy.guidance = int(self.gui_steps.value), float(self.gui_guidance.value)
            policy.spec = CodecSpec(mode=policy.cfg.codec_mode, combine=spec.combine, eps=spec.eps)
        return policy

    def request_predict(self) -> Future | None:
        """Start a prediction off the UI thread; a click while one runs is ignored (no queue)."""
        with self._lock:
            if self.busy:
                return None
            if self.observation is None:
                self.fail("predict", "load a session or live frames first")
                return None
            self.busy = True
            self.gui_predict.disabled = True
            self.gui_progress.visible = True
            self.gui_progress.value = 10.0
            obs = replace(self.observation, instruction=self.gui_instruction.value)
        return self._worker.submit(self._predict_job, obs)

    def _predict_job(self, obs: Observation) -> Prediction | None:
        try:
            policy = self.guarded("build the policy", self.make_policy)
            if policy is None:
                return None
            self.gui_progress.value = 40.0
            pred = self.guarded("predict", lambda: policy.predict(obs))
            if pred is not None:
                self.gui_progress.value = 80.0
                self.guarded("show the prediction", lambda: self.show_prediction(pred))
            return pred
        finally:
            with self._lock:
                self.busy = False
                self.gui_predict.disabled = False
                self.gui_progress.visible = False

    def show_prediction(self, pred: Prediction) -> None:
        d = pred.decoded
        with self._lock:
            self.prediction = pred
            scale = pred.images.shape[1] / 224
            annotated = [drawing.annotate(img, v, scale) for img, v in zip(pred.images, d.views)]
            heat = [drawing.annotate(drawing.heat_image(h), v, scale) for h, v in zip(d.heatmaps, d.views)]
            with self.server.atomic():
                self.gui_generated.image = drawing.grid(annotated)
                self.gui_heat.image = drawing.grid(heat)
                self._prediction_handles = self._draw_gripper("world/predicted", pred.keyframe, (60, 220, 90))
                if self.gui_volume.value:
                    self._prediction_handles.append(self._draw_volume(pred))
            rows = ["| view | peak | reprojection err (px) | rotation | consistent |", "| --- | --- | --- | --- | --- |"]
            for v in d.views:
                rows.append(f"| {v.name} | {v.translation_peak_value:.2f} | {v.reprojection_error_px:.1f} | "
                            f"{v.rotation_axis} {v.rotation_deg:.1f}° ({v.rotation_confidence:.2f}) | {'yes' if v.consistent else '**no**'} |")
            self.gui_diag.content = "\n".join(rows)
            kf = pred.keyframe
            lines = [f"**Predicted** {np.round(kf.position, 3).tolist()}, euler {np.round(np.degrees(kf.euler), 1).tolist()}°, "
                     f"gripper {'open' if kf.gripper_open else 'closed'}; confidence {d.confidence:.2f}"]
            if self.truth is not None:
                lines.append(f"**Error** {np.linalg.norm(kf.position - self.truth.position) * 100:.2f} cm, "
                             f"{kf.rotation_error_deg(self.truth):.2f}°, gripper {'ok' if kf.gripper_open == self.truth.gripper_open else 'WRONG'}")
            if d.odd_views:
                lines.append(f"Views that disagree: **{', '.join(d.odd_views)}**")
            self.gui_result.content = "  \n".join(lines)
        self.server.flush()

    def _draw_volume(self, pred: Prediction):
        from ogvla_model.codec import decode

        d = decode(pred.images, pred.views.cameras, self.codec_spec(), pred.views.rgb, with_volume=True)
        vol, grid = d.score_volume, d.score_grid
        idx = np.argwhere(vol > 0.05)
        colours = (np.stack([vol[tuple(idx.T)], np.zeros(len(idx)), 1 - vol[tuple(idx.T)]], -1) * 255).astype(np.uint8)
        return self.server.scene.add_point_cloud("world/score_volume", grid.centre(idx).astype(np.float32), colours,
                                                 point_size=grid.voxel * 0.8, point_shape="circle")

    # --- live --------------------------------------------------------------------------
    def sim_reset(self) -> None:
        from ogvla_model.sim.expert import make_expert
        from ogvla_model.sim.source import SimSource

        if self.sim is None or self.sim[0].task.name != self.gui_task.value:
            self.notify("Simulator", "starting robosuite…")
            self.sim = (SimSource(self.gui_task.value), None)
        source = self.sim[0]
        source.reset(int(self.gui_seed.value), "novel_pose")
        self.sim = (source, make_expert(source))
        self.session = None
        self._show_sim()

    def sim_step(self, steps: int = 10) -> None:
        from ogvla_model.sim.executor import hold

        hold(self._live_sim()[0], steps)
        self._show_sim()

    def sim_execute(self) -> None:
        from ogvla_model.sim.executor import execute

        source, _ = self._live_sim()
        if self.prediction is None:
            raise ValueError("press Predict first")
        self.notify("Executed", execute(source, self.prediction.keyframe).reason)
        self._show_sim()

    def _live_sim(self):
        if self.sim is None or self.sim[1] is None:
            raise ValueError("reset the simulator first")
        return self.sim

    def _show_sim(self) -> None:
        source, expert = self._live_sim()
        self._show_live(source.observation(), expert.next_keyframe())

    def _show_live(self, obs: Observation, truth: Keyframe | None) -> None:
        if self.gui_record.value:
            if self.live_writer is None:
                name = time.strftime("live-%Y%m%d-%H%M%S")
                self.live_writer = SessionWriter(self.root / name, obs.camera_names, self.workspace_for_live(),
                                                 fps=10.0, instruction=obs.instruction, source="studio live stream")
            self.live_writer.append(obs)
        self.show_observation(obs, self.workspace_for_live(), truth, f"live frame at t = {obs.timestamp:.2f} s")

    def workspace_for_live(self) -> Workspace:
        if self.sim is not None:
            return self.sim[0].workspace
        if self.workspace is None:
            raise ValueError("open a session first: pushed frames use its workspace")
        return self.workspace

    def receive_push(self, obs: Observation) -> int:
        with self._lock:
            self.pushed += 1
            frame = self.pushed
        self.session = None
        try:
            self._show_live(obs, None)  # another process's frame: no ground truth here
        except Exception as e:  # a bad frame is the sender's error (400), never the receiver's end
            raise ValueError(f"{type(e).__name__}: {e}") from None
        return frame

    def close(self) -> None:
        self.gui_play.value = False
        self.annotate.close()
        if self.push is not None:
            self.push.stop()
        self._worker.shutdown(wait=False, cancel_futures=True)
        self.server.stop()
        if self.sim is not None:
            self.sim[0].close()


def annotate(args) -> int:
    """`ogvla-studio annotate SESSION`: the studio on one recording; its siblings fill the picker."""
    session = Path(args.session).resolve()
    studio = Studio(session.parent, session, args.host, args.port)
    if studio.session is None:
        studio.close()
        raise ValueError(f"{session}: could not open it ({'; '.join(studio.errors)})")
    print(f"ogvla-studio: annotate {session.name} at http://{args.host}:{studio.server.get_port()} (the Annotate tab)", flush=True)
    return _wait(studio)


def _wait(studio: "Studio") -> int:
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        studio.close()
    return 0


def serve(args) -> int:
    studio = Studio(args.sessions_root, args.session, args.host, args.port, args.push_port, args.policy, args.checkpoints_root)
    print(f"ogvla-studio: open http://{args.host}:{studio.server.get_port()} (push: {studio.push.url if studio.push else 'off'})", flush=True)
    return _wait(studio)
