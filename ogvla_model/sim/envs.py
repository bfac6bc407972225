"""robosuite environments with cameras added where the defaults frame the scene poorly."""

from __future__ import annotations

import numpy as np


def _xyaxes(eye, target, up=(0.0, 0.0, 1.0)) -> str:
    """MuJoCo camera orientation: it looks along its -z, x to the right, y up."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    back = eye - target
    back /= np.linalg.norm(back)
    x = np.cross(up, back)
    x /= np.linalg.norm(x)
    y = np.cross(back, x)
    return " ".join(f"{v:.5f}" for v in (*x, *y))


def register() -> None:
    """Define (and so register with robosuite) the environments below; idempotent."""
    from robosuite.environments.base import REGISTERED_ENVS
    from robosuite.environments.manipulation.door import Door
    from robosuite.utils.mjcf_utils import new_element

    if "DoorWithViews" in REGISTERED_ENVS:
        return

    class DoorWithViews(Door):
        """robosuite's Door plus two cameras on the door: `doorview` (in front of the panel, beside
        the robot) and `doorside` (from behind the robot's left shoulder)."""

        CAMERAS = {
            "doorview": ((0.45, 0.55, 1.45), (-0.2, -0.3, 1.1)),
            "doorside": ((-0.95, 0.45, 1.55), (-0.15, -0.3, 1.05)),
        }

        def _load_model(self):
            super()._load_model()
            for name, (eye, target) in self.CAMERAS.items():
                self.model.worldbody.append(new_element(
                    "camera", name=name, pos=" ".join(map(str, eye)), xyaxes=_xyaxes(eye, target), fovy="60", mode="fixed"))

    assert "DoorWithViews" in REGISTERED_ENVS
