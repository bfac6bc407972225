"""The studio's Annotate tab: keyframes of a recorded demonstration, edited in the browser.

A timeline (speed, gripper, suggestions, keyframes, cursor) with its own scrubber; PerAct-style
suggestions to accept or reject; keyframes added, deleted and moved along the timeline; the
selected keyframe's pose edited with a transform gizmo on a gripper mesh, its gripper toggled; the
instruction; undo/redo. The four views show the selected keyframe's hotspots live while the gizmo
moves. Every edit is committed through `AnnotationStore` (saved atomically at once); other tabs
are told, and a revision saved by another editor is picked up within a second.
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING

import numpy as np
import viser

from ogvla_model.codec import CodecSpec, check_encodable, encode
from ogvla_model.keyframe import Keyframe
from ogvla_model.session import Session

from ..annotation import Annotation, AnnotationStore, check_recording, suggest_keyframes
from . import drawing

if TYPE_CHECKING:
    from .app import Studio

POLL_SECONDS = 1.0


class AnnotatePanel:
    def __init__(self, studio: "Studio", gui: viser.GuiApi):
        self.studio = studio
        self.server = studio.server
        self.store: AnnotationStore | None = None
        self.session: Session | None = None
        self.report = None
        self.suggestions: list[int] = []
        self.frame = 0
        self.selected: int | None = None
        self.gizmo = None
        self._speed, self._gripper = np.zeros(1), np.ones(1, bool)  # per frame, for the timeline
        self._stop = threading.Event()
        self.gui_status = gui.add_markdown("Open a recording (a session with trajectory.npz) to annotate it.")
        self.gui_timeline = gui.add_image(np.zeros((72, 640, 3), np.uint8), label="timeline: grey speed, band gripper "
                                          "(green open), yellow suggestions, cyan keyframes, white cursor", format="png")
        self.gui_frame = gui.add_slider("Timeline frame", min=0, max=1, step=1, initial_value=0)
        with gui.add_folder("Suggestions"):
            self.gui_suggest_info = gui.add_markdown("")
            self.gui_accept_all = gui.add_button("Accept all suggestions", icon=viser.Icon.CHECKS)
            self.gui_accept = gui.add_button("Accept suggestion here", icon=viser.Icon.CHECK)
            self.gui_reject = gui.add_button("Reject suggestion here", icon=viser.Icon.X)
        with gui.add_folder("Keyframes"):
            self.gui_keyframes = gui.add_dropdown("Selected keyframe", options=["(none)"])
            self.gui_prev = gui.add_button("◀ Previous keyframe")
            self.gui_next = gui.add_button("Next keyframe ▶")
            self.gui_add = gui.add_button("Add keyframe here", icon=viser.Icon.PLUS)
            self.gui_move = gui.add_button("Move selected keyframe here", icon=viser.Icon.ARROWS_HORIZONTAL)
            self.gui_delete = gui.add_button("Delete selected keyframe", icon=viser.Icon.TRASH)
            self.gui_gripper = gui.add_checkbox("Gripper open", initial_value=True)
            self.gui_pose = gui.add_markdown("")
        self.gui_instruction = gui.add_text("Instruction", initial_value="")
        self.gui_undo = gui.add_button("Undo", icon=viser.Icon.ARROW_BACK_UP)
        self.gui_redo = gui.add_button("Redo", icon=viser.Icon.ARROW_FORWARD_UP)
        self.gui_saved = gui.add_markdown("")

        g = studio.guarded

        def user(what, fn):
            """A handler for a browser action: programmatic value changes (client None) are ignored."""
            return lambda e: g(what, lambda: fn(e.client)) if e.client is not None else None

        self.gui_frame.on_update(user("scrub the timeline", lambda c: self.go_to(int(self.gui_frame.value))))
        self.gui_accept_all.on_click(user("accept the suggestions", self.accept_all))
        self.gui_accept.on_click(user("accept the suggestion", self.accept_here))
        self.gui_reject.on_click(user("reject the suggestion", self.reject_here))
        self.gui_keyframes.on_update(user("select the keyframe", lambda c: self._selected_from_dropdown()))
        self.gui_prev.on_click(user("go to the keyframe", lambda c: self.step_keyframe(-1)))
        self.gui_next.on_click(user("go to the keyframe", lambda c: self.step_keyframe(1)))
        self.gui_add.on_click(user("add a keyframe", self.add_here))
        self.gui_move.on_click(user("move the keyframe", self.move_selected_here))
        self.gui_delete.on_click(user("delete the keyframe", self.delete_selected))
        self.gui_gripper.on_update(user("set the gripper", lambda c: self.set_gripper(bool(self.gui_gripper.value), c)))
        self.gui_instruction.on_update(user("set the instruction", lambda c: self.set_instruction(self.gui_instruction.value, c)))
        self.gui_undo.on_click(user("undo", lambda c: self._apply(self.store.undo(), "undo", c)))
        self.gui_redo.on_click(user("redo", lambda c: self._apply(self.store.redo(), "redo", c)))
        threading.Thread(target=self._poll, daemon=True, name="annotation-poll").start()

    # --- session -----------------------------------------------------------------------
    def attach(self, session: Session) -> None:
        """Start annotating `session` (called when the studio opens one)."""
        report = check_recording(session)
        traj = session.trajectory
        with self.studio._lock:
            self.session, self.report = session, report
            self.store = AnnotationStore(session.root, default_instruction=session.instruction)
            self.suggestions = suggest_keyframes(traj, report.timestamps, report.valid) if traj is not None else []
            n = len(session)
            self._speed, self._gripper = np.zeros(n), np.ones(n, bool)
            if traj is not None:  # poses may be fewer than frames (the check reports it)
                m = min(len(traj), n)
                dt = np.maximum(np.diff(np.nan_to_num(report.timestamps[:m], nan=0.0)), 1e-6)
                self._speed[1:m] = np.linalg.norm(np.diff(traj.position[:m], axis=0), axis=1) / dt
                self._gripper[:m] = traj.gripper_open[:m]
            self._speed[~report.valid] = np.nan
            self.gui_frame.max = max(len(session) - 1, 1)
            self.selected = None
            self._draw_trajectory()
            self._refresh()
        problems = "".join(f"\n- {p}" for p in report.problems)
        self.gui_status.content = f"**{session.name}**: {report.num_valid}/{len(session)} frames usable{problems}"
        if report.problems:
            self.studio.notify("Recording problems", "; ".join(report.problems), error=True)

    def go_to(self, frame: int) -> None:
        """Scrub: show `frame` (its cloud and views when the frame can be read)."""
        self._need_session()
        frame = int(np.clip(frame, 0, len(self.session) - 1))
        self.frame = frame
        if int(self.gui_frame.value) != frame:
            self.gui_frame.value = frame
        if self.report.images_ok and self.report.valid[frame] and self.studio.frame_index != frame:
            self.studio.show_frame(frame)  # calls back into on_frame
        else:
            self.on_frame(frame)

    def on_frame(self, frame: int) -> None:
        """The studio moved to `frame` (its own slider, playback, or go_to)."""
        if self.session is None:
            return
        self.frame = frame
        if int(self.gui_frame.value) != frame:
            self.gui_frame.value = frame
        if self.store.current.at(frame) is not None and self.selected != frame:
            self.selected = frame
            self._refresh()
        else:  # scrubbing: only what depends on the frame (cheap enough for playback)
            self._refresh_frame()

    # --- edits (each commits: saved at once) ----------------------------------------------
    def accept_all(self, client=None) -> None:
        ann = self.current
        for f in self.suggestions:
            if ann.at(f) is None and f not in ann.rejected:
                ann = ann.put(f, self.trajectory_keyframe(f))
        self.commit(ann, f"accepted suggestions {self.suggestions}", client)

    def accept_here(self, client=None) -> None:
        f = self._suggestion_near(self.frame)
        self.commit(self.current.put(f, self.trajectory_keyframe(f)), f"accepted the suggestion at frame {f}", client)
        self.selected = f

    def reject_here(self, client=None) -> None:
        f = self._suggestion_near(self.frame)
        self.commit(self.current.reject(f), f"rejected the suggestion at frame {f}", client)

    def add_here(self, client=None) -> None:
        f = self.frame
        if self.current.at(f) is not None:
            raise ValueError(f"frame {f} already has a keyframe")
        if not self.report.valid[f]:
            raise ValueError(f"frame {f} is not usable ({self.report.summary()})")
        self.commit(self.current.put(f, self.trajectory_keyframe(f)), f"added a keyframe at frame {f}", client)
        self.selected = f

    def move_selected_here(self, client=None) -> None:
        src = self._need_selected()
        if not self.report.valid[self.frame]:
            raise ValueError(f"frame {self.frame} is not usable")
        old = self.current.at(src).keyframe
        # moving along the timeline takes the arm's pose there; a pose edited by hand stays
        pose = self.trajectory_keyframe(self.frame) if self._is_trajectory_pose(src, old) else old
        self.commit(self.current.move(src, self.frame, pose), f"moved the keyframe at frame {src} to {self.frame}", client)
        self.selected = self.frame

    def delete_selected(self, client=None) -> None:
        f = self._need_selected()
        self.commit(self.current.delete(f), f"deleted the keyframe at frame {f}", client)
        self.selected = None

    def set_gripper(self, open_: bool, client=None) -> None:
        if self.selected is None or self.current.at(self.selected) is None:
            return  # the checkbox follows the selection; nothing selected, nothing to set
        kf = self.current.at(self.selected).keyframe
        if kf.gripper_open == open_:
            return
        new = Keyframe(kf.position, kf.quaternion, open_, kf.ignore_collisions)
        self.commit(self.current.put(self.selected, new), f"gripper {'open' if open_ else 'closed'} at frame {self.selected}", client)

    def set_instruction(self, text: str, client=None) -> None:
        if self.store is None or text == self.current.instruction:
            return
        self.commit(self.current.with_instruction(text), "set the instruction", client)

    def set_pose(self, frame: int, position: np.ndarray, quaternion_xyzw: np.ndarray, client=None) -> None:
        kf = self.current.at(frame)
        if kf is None:
            raise ValueError(f"no keyframe at frame {frame}")
        new = Keyframe(position, quaternion_xyzw, kf.keyframe.gripper_open, kf.keyframe.ignore_collisions)
        self.commit(self.current.put(frame, new), f"moved the pose of the keyframe at frame {frame}", client)

    def commit(self, annotation: Annotation, what: str, client=None) -> None:
        self._need_session()
        with self.studio._lock:
            notice = self.store.commit(annotation)
        self._apply(notice, what, client)

    # --- helpers -------------------------------------------------------------------------
    @property
    def current(self) -> Annotation:
        self._need_session()
        return self.store.current

    def trajectory_keyframe(self, frame: int) -> Keyframe:
        traj = self.session.trajectory
        if traj is None:
            raise ValueError(f"{self.session.root}: no trajectory.npz, so no pose to take at frame {frame}")
        return Keyframe(traj.position[frame], traj.quaternion[frame], bool(traj.gripper_open[frame]))

    def _is_trajectory_pose(self, frame: int, kf: Keyframe) -> bool:
        traj = self.session.trajectory
        return traj is not None and np.allclose(kf.position, traj.position[frame], atol=1e-6)

    def _suggestion_near(self, frame: int, within: int = 3) -> int:
        near = [f for f in self.suggestions if abs(f - frame) <= within]
        if not near:
            raise ValueError(f"no suggestion within {within} frames of frame {frame} (suggestions: {self.suggestions})")
        return min(near, key=lambda f: abs(f - frame))

    def _need_session(self) -> None:
        if self.store is None:
            raise ValueError("open a recording first")

    def _need_selected(self) -> int:
        if self.selected is None or self.current.at(self.selected) is None:
            raise ValueError("select a keyframe first (scrub onto one or pick it in the list)")
        return self.selected

    def step_keyframe(self, direction: int) -> None:
        frames = self.current.frames
        targets = [f for f in frames if (f - self.frame) * direction > 0]
        if not targets:
            raise ValueError("no keyframe in that direction")
        f = min(targets, key=lambda f: abs(f - self.frame))
        self.selected = f
        self.go_to(f)

    def _selected_from_dropdown(self) -> None:
        value = self.gui_keyframes.value
        if value.startswith("frame "):
            f = int(value.split()[1])
            if f != self.selected or f != self.frame:
                self.selected = f
                self.go_to(f)

    def _apply(self, notice, what: str, client) -> None:
        """After a commit, undo or redo: redraw, tell the other tabs, report a conflict."""
        rev = self.store.revision
        self.gui_saved.content = f"Saved revision {rev}: {what}."
        self._refresh()
        for c in list(self.server.get_clients().values()):
            if client is None or c.client_id != client.client_id:
                try:
                    c.add_notification("Annotation changed", f"{what} (revision {rev}, another tab)", color="yellow",
                                       auto_close_seconds=5.0)
                except Exception:  # a tab that is closing must not stop the edit
                    pass
        if notice is not None:
            self.studio.notify("Annotation conflict", notice.message, error=True)

    def _poll(self) -> None:
        while not self._stop.wait(POLL_SECONDS):
            if self.store is None:
                continue
            try:
                with self.studio._lock:
                    notice = self.store.poll()
                if notice is not None:
                    self._refresh()
                    self.studio.notify("Annotation reloaded", notice.message)
            except Exception as e:  # polling must never end; the next tick retries
                self.studio.errors.append(f"annotation poll: {e}")

    def close(self) -> None:
        self._stop.set()

    # --- drawing -------------------------------------------------------------------------
    def _refresh(self) -> None:
        """After an edit, a new selection or a reload: everything."""
        ann = self.store.current
        if self.selected is not None and ann.at(self.selected) is None:
            self.selected = None
        options = [f"frame {k.frame}" for k in ann.keyframes] or ["(none)"]
        self.gui_keyframes.options = options
        wanted = f"frame {self.selected}" if self.selected is not None else options[0]
        if self.gui_keyframes.value != wanted and wanted in options:
            self.gui_keyframes.value = wanted
        if self.gui_instruction.value != ann.instruction:
            self.gui_instruction.value = ann.instruction
        pending = [f for f in self.suggestions if ann.at(f) is None and f not in ann.rejected]
        self.gui_suggest_info.content = (f"Suggested frames: {self.suggestions or 'none'}; pending: {pending or 'none'}; "
                                         f"rejected: {sorted(ann.rejected) or 'none'}")
        self.gui_undo.disabled, self.gui_redo.disabled = not self.store.can_undo, not self.store.can_redo
        sel = ann.at(self.selected) if self.selected is not None else None
        if sel is not None:
            kf = sel.keyframe
            self.gui_gripper.value = kf.gripper_open
            self.gui_pose.content = (f"Frame {sel.frame}: position {np.round(kf.position, 3).tolist()} m, euler "
                                     f"{np.round(np.degrees(kf.euler), 1).tolist()}°, gripper {'open' if kf.gripper_open else 'closed'}")
            self._place_gizmo(kf)
        else:
            self.gui_pose.content = "No keyframe selected."
            if self.gizmo is not None:
                self.gizmo.remove()
                self.gizmo = None
        self._draw_keyframes(ann)
        self._refresh_frame()

    def _refresh_frame(self) -> None:
        """The timeline's cursor and the selected keyframe's hotspots on this frame's views."""
        ann = self.store.current
        self.gui_timeline.image = drawing.timeline(self._speed, self._gripper, self.report.valid, self.suggestions,
                                                   ann.frames, self.frame, self.selected)
        sel = ann.at(self.selected) if self.selected is not None else None
        if sel is not None:
            self.show_hotspots(sel.keyframe)

    def _place_gizmo(self, kf: Keyframe) -> None:
        if self.gizmo is None:
            self.gizmo = self.server.scene.add_transform_controls("annotate/gizmo", scale=0.15, depth_test=False)
            self.gizmo.on_update(lambda e: self.studio.guarded(
                "move the pose", lambda: self._gizmo_released(e.client) if e.phase == "end" else self._gizmo_moved()))
        self.gizmo.position, self.gizmo.wxyz = kf.position, drawing.wxyz(kf.rotation)
        self.server.scene.add_mesh_trimesh("annotate/gizmo/gripper", drawing.gripper_mesh(kf.gripper_open, (255, 210, 0)))

    def _gizmo_pose(self) -> tuple[np.ndarray, np.ndarray]:
        w, x, y, z = self.gizmo.wxyz
        return np.asarray(self.gizmo.position, np.float64), np.array([x, y, z, w])

    def _gizmo_moved(self) -> None:
        """While dragging: the hotspots follow the gizmo (nothing is saved until release)."""
        if self.selected is None or self.current.at(self.selected) is None:
            return
        position, q = self._gizmo_pose()
        old = self.current.at(self.selected).keyframe
        self.show_hotspots(Keyframe(position, q, old.gripper_open))

    def _gizmo_released(self, client=None) -> None:
        if self.selected is None:
            return
        position, q = self._gizmo_pose()
        self.set_pose(self.selected, position, q, client)

    def show_hotspots(self, kf: Keyframe) -> None:
        views = self.studio.views
        if views is None or self.studio.workspace is None:
            return
        spec = CodecSpec()
        try:
            check_encodable(kf, views.cameras, self.studio.workspace, spec)
        except ValueError as e:  # shown beside the views while dragging, not a failure
            self.studio.gui_diag.content = f"The selected keyframe cannot be drawn: **{e}**"
            return
        images = encode(kf, views.cameras, self.studio.workspace, spec, views.rgb).images
        self.studio.gui_generated.image = drawing.grid(list(images))
        self.studio.gui_diag.content = f"Hotspots of the selected keyframe (frame {self.selected})."

    def _draw_trajectory(self) -> None:
        traj = self.session.trajectory
        if traj is None or len(traj) < 2:
            return
        p = traj.position[self.report.valid[: len(traj)]]
        segments = np.stack([p[:-1], p[1:]], 1)
        self.server.scene.add_line_segments("annotate/trajectory", segments, colors=(200, 200, 200), thickness=2.0,
                                           thickness_units="screen")

    def _draw_keyframes(self, ann: Annotation) -> None:
        handle = getattr(self, "_kf_handle", None)
        if handle is not None:
            handle.remove()
        self._kf_handle = None
        if ann.keyframes:
            pts = np.array([k.keyframe.position for k in ann.keyframes], np.float32)
            cols = np.array([(255, 255, 255) if k.frame == self.selected else (0, 200, 255) for k in ann.keyframes], np.uint8)
            self._kf_handle = self.server.scene.add_point_cloud("annotate/keyframes", pts, cols, point_size=0.02,
                                                                point_shape="circle")
