"""Live frames, scripted experts and closed-loop execution on robosuite/MuJoCo (the `sim` extra).

Importing this package does not import robosuite; `source.make_source` does, with a clear message
when the extra is missing.
"""

from .tasks import SPLITS, TASKS, TaskSpec, task_spec

__all__ = ["SPLITS", "TASKS", "TaskSpec", "task_spec"]
