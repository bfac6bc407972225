"""Simulator source, expert, executor, oracle eval, recorder and Rerun logs (real robosuite/MuJoCo)."""

import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

pytest.importorskip("robosuite")

from conftest import REPO
from ogvla_model.cloud import fuse
from ogvla_model.eval import EpisodeResult, run_episode, summarize
from ogvla_model.keyframe import Keyframe
from ogvla_model.policy import OraclePolicy
from ogvla_model.session import Session
from ogvla_model.sim.expert import make_expert
from ogvla_model.sim.source import SimRenderError, SimSource, depth_buffer_to_metres

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def source():
    src = SimSource("pickup", resolution=96)
    yield src
    src.close()


def test_two_sim_cameras_locate_the_cube(source):
    source.reset(123, "novel_pose")
    s = source.state()
    frames = [source.render_frame(c) for c in ("agentview", "sideview")]
    cloud = fuse(frames, source.workspace)
    r, g, b = (cloud.colors[:, i].astype(int) for i in range(3))
    red = (r > 60) & (r > 2 * g) & (r > 2 * b)  # the cube's dark red wood texture
    cube = cloud.points[red]
    assert len(cube) > 30
    # in the cube's own frame every red point lies on its surface (robosuite draws its half size in 2.0-2.2 cm)
    m = source.env.sim.model
    half = max(m.geom_size[g][0] for g in range(m.ngeom) if m.geom_bodyid[g] == source.env.cube_body_id)
    local = Rotation.from_quat(s.object_quaternion).inv().apply(cube - s.object_position)
    # (95 %: an edge pixel's colour can come from the cube while its depth sample hits the table)
    assert np.percentile(np.abs(local).max(axis=1), 95) < half + 0.005
    # the visible top face sits one half-size above the centre, and the x-y centre is recovered
    top = local[local[:, 2] > half - 0.005]
    assert len(top) > 10
    centre_xy = (cube[:, :2].max(0) + cube[:, :2].min(0)) / 2
    assert np.linalg.norm(centre_xy - s.object_position[:2]) < 0.01


def test_observation_is_metric_and_posed(source):
    source.reset(5)
    obs = source.observation()
    assert obs.camera_names == list(source.cameras) and "cm above the table" in obs.instruction
    for f in obs.frames:
        assert f.rgb.shape == (96, 96, 3) and np.isfinite(f.depth).all() and f.depth.min() > 0.01
    # metric depth + pose: every camera puts the table top (z = 0.8) where it is
    for f in obs.frames[:4]:  # the wrist camera sees mostly the gripper
        pts = fuse([f]).points
        on_table = pts[(np.abs(pts[:, 0]) < 0.3) & (np.abs(pts[:, 1]) < 0.3) & (pts[:, 2] > 0.7) & (pts[:, 2] < 0.9)]
        assert len(on_table) > 200, f.name
        assert np.mean(np.abs(on_table[:, 2] - 0.8) < 0.01) > 0.6, f.name  # depth buffer precision at 3 m


def test_bad_depth_buffer_is_rendered_again_then_refused(source, monkeypatch):
    with pytest.raises(SimRenderError, match=r"camera 'x': depth buffer outside \[0, 1\]"):
        depth_buffer_to_metres(np.full((4, 4), 1.5, np.float32), 0.01, 50.0, "x")
    real = source.env.sim.render
    calls = []

    def flaky(**kw):
        rgb, depth = real(**kw)
        calls.append(1)
        return (rgb, np.full_like(depth, np.nan)) if len(calls) == 1 else (rgb, depth)

    monkeypatch.setattr(source.env.sim, "render", flaky)
    frame = source.render_frame("agentview")
    assert len(calls) == 2 and np.isfinite(frame.depth).all()
    monkeypatch.setattr(source.env.sim, "render", lambda **kw: (real(**kw)[0], np.full((96, 96), -0.5, np.float32)))
    with pytest.raises(SimRenderError, match="camera 'agentview'"):
        source.render_frame("agentview")


def test_one_oracle_episode_succeeds_and_decodes_the_expert(source):
    source.reset(100_000, "novel_pose")
    expert = make_expert(source)
    r = run_episode(source, OraclePolicy(expert.next_keyframe, source.workspace), expert,
                    EpisodeResult("pickup", "novel_pose", 0, 0, 100_000, source.goal, source.instruction))
    assert r.success, r.reason
    assert len(r.position_errors) == 3 and max(r.position_errors) < 0.002 and max(r.rotation_errors_deg) < 2.0


def test_one_oracle_door_episode_opens_the_latched_door():
    door = SimSource("open_door", resolution=64)
    try:
        door.reset(100_001, "novel_state")
        expert = make_expert(door)
        r = run_episode(door, OraclePolicy(expert.next_keyframe, door.workspace), expert,
                        EpisodeResult("open_door", "novel_state", 0, 0, 100_001, door.goal, door.instruction))
        assert door.goal == 0.3 and "75 percent" in door.instruction
        assert r.success, r.reason
        assert len(r.position_errors) == 4 and abs(door.state().handle_angle) > 0.9  # it was unlatched
    finally:
        door.close()


def test_failing_policies_fail_the_episode_not_the_eval(source):
    class Raises:
        workspace = source.workspace

        def predict(self, obs):
            raise RuntimeError("model exploded")

    class Outside(OraclePolicy):
        def predict(self, obs):
            p = super().predict(obs)
            return type(p)(Keyframe([5.0, 0, 1.0], [0, 0, 0, 1], True), p.views, p.images, p.decoded)

    results = []
    for i, make in enumerate((lambda e: Raises(), lambda e: Outside(e.next_keyframe, source.workspace))):
        source.reset(7 + i)
        expert = make_expert(source)
        results.append(run_episode(source, make(expert), expert, EpisodeResult("pickup", "train", 0, i, 7 + i, source.goal, "")))
    assert not results[0].success and "policy raised at keyframe 0: RuntimeError: model exploded" in results[0].reason
    assert not results[1].success and "outside the workspace" in results[1].reason
    rows = summarize(results)
    assert rows[0]["success_rate"] == 0.0 and len(rows[0]["failures"]) == 2


def test_unknown_names_list_the_valid_ones(source):
    with pytest.raises(ValueError, match=r"unknown task 'stack'; valid: \['open_door', 'pickup'\]"):
        SimSource("stack")
    with pytest.raises(ValueError, match=r"unknown split 'novel_moon'; valid: \['train', 'novel_pose'"):
        source.reset(0, "novel_moon")
    with pytest.raises(ValueError, match=r"unknown camera\(s\) \['nosuchcam'\]; valid: \["):
        SimSource("pickup", cameras=["frontview", "nosuchcam"])


def test_missing_simulator_extra_says_how_to_install(monkeypatch):
    import ogvla_model.sim.source as mod

    monkeypatch.setitem(sys.modules, "robosuite", None)
    with pytest.raises(mod.SimUnavailable, match=r"pip install -e '\.\[sim\]'"):
        mod._import_robosuite()


def test_recorder_writes_a_session_the_reader_loads(tmp_path):
    from ogvla_model.sim.record import record_episode

    src = SimSource("pickup", cameras=["agentview", "birdview"], resolution=48)
    try:
        path = record_episode(src, tmp_path / "rec", seed=2)
    finally:
        src.close()
    s = Session(path)
    traj, kfs = s.trajectory, s.keyframes()
    assert len(s) == len(traj) > 30 and s.cameras == ["agentview", "birdview"]
    assert [k.keyframe.gripper_open for k in kfs] == [True, False, False]
    assert kfs[0].frame < kfs[1].frame < kfs[2].frame < len(s)
    # the trajectory reaches each keyframe at its annotated frame, and the gripper closes at the grasp
    for k in kfs:
        assert np.linalg.norm(traj.position[k.frame] - k.keyframe.position) < 0.015
    assert traj.gripper_open[kfs[0].frame] and not traj.gripper_open[kfs[1].frame]
    obs = s[kfs[1].frame]
    assert obs.frame("birdview").depth.dtype == np.float32 and "cm above the table" in obs.instruction
    assert s.manifest["source"].startswith("robosuite:Lift")
    # the demonstrator rests at each keyframe, where the annotator's suggestions land
    from ogvla_studio.annotation import check_recording, suggest_keyframes

    report = check_recording(s)
    suggested = suggest_keyframes(traj, report.timestamps, report.valid)
    assert len(suggested) == 3 and all(abs(a - k.frame) <= 2 for a, k in zip(suggested, kfs)), (suggested, kfs)


def test_eval_cli_writes_json_and_a_rerun_file_that_reads_back(tmp_path):
    import rerun.chunk as rrc

    out, rrd = tmp_path / "e.json", tmp_path / "e.rrd"
    r = subprocess.run([sys.executable, "-m", "ogvla_studio.cli", "eval", "--task", "pickup", "--split", "novel_pose",
                        "--policy", "oracle", "--episodes", "2", "--seed", "3", "--resolution", "64",
                        "--json", str(out), "--rrd", str(rrd)], capture_output=True, text=True, cwd=REPO, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "pickup     novel_pose" in r.stdout and "100.0 ± 0.0 %" in r.stdout
    res = json.loads(out.read_text())["results"]
    assert res[0]["task"] == "pickup" and res[0]["split"] == "novel_pose" and res[0]["episodes"] == 2
    assert res[0]["success_rate"] == 1.0 and res[0]["mean_position_error_m"] < 0.002

    reader = rrc.RrdReader(rrd)
    assert reader.blueprints(), "the default blueprint is stored in the file"
    chunks = reader.stream().to_chunks()
    entities = {str(c.entity_path) for c in chunks}
    for e in ("/world/cloud", "/world/cameras/frontview", "/world/keyframe/predicted", "/world/keyframe/expert",
              "/views/top/input", "/views/top/annotated", "/metrics/success", "/metrics/position_error_cm", "/log"):
        assert e in entities, e
    success = [c for c in chunks if str(c.entity_path) == "/metrics/success"]
    batch = [c.to_record_batch() for c in success]
    assert {"episode", "step"} <= set(success[0].timeline_names)
    values = [v for b in batch for row in b.column("Scalars:scalars").to_pylist() for v in row]
    episodes = [e for b in batch for e in b.column("episode").to_pylist()]
    assert values == [1.0, 1.0] and episodes == [0, 1]
    texts = [t for c in chunks if str(c.entity_path) == "/log" for t in c.to_record_batch().column("TextLog:text").to_pylist()]
    assert any("success: object raised" in str(t) for t in texts)
