"""Closed-loop evaluation: a policy acts in the simulator, keyframe by keyframe.

An episode: reset (seeded, per split) -> up to `max_keyframes` times: observe, predict, check the
keyframe, execute it -> hold, and judge success by the task's rule. A policy that raises or returns
a keyframe outside the workspace fails the episode with the reason logged; the eval goes on.
Metrics per prediction: distance and rotation between the prediction and the expert's keyframe
for the same state.
"""

from __future__ import annotations

import time
import traceback
from dataclasses import asdict, dataclass, field
from typing import Callable, Protocol

import numpy as np

from .keyframe import Keyframe
from .policy import Policy, Prediction


@dataclass
class EpisodeResult:
    task: str
    split: str
    run: int
    episode: int
    seed: int
    goal: float
    instruction: str
    success: bool = False
    reason: str = ""
    position_errors: list[float] = field(default_factory=list)
    rotation_errors_deg: list[float] = field(default_factory=list)
    steps: int = 0
    wall_s: float = 0.0


class EvalLogger(Protocol):
    """Receives what happens in an eval (the Rerun logger implements it)."""

    def episode_start(self, result: EpisodeResult) -> None: ...
    def prediction(self, result: EpisodeResult, index: int, observation, prediction: Prediction, expert: Keyframe) -> None: ...
    def episode_end(self, result: EpisodeResult) -> None: ...


def run_episode(source, policy: Policy, expert, result: EpisodeResult, max_keyframes: int | None = None,
                logger: EvalLogger | None = None) -> EpisodeResult:
    from .sim.executor import execute, hold

    t0 = time.perf_counter()
    if logger:
        logger.episode_start(result)
    try:
        for k in range(max_keyframes or source.task.keyframes):
            obs = source.observation()
            target = expert.next_keyframe()
            try:
                pred = policy.predict(obs)
            except Exception as e:  # a policy's failure fails the episode, not the eval
                result.reason = f"policy raised at keyframe {k}: {type(e).__name__}: {e}"
                traceback.print_exc()
                break
            kf = pred.keyframe
            result.position_errors.append(float(np.linalg.norm(kf.position - target.position)))
            result.rotation_errors_deg.append(kf.rotation_error_deg(target))
            if logger:
                logger.prediction(result, k, obs, pred, target)
            if not source.workspace.contains(kf.position):
                result.reason = f"keyframe {k} at {np.round(kf.position, 3).tolist()} is outside the workspace"
                break
            execute(source, kf)
        else:
            held = hold(source, source.task.hold_steps)
            result.success = expert.success(held)
            result.reason = ("success" if result.success else "failed") + ": " + expert.describe(held)
    finally:
        result.steps = source.steps
        result.wall_s = time.perf_counter() - t0
        if logger:
            logger.episode_end(result)
    return result


def evaluate(
    task: str, split: str, make_policy: Callable[[object, object], Policy], episodes: int, seed: int = 0,
    runs: int = 1, resolution: int = 128, logger: EvalLogger | None = None, progress: bool = True,
) -> list[EpisodeResult]:
    """`make_policy(source, expert)` builds the policy once the simulator exists (the oracle needs both)."""
    from tqdm import tqdm

    from .sim.expert import make_expert
    from .sim.source import SimSource
    from .sim.tasks import task_spec

    spec = task_spec(task)
    spec.goal_values(split)  # validates the split
    source = SimSource(spec, resolution=resolution)
    results: list[EpisodeResult] = []
    try:
        bar = tqdm(total=runs * episodes, desc=f"eval {task}/{split}", disable=not progress)
        for run in range(runs):
            for ep in range(episodes):
                s = spec.seed_for(split, ep, seed + run)
                source.reset(s, split)
                expert = make_expert(source)
                policy = make_policy(source, expert)
                r = EpisodeResult(task, split, run, ep, s, source.goal, source.instruction)
                results.append(run_episode(source, policy, expert, r, logger=logger))
                bar.update(1)
                bar.set_postfix(success=f"{np.mean([x.success for x in results]):.0%}")
        bar.close()
    finally:
        source.close()
    return results


def summarize(results: list[EpisodeResult]) -> list[dict]:
    """Per task and split: success rate (mean and std over runs, 0-1) and mean errors."""
    rows = []
    for key in sorted({(r.task, r.split) for r in results}):
        rs = [r for r in results if (r.task, r.split) == key]
        per_run = [np.mean([r.success for r in rs if r.run == run]) for run in sorted({r.run for r in rs})]
        pos = [e for r in rs for e in r.position_errors]
        rot = [e for r in rs for e in r.rotation_errors_deg]
        rows.append({
            "task": key[0], "split": key[1], "episodes": len(rs), "runs": len(per_run),
            "success_rate": float(np.mean(per_run)), "success_std": float(np.std(per_run)),
            "mean_position_error_m": float(np.mean(pos)) if pos else None,
            "median_position_error_m": float(np.median(pos)) if pos else None,
            "mean_rotation_error_deg": float(np.mean(rot)) if rot else None,
            "failures": [f"episode {r.episode} (seed {r.seed}): {r.reason}" for r in rs if not r.success],
        })
    return rows


def format_table(rows: list[dict]) -> str:
    lines = [f"{'task':10} {'split':13} {'episodes':>8} {'success':>14} {'pos err (cm)':>13} {'rot err (°)':>12}"]
    for r in rows:
        sr = f"{r['success_rate'] * 100:.1f} ± {r['success_std'] * 100:.1f} %"
        pos = f"{r['mean_position_error_m'] * 100:.2f}" if r["mean_position_error_m"] is not None else "-"
        rot = f"{r['mean_rotation_error_deg']:.2f}" if r["mean_rotation_error_deg"] is not None else "-"
        lines.append(f"{r['task']:10} {r['split']:13} {r['episodes']:>8} {sr:>14} {pos:>13} {rot:>12}")
    return "\n".join(lines)


def to_json(results: list[EpisodeResult]) -> dict:
    return {"results": summarize(results), "episodes": [asdict(r) for r in results]}


def open_loop(policy: Policy, session) -> list[dict]:
    """Offline check on a recorded session: each annotated keyframe predicted from the frame where
    the previous one was reached (the training setup), against the annotation."""
    from .network.dataset import sample_frames

    kfs = session.keyframes()
    out = []
    for frame, k in sample_frames([x.frame for x in kfs]):
        pred, truth = policy.predict(session.observation(frame)).keyframe, kfs[k].keyframe
        out.append({"frame": frame, "keyframe": k, "position_error_m": float(np.linalg.norm(pred.position - truth.position)),
                    "rotation_error_deg": pred.rotation_error_deg(truth), "gripper_ok": pred.gripper_open == truth.gripper_open})
    return out
