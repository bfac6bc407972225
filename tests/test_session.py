import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import REPO
from ogvla_model.session import Session, SessionError, SessionWriter
from ogvla_model.synthetic import TABLE_WORKSPACE, tabletop_observation, write_pickup_session


@pytest.fixture
def session_dir(tmp_path):
    return write_pickup_session(tmp_path / "s", seed=3, num_frames=6, resolution=32)


def test_written_session_reads_back_identically(tmp_path):
    obs = tabletop_observation(1, 32, timestamp=0.25)
    w = SessionWriter(tmp_path / "s", obs.camera_names, TABLE_WORKSPACE, fps=10, instruction="do it")
    w.append(obs)
    s = Session(tmp_path / "s")
    assert len(s) == 1 and s.cameras == obs.camera_names and s.fps == 10.0 and s.instruction == "do it"
    back = s[0]
    assert back.timestamp == 0.25 and back.instruction == "do it"
    for a, b in zip(obs.frames, back.frames):
        np.testing.assert_array_equal(a.rgb, b.rgb)
        np.testing.assert_array_equal(a.depth, b.depth)
        np.testing.assert_array_equal(a.K, b.K)
        np.testing.assert_array_equal(a.T_world_cam, b.T_world_cam)
    assert s.workspace.bounds == TABLE_WORKSPACE.bounds


def test_uint16_depth_storage_with_declared_scale(tmp_path):
    obs = tabletop_observation(1, 32)
    w = SessionWriter(tmp_path / "s", obs.camera_names, TABLE_WORKSPACE, fps=10, depth_scale_m=0.001)
    w.append(obs)
    with np.load(tmp_path / "s/frames/000000.npz") as z:
        assert z["front.depth"].dtype == np.uint16
    back = Session(tmp_path / "s")[0]
    np.testing.assert_allclose(back.frames[0].depth, obs.frames[0].depth, atol=0.0006)


def test_trajectory_keyframes_and_state(session_dir):
    s = Session(session_dir)
    assert len(s) == 6 and len(s.trajectory) == 6
    kfs = s.keyframes()
    assert [k.frame for k in kfs] == [2, 4, 5]
    assert [k.keyframe.gripper_open for k in kfs] == [True, False, False]
    np.testing.assert_allclose(s[2].robot_state["ee_position"], kfs[0].keyframe.position)


def test_reader_is_lazy(session_dir, monkeypatch):
    import ogvla_model.session as mod

    loaded = []
    real = mod._load_npz
    monkeypatch.setattr(mod, "_load_npz", lambda p: (loaded.append(p.name), real(p))[1])
    s = Session(session_dir)
    assert loaded == []
    s[4]
    assert [n for n in loaded if n != "trajectory.npz"] == ["000004.npz"]


def test_unknown_version_missing_frame_and_bad_fields(session_dir):
    m = json.loads((session_dir / "manifest.json").read_text())
    (session_dir / "frames/000003.npz").unlink()
    s = Session(session_dir)
    with pytest.raises(SessionError, match=r"000003.npz: missing file"):
        s[3]
    with pytest.raises(IndexError, match="frame 9 out of range"):
        s[9]
    (session_dir / "manifest.json").write_text(json.dumps({**m, "version": 7}))
    with pytest.raises(SessionError, match="unknown format version 7"):
        Session(session_dir)
    (session_dir / "manifest.json").write_text(json.dumps({**m, "workspace": [0, 0, 0, -1, 1, 1]}))
    with pytest.raises(SessionError, match="field 'workspace'"):
        Session(session_dir)
    (session_dir / "manifest.json").write_text("{not json")
    with pytest.raises(SessionError, match="manifest.json: not valid JSON"):
        Session(session_dir)


def test_corrupt_frame_names_file_and_camera(session_dir):
    (session_dir / "frames/000001.npz").write_bytes(b"garbage")
    with pytest.raises(SessionError, match="000001.npz: not a readable npz"):
        Session(session_dir)[1]
    # a frame whose rgb and depth disagree names frame, camera and field
    d = dict(np.load(session_dir / "frames/000002.npz"))
    d["left.depth"] = d["left.depth"][:10]
    np.savez(session_dir / "frames/000002.npz", **d)
    with pytest.raises(SessionError, match=r"frame 2: camera 'left': depth shape"):
        Session(session_dir)[2]


def test_uint16_without_scale_is_refused(session_dir):
    d = dict(np.load(session_dir / "frames/000000.npz"))
    d["front.depth"] = (d["front.depth"] * 1000).astype(np.uint16)
    np.savez(session_dir / "frames/000000.npz", **d)
    with pytest.raises(SessionError, match=r"frame 0: camera 'front': depth is uint16 without a declared scale"):
        Session(session_dir)[0]


def test_pickled_npz_is_never_loaded(session_dir):
    np.savez(session_dir / "frames/000000.npz", **{"front.rgb": np.array([object()], dtype=object)})
    with pytest.raises(SessionError, match="not a readable npz"):
        Session(session_dir)[0]


def test_writer_refuses_to_overwrite_and_writes_atomically(session_dir):
    with pytest.raises(FileExistsError):
        SessionWriter(session_dir, ["front"], TABLE_WORKSPACE, 1)
    leftovers = [p for p in session_dir.rglob("*") if p.name.endswith(".tmp")]
    assert leftovers == []


def test_keyframes_json_errors_name_the_entry(session_dir):
    (session_dir / "keyframes.json").write_text(json.dumps({"keyframes": [{"frame": 1, "position": [0, 0, 0]}]}))
    with pytest.raises(SessionError, match=r"keyframes\[0\]: missing field\(s\) \['quaternion', 'gripper_open'\]"):
        Session(session_dir).keyframes()


def test_cli_render_writes_ply_and_views(tmp_path):
    import trimesh
    from PIL import Image

    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "ogvla_studio.cli", "render", "--session", str(REPO / "sessions/sample-synthetic"),
                        "--frame", "0", "--out", str(out)], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 0, r.stderr
    assert "points kept" in r.stdout and "top=100%" in r.stdout
    ply = trimesh.load(out / "cloud.ply")
    n = int(r.stdout.split(":")[1].split()[0])
    assert len(ply.vertices) == n > 1000
    for v in ("front", "top", "left", "right"):
        img = np.asarray(Image.open(out / f"{v}.png"))
        assert img.shape == (224, 224, 3) and img.max() > 0


def test_cli_render_bad_session_is_a_clear_error(tmp_path):
    r = subprocess.run([sys.executable, "-m", "ogvla_studio.cli", "render", "--session", str(tmp_path), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 2 and "manifest.json: missing" in r.stderr


def test_cli_predict_logs_one_prediction_to_rerun(tmp_path):
    import rerun.chunk as rrc

    rrd = tmp_path / "p.rrd"
    r = subprocess.run([sys.executable, "-m", "ogvla_studio.cli", "predict", "--session", str(REPO / "sessions/sample-pickup"),
                        "--frame", "0", "--rrd", str(rrd), "--out", str(tmp_path / "img")], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 0, r.stderr[-1500:]
    result = json.loads(r.stdout)
    assert result["position_error_m"] < 0.001 and result["keyframe"]["gripper_open"] is True
    assert sorted(p.name for p in (tmp_path / "img").iterdir()) == [f"{v}_annotated.png" for v in ("front", "left", "right", "top")]
    entities = {str(c.entity_path) for c in rrc.RrdReader(rrd).stream().to_chunks()}
    assert {"/world/cloud", "/world/keyframe/predicted", "/world/keyframe/expert", "/views/front/annotated", "/log"} <= entities


def test_keyframe_after_and_find_sessions(session_dir, tmp_path):
    from ogvla_model.session import find_sessions

    s = Session(session_dir)
    frames = [k.frame for k in s.keyframes()]  # [2, 4, 5]
    assert s.keyframe_after(0).position.tolist() == s.keyframes()[0].keyframe.position.tolist()
    assert s.keyframe_after(3).position.tolist() == s.keyframes()[1].keyframe.position.tolist()
    assert s.keyframe_after(frames[0]).position.tolist() == s.keyframes()[1].keyframe.position.tolist()
    assert s.keyframe_after(frames[-1]) is None
    (tmp_path / "not-a-session").mkdir()
    assert find_sessions([session_dir]) == [session_dir]
    assert find_sessions([session_dir.parent, tmp_path / "missing"]) == [session_dir]
