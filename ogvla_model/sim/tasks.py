"""Tasks modelled on ARNOLD's templates, and their splits.

| task   | robosuite env | instruction template                             | goal values        | success |
|--------|---------------|--------------------------------------------------|--------------------|---------|
| pickup | Lift          | "raise the cube {goal_cm} cm above the table"    | 10, 20, 30, 40 cm  | cube within ±5 cm of the goal height for the last `hold_steps` steps |

Splits (ARNOLD's spirit): `train` (seeds from 0, goals 10/20/40), `novel_pose` (held-out seeds
from 100000, same goals), `novel_state` (held-out goal 30 cm), `novel_object` (held-out seeds,
a larger blue cube instead of the red one). The cube is placed uniformly within ±15 cm of the
table centre with a random yaw (robosuite's default is ±3 cm).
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
    placement_range: float = 0.15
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
        return self.instruction.format(goal_cm=int(round(goal * 100)))


TASKS: dict[str, TaskSpec] = {
    "pickup": TaskSpec(
        name="pickup",
        env_name="Lift",
        instruction="raise the cube {goal_cm} cm above the table",
        goals={"train": (0.10, 0.20, 0.40), "novel_state": (0.30,)},
        # table top at z = 0.8; the cube goes up to 40 cm above it
        workspace=(-0.35, -0.35, 0.78, 0.35, 0.35, 1.38),
    ),
}


def task_spec(name: str) -> TaskSpec:
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; valid: {sorted(TASKS)}")
    return TASKS[name]
