"""`SimSource`: robosuite/MuJoCo as a live source of `Observation`s, with privileged state.

Rendering: `MjSim.render` returns OpenGL-convention buffers (row 0 at the bottom), flipped here to
the project's convention (row 0 at the top). The depth buffer must lie in [0, 1] before its
conversion to metres; a bad buffer is rendered again, and one that stays bad raises
`SimRenderError` naming the camera, never a wrong cloud. (The bad buffers seen on these machines,
values near ±5e23, came from rendering while another simulator's GL context was current;
`render_frame` now makes its own context current first.)
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from ..cloud import Workspace
from ..frame import Frame, Observation
from .tasks import TaskSpec, task_spec

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])


class SimUnavailable(RuntimeError):
    pass


class SimRenderError(RuntimeError):
    pass


def _import_robosuite():
    try:
        import robosuite
        import robosuite.macros as macros
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise SimUnavailable(
            f"the simulator extra is not installed ({e}); install it with: pip install -e '.[sim]' "
            "(robosuite==1.5.1, mujoco==3.3.7, h5py), and Debian's libosmesa6 for headless rendering"
        ) from None
    macros.IMAGE_CONVENTION = "opencv"
    return robosuite


@dataclass(frozen=True)
class SimState:
    """Privileged state, for experts, success checks and metrics (never shown to a policy)."""

    eef_position: np.ndarray
    eef_quaternion: np.ndarray  # xyzw
    gripper_closed: bool  # the commanded state
    object_position: np.ndarray  # the cube's centre, or the door handle's grasp site
    object_quaternion: np.ndarray  # xyzw
    articulation: float = 0.0  # the door's hinge angle (radians)
    handle_angle: float = 0.0  # the door handle's (latch) angle (radians)


def depth_buffer_to_metres(buffer: np.ndarray, near: float, far: float, camera: str) -> np.ndarray:
    """MuJoCo's normalised depth buffer -> metres along the optical axis. Raises on a bad buffer."""
    finite = np.isfinite(buffer)
    if not (finite.all() and buffer.min() >= 0.0 and buffer.max() <= 1.0):
        vals = buffer[finite]
        span = f"min {vals.min():.3g}, max {vals.max():.3g}" if vals.size else "no finite value"
        raise SimRenderError(f"camera '{camera}': depth buffer outside [0, 1] ({span}, {int((~finite).sum())} non-finite)")
    return (near / (1.0 - buffer * (1.0 - near / far))).astype(np.float32)


class SimSource:
    """One robosuite environment of a task. `reset(seed, split)`, then `observation()` / `step()`."""

    def __init__(
        self,
        task: str | TaskSpec = "pickup",
        cameras: Sequence[str] | None = None,
        resolution: int = 128,
        control_freq: int = 20,
    ):
        self.task = task_spec(task) if isinstance(task, str) else task
        self.cameras = tuple(cameras or self.task.cameras)
        self.resolution = int(resolution)
        suite = _import_robosuite()
        from robosuite.controllers import load_composite_controller_config

        from .envs import register

        register()
        from robosuite.utils.placement_samplers import UniformRandomSampler

        cfg = load_composite_controller_config(controller="BASIC")
        arm = dict(cfg["body_parts"]["right"], input_type="absolute", input_ref_frame="world")
        cfg["body_parts"] = {"right": arm}  # a single Panda arm: the other parts only cause warnings
        t = self.task
        sampler = UniformRandomSampler(
            name="ObjectSampler", x_range=list(t.placement_x), y_range=list(t.placement_y), rotation=t.placement_rotation,
            ensure_object_boundary_in_range=False, ensure_valid_placement=True,
            reference_pos=t.placement_reference, z_offset=t.placement_z_offset,
        )
        self.env = suite.make(
            self.task.env_name, robots="Panda", controller_configs=cfg, has_renderer=False,
            has_offscreen_renderer=True, use_camera_obs=False, control_freq=control_freq,
            horizon=100_000, ignore_done=True, placement_initializer=sampler, hard_reset=False,
        )
        valid = self.camera_names_available()
        unknown = [c for c in self.cameras if c not in valid]
        if unknown:
            self.env.close()
            raise ValueError(f"unknown camera(s) {unknown}; valid: {valid}")
        self.workspace = Workspace(self.task.workspace)
        self.control_freq = control_freq
        self.gripper_closed = False
        self.goal = 0.0
        self.steps = 0
        m = self.env.sim.model  # the object's own look, restored after a novel_object episode
        self._object_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == self._object_body_id()]
        self._object_look = (m.geom_matid[self._object_geoms].copy(), m.geom_rgba[self._object_geoms].copy())

    # --- episode -------------------------------------------------------------------------
    def camera_names_available(self) -> list[str]:
        m = self.env.sim.model
        return [m.camera_id2name(i) for i in range(m.ncam)]

    def reset(self, seed: int, split: str = "train", goal: float | None = None) -> None:
        """A new episode; `observation()` then renders its first frame."""
        goals = self.task.goal_values(split)
        rng = np.random.default_rng(seed)
        self.goal = float(goal if goal is not None else goals[rng.integers(len(goals))])
        np.random.seed(seed % (2**32))  # robosuite's placement sampler draws from numpy's global RNG
        self.env.reset()
        m = self.env.sim.model
        matid, rgba = self._object_look
        if split == "novel_object":  # the held-out look: the object in plain blue
            matid, rgba = np.full_like(matid, -1), np.tile([0.1, 0.3, 0.9, 1.0], (len(rgba), 1))
        m.geom_matid[self._object_geoms], m.geom_rgba[self._object_geoms] = matid, rgba
        self.env.sim.forward()
        self.gripper_closed = False
        self.steps = 0

    def _object_body_id(self) -> int:
        if self.is_door:
            return int(self.env.object_body_ids["door"])
        return int(self.env.cube_body_id)

    @property
    def is_door(self) -> bool:
        return self.task.env_name.startswith("Door")

    @property
    def instruction(self) -> str:
        return self.task.text(self.goal)

    # --- sensing -------------------------------------------------------------------------
    def render_frame(self, camera: str, retries: int = 3) -> Frame:
        from robosuite.utils import camera_utils

        sim, h = self.env.sim, self.resolution
        extent = sim.model.stat.extent
        near, far = sim.model.vis.map.znear * extent, sim.model.vis.map.zfar * extent
        ctx = sim._render_context_offscreen
        for attempt in range(retries + 1):
            # robosuite makes its GL context current only when it creates it: with several
            # simulators in one process (or another thread), render into ours, not the last one's.
            ctx.gl_ctx.make_current()
            if attempt:  # a bad buffer once: rebuild MuJoCo's GL resources before trying again
                ctx.con.free()
                ctx._set_mujoco_context_and_buffers()
            rgb, buf = sim.render(camera_name=camera, width=h, height=h, depth=True)
            try:
                depth = depth_buffer_to_metres(buf[::-1], near, far, camera)
                break
            except SimRenderError:
                if attempt == retries:
                    raise
        K = camera_utils.get_camera_intrinsic_matrix(sim, camera, h, h)
        T = camera_utils.get_camera_extrinsic_matrix(sim, camera)
        return Frame(camera, np.ascontiguousarray(rgb[::-1]), np.ascontiguousarray(depth), K, T)

    def observation(self) -> Observation:
        s = self.state()
        return Observation(
            tuple(self.render_frame(c) for c in self.cameras), self.instruction, self.steps / self.control_freq,
            {"ee_position": s.eef_position, "ee_quaternion": s.eef_quaternion,
             "gripper_open": np.asarray(not s.gripper_closed)},
        )

    def state(self) -> SimState:
        robot = self.env.robots[0]
        data = self.env.sim.data
        site = robot.eef_site_id["right"]
        q = Rotation.from_matrix(data.site_xmat[site].reshape(3, 3)).as_quat()
        bid = self._object_body_id()
        obj_q = data.body_xquat[bid]  # wxyz
        obj_pos, hinge, latch = np.array(data.body_xpos[bid]), 0.0, 0.0
        if self.is_door:
            obj_pos = np.array(data.site_xpos[self.env.door_handle_site_id])
            hinge = float(data.qpos[self.env.hinge_qpos_addr])
            latch = float(data.qpos[self.env.handle_qpos_addr])
        return SimState(np.array(data.site_xpos[site]), q, self.gripper_closed, obj_pos,
                        np.array([obj_q[1], obj_q[2], obj_q[3], obj_q[0]]), hinge, latch)

    def joint_frame(self, joint: str) -> tuple[np.ndarray, np.ndarray]:
        """World anchor and unit axis of one of the object's joints (e.g. the door's hinge)."""
        m, d = self.env.sim.model, self.env.sim.data
        names = [j for j in self.env.door.joints if j.endswith(joint)]
        jid = m.joint_name2id(names[0])
        return np.array(d.xanchor[jid]), np.array(d.xaxis[jid])

    # --- acting --------------------------------------------------------------------------
    def step_towards(self, position: np.ndarray, rotation: Rotation, close_gripper: bool) -> None:
        """One control step with an absolute end-effector target (world frame)."""
        self.gripper_closed = bool(close_gripper)
        action = np.concatenate([position, rotation.as_rotvec(), [1.0 if close_gripper else -1.0]])
        self.env.step(action)
        self.steps += 1

    def close(self) -> None:
        self.env.close()
