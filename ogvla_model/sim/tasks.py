"""Tasks modelled on ARNOLD's templates, and their splits.

| task      | robosuite env | instruction template                          | goal values                 | success |
|-----------|---------------|-----------------------------------------------|-----------------------------|---------|
| pickup    | Lift          | "raise the cube {goal_cm} cm above the table" | 10, 20, 30, 40 cm           | cube within ±5 cm of the goal height on each of the last `hold_steps` steps |
| open_door | Door (latched), with two door cameras | "open the door {goal_pct} percent"            | 25, 50, 75, 100 % of 0.4 rad | hinge within ±0.05 rad of the goal on each of the last steps |

Splits (ARNOLD's spirit): `train` (seeds from 0, the train goals), `novel_pose` (held-out seeds
from 100000, same goals), `novel_state` (the held-out goal: 30 cm, 75 %), `novel_object`
(held-out seeds, the object recoloured blue). Placement is widened from robosuite's defaults: the
cube within ±15 cm of the table centre with a random yaw (default ±3 cm); the door within ±5 cm and
a yaw range of 0.35 rad (default ±1 cm, 0.25 rad).
"""

from __future__ import annotations

from dataclasses import dataclass, field

SPLITS = ("train", "novel_pose", "novel_state", "novel_object")
HELD_OUT_SEED = 100_000


@dataclass(frozen=True)
class TaskSpec:
    name: str
    env_name: str
    instruction: str
    goals: dict[str, tuple[float, ...]]  # per split
    workspace: tuple[float, float, float, float, float, float]
    placement_x: tuple[float, float] = (-0.15, 0.15)
    placement_y: tuple[float, float] = (-0.15, 0.15)
    placement_rotation: tuple[float, float] | None = None  # None: any yaw
    placement_reference: tuple[float, float, float] = (0.0, 0.0, 0.8)
    placement_z_offset: float = 0.01
    keyframes: int = 3  # predictions per episode
    hold_steps: int = 10
    tolerance: float = 0.05
    cameras: tuple[str, ...] = ("frontview", "agentview", "birdview", "sideview", "robot0_eye_in_hand")
    extra: dict = field(default_factory=dict)

    def goal_values(self, split: str) -> tuple[float, ...]:
        if split not in SPLITS:
            raise ValueError(f"unknown split {split!r}; valid: {list(SPLITS)}")
        return self.goals.get(split, self.goals["train"])

    def seed_for(self, split: str, episode: int, seed: int) -> int:
        return (0 if split == "train" else HELD_OUT_SEED) + seed * 1000 + episode

    def text(self, goal: float) -> str:
        pct = int(round(100 * goal / self.extra.get("goal_scale", 1.0)))
        return self.instruction.format(goal_cm=int(round(goal * 100)), goal_pct=pct)


TASKS: dict[str, TaskSpec] = {
    "pickup": TaskSpec(
        name="pickup",
        env_name="Lift",
        instruction="raise the cube {goal_cm} cm above the table",
        goals={"train": (0.10, 0.20, 0.40), "novel_state": (0.30,)},
        # table top at z = 0.8; the cube goes up to 40 cm above it
        workspace=(-0.35, -0.35, 0.78, 0.35, 0.35, 1.38),
    ),
    "open_door": TaskSpec(
        name="open_door",
        env_name="DoorWithViews",  # robosuite's Door with two cameras on the door (sim/envs.py)
        instruction="open the door {goal_pct} percent",
        goals={"train": (0.1, 0.2, 0.4), "novel_state": (0.3,)},  # radians of the 0.4 rad hinge range
        # the door stands at y ~ -0.35 to the robot's right; the handle swings towards the robot
        workspace=(-0.6, -0.55, 0.8, 0.2, 0.25, 1.6),
        placement_x=(0.03, 0.13),
        placement_y=(-0.05, 0.05),
        placement_rotation=(-1.5708 - 0.3, -1.5708 + 0.05),
        placement_reference=(-0.2, -0.35, 0.8),
        placement_z_offset=0.0,
        keyframes=4,
        cameras=("doorview", "doorside", "agentview", "birdview", "sideview"),
        extra={"goal_scale": 0.4},
    ),
}


def task_spec(name: str) -> TaskSpec:
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; valid: {sorted(TASKS)}")
    return TASKS[name]
