"""The paper's prompt and response (appendix, "OG-VLA Prompt and Response")."""

from __future__ import annotations

PROMPT = (
    'Task: "{instruction}". Where should the robot move next? Show the gripper\'s next pose as translation and '
    "rotation heatmaps on the input orthographic views. Translation should be represented as red heatmap on all 4 "
    "views. Follow the provided instruction to compute correct translation points in the images. Rotation should be "
    "represented as yellow, blue, and green heatmaps for the front, top, and left views, corresponding to the x, z, "
    "and y axes respectively."
)
RESPONSE = "The next gripper pose for the given task '{instruction}' for timestep {step} is shown in the generated images."


def prompt(instruction: str) -> str:
    return PROMPT.format(instruction=instruction.strip())


def response(instruction: str, step: int) -> str:
    return RESPONSE.format(instruction=instruction.strip(), step=step)
