"""Keyframe annotation: suggestions, edits, durability, bad recordings, import and export."""

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from conftest import REPO
from ogvla_model.keyframe import Keyframe
from ogvla_model.session import Session, SessionError, write_trajectory
from ogvla_studio.annotation import Annotation, AnnotationStore, check_recording, suggest_keyframes
from ogvla_studio.annotation.document import read

SAMPLE = REPO / "sessions/sample-pickup"


@pytest.fixture
def recording(tmp_path):
    """The bundled simulator recording, without its keyframes (the expert's are kept aside)."""
    dst = tmp_path / "rec"
    shutil.copytree(SAMPLE, dst)
    (dst / "keyframes.json").rename(tmp_path / "expert.json")
    return dst


def expert_frames(tmp_path) -> list[int]:
    return [k["frame"] for k in json.loads((tmp_path / "expert.json").read_text())["keyframes"]]


def accept_suggestions(session: Session, store: AnnotationStore) -> Annotation:
    report = check_recording(session)
    ann = store.current
    t = session.trajectory
    for f in suggest_keyframes(t, report.timestamps, report.valid):
        ann = ann.put(f, Keyframe(t.position[f], t.quaternion[f], bool(t.gripper_open[f])))
    store.commit(ann)
    return ann


def test_accepted_suggestions_match_the_expert_keyframes_and_reload_identically(recording, tmp_path):
    s = Session(recording)
    store = AnnotationStore(recording, default_instruction=s.instruction)
    ann = accept_suggestions(s, store)
    expert = expert_frames(tmp_path)
    assert len(ann.frames) == len(expert) == 3
    assert all(abs(a - b) <= 2 for a, b in zip(ann.frames, expert)), (ann.frames, expert)
    # the accepted poses are where the expert's keyframes put the gripper (within the executor's tolerance)
    truth = json.loads((tmp_path / "expert.json").read_text())["keyframes"]
    for k, t in zip(ann.keyframes, truth):
        assert np.linalg.norm(k.keyframe.position - np.array(t["position"])) < 0.015
        assert k.keyframe.gripper_open == t["gripper_open"]
    # reload: the same annotation, readable by the session reader too
    again = AnnotationStore(recording)
    assert again.current.to_json() == ann.to_json()  # keyframes compare by value only in their JSON form
    assert [k.frame for k in Session(recording).keyframes()] == ann.frames
    assert Session(recording).keyframes()[0].instruction == s.instruction


def test_edits_undo_redo_and_conflicts_between_two_editors(recording):
    a, b = AnnotationStore(recording, "tab-a"), AnnotationStore(recording, "tab-b")
    kf = Keyframe([0.1, 0.0, 0.9], [0, 0, 0, 1], True)
    assert a.commit(a.current.put(10, kf)) is None
    assert a.commit(a.current.move(10, 12)) is None
    assert read(a.path)[0].frames == [12]
    a.undo()
    assert read(a.path)[0].frames == [10] and a.can_redo
    a.redo()
    assert read(a.path)[0].frames == [12]
    # b has not seen a's revisions: its save wins and says what it overwrote
    notice = b.commit(b.current.put(30, kf))
    assert notice is not None and "tab-a" in notice.message and "overwritten" in notice.message
    assert read(a.path)[0].frames == [30]
    # a picks b's revision up, and is told
    picked = a.poll()
    assert picked is not None and "tab-b" in picked.message and a.current.frames == [30]
    assert a.poll() is None
    with pytest.raises(ValueError, match="frame 31"):
        a.current.delete(31)


SAVE_LOOP = """
import sys
from ogvla_model.keyframe import Keyframe
from ogvla_studio.annotation import AnnotationStore
store = AnnotationStore(sys.argv[1], "loop")
i = 0
while True:
    i += 1
    ann = store.current.with_instruction(f"edit {i}").put(i % 50, Keyframe([i * 1e-3, 0, 1], [0, 0, 0, 1], i % 2 == 0))
    store.commit(ann)
    print(i, flush=True)
"""


def test_kill_9_during_a_save_loop_leaves_the_last_complete_annotation(recording):
    proc = subprocess.Popen([sys.executable, "-c", SAVE_LOOP, str(recording)], stdout=subprocess.PIPE, text=True, cwd=REPO)
    seen = 0
    deadline = time.time() + 60
    while seen < 40 and time.time() < deadline:  # let it save a few dozen times, then kill mid-stream
        seen = int(proc.stdout.readline() or seen)
    time.sleep(0.05 + np.random.default_rng().random() * 0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert seen >= 40
    ann, revision, editor = read(recording / "keyframes.json")  # parses: never half a file
    assert editor == "loop" and revision >= seen
    assert ann.instruction == f"edit {revision}"  # the file is one whole commit: its revision and its contents agree
    last = ann.at(revision % 50)
    assert last is not None and np.isclose(last.keyframe.position[0], revision * 1e-3)


def damaged_copy(recording: Path) -> Path:
    """Missing frame 5, frame 20's timestamp goes backwards, frame 30's quaternion has norm 1.3."""
    (recording / "frames/000005.npz").unlink()
    with np.load(recording / "frames/000020.npz") as z:
        d = dict(z)
    d["timestamp"] = np.float64(0.1)
    np.savez_compressed(recording / "frames/000020.npz", **d)
    t = Session(recording).trajectory
    q = t.quaternion.copy()
    q[30] *= 1.3
    write_trajectory(recording, type(t)(t.position, q, t.gripper_open))
    return recording


def test_bad_recordings_are_named_and_the_valid_part_is_still_annotated(recording, tmp_path):
    s = Session(damaged_copy(recording))
    report = check_recording(s)
    text = " | ".join(report.problems)
    assert "frame(s) 5 missing" in text and "timestamps not increasing at frame(s) 20" in text
    assert "'quaternion' is not unit at frame(s) 30" in text and "1.300" in text
    assert report.num_valid == len(s) - 3 and not report.valid[[5, 20, 30]].any() and report.images_ok
    ann = accept_suggestions(s, AnnotationStore(recording))
    assert all(abs(a - b) <= 2 for a, b in zip(ann.frames, expert_frames(tmp_path)))
    # depth stored as uint16 without a declared scale: the views are off, the trajectory still annotates
    m = json.loads((recording / "manifest.json").read_text())
    del m["depth_scale_m"]
    (recording / "manifest.json").write_text(json.dumps(m))
    report = check_recording(Session(recording))
    assert not report.images_ok and "depth_scale_m" in report.problems[-1] and "trajectory can still be annotated" in report.problems[-1]
    assert suggest_keyframes(Session(recording).trajectory, report.timestamps, report.valid) == ann.frames


def write_dump(src: Path, dst: Path, frames: int = 30) -> None:
    """A real-robot style folder dump of the sample: PNG/JPEG colour, uint16 mm depth PNGs, JSON cameras, CSV poses."""
    s = Session(src)
    obs0 = s.observation(0)
    cams = {f.name: {"K": f.K.tolist(), "T_world_cam": f.T_world_cam.tolist()} for f in obs0.frames}
    (dst).mkdir(parents=True)
    (dst / "cameras.json").write_text(json.dumps({"fps": 20, "instruction": s.instruction, "depth_scale_m": 0.001,
                                                  "workspace": list(s.workspace.bounds), "cameras": cams}))
    t = s.trajectory
    with (dst / "poses.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["frame", "timestamp", "x", "y", "z", "qx", "qy", "qz", "qw", "gripper_open"])
        for i in range(frames):
            obs = s.observation(i)
            for fr in obs.frames:
                (dst / fr.name / "rgb").mkdir(parents=True, exist_ok=True)
                (dst / fr.name / "depth").mkdir(parents=True, exist_ok=True)
                Image.fromarray(fr.rgb).save(dst / fr.name / "rgb" / f"{i:06d}.{'jpg' if fr.name == 'birdview' else 'png'}")
                Image.fromarray(np.round(np.where(fr.valid, fr.depth, 0) * 1000).astype(np.uint16)).save(dst / fr.name / "depth" / f"{i:06d}.png")
            q = t.quaternion[i] * (1.3 if i == 10 else 1.0)
            ts = obs.timestamp if i != 8 else 0.0
            w.writerow([i, ts, *t.position[i], *q, int(t.gripper_open[i])])
    (dst / "frontview/rgb/000005.png").unlink()


def test_folder_dump_imports_with_bad_frames_skipped_and_named(tmp_path):
    from ogvla_model.cloud import fuse
    from ogvla_studio.cli import main

    dump = tmp_path / "dump"
    write_dump(SAMPLE, dump)
    assert main(["import", str(dump), "--out", str(tmp_path / "imported")]) == 0
    s = Session(tmp_path / "imported")
    assert len(s) == 27 and len(s.trajectory) == 27
    problems = " | ".join(s.manifest["import_problems"])
    assert "frame 5: camera 'frontview': rgb image missing" in problems
    assert "frame 8: timestamp 0.0000 s is not after" in problems and "frame 10: quaternion norm 1.3000" in problems
    assert s.manifest["source_frames"][:6] == [0, 1, 2, 3, 4, 6]
    # depth survives the mm round trip, and the frames fuse into the same scene as the original
    orig, imp = Session(SAMPLE).observation(3), s.observation(3)
    d0, d1 = orig.frame("agentview").depth, imp.frame("agentview").depth
    assert np.abs(d0 - d1)[d0 > 0].max() <= 0.0006
    assert abs(len(fuse(imp.frames, s.workspace)) - len(fuse(orig.frames, s.workspace))) < 0.02 * len(fuse(orig.frames, s.workspace))
    # an undeclared depth scale is refused with the field named, unless given
    cams = json.loads((dump / "cameras.json").read_text())
    del cams["depth_scale_m"]
    (dump / "cameras.json").write_text(json.dumps(cams))
    r = subprocess.run([sys.executable, "-m", "ogvla_studio.cli", "import", str(dump), "--out", str(tmp_path / "b")],
                       capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 2 and "cameras.json: field 'depth_scale_m' is not declared" in r.stderr
    assert not (tmp_path / "b").exists()
    assert main(["import", str(dump), "--out", str(tmp_path / "c"), "--depth-scale-m", "0.001"]) == 0


def test_lerobot_export_reads_back_through_rerun(tmp_path):
    import rerun.experimental as rrx

    from ogvla_studio.cli import main

    second = tmp_path / "second"
    shutil.copytree(SAMPLE, second)
    store = AnnotationStore(second)
    store.commit(store.current.with_instruction("lift the red cube"))
    (second / "frames/000050.npz").unlink()  # an unusable frame is left out of the episode
    out = tmp_path / "lerobot"
    assert main(["export", str(SAMPLE), str(second), "--format", "lerobot", "--out", str(out)]) == 0
    info = json.loads((out / "meta/info.json").read_text())
    n = len(Session(SAMPLE))
    assert info["codebase_version"] == "v3.0" and info["total_episodes"] == 2 and info["total_frames"] == 2 * n - 1
    reader = rrx.LeRobotReader(out)
    assert reader.version == "v3" and reader.episodes() == [0, 1]
    for ep, (frames, task) in enumerate([(n, Session(SAMPLE).instruction), (n - 1, "lift the red cube")]):
        chunks = reader.stream(ep).to_chunks()
        by_path = {}
        for c in chunks:
            if c.timeline_names:
                by_path.setdefault(c.entity_path, []).append(c)
        assert sum(c.num_rows for c in by_path["/observation.state"]) == frames
        texts = {str(v) for c in by_path["/task"] for v in c.to_record_batch().column("TextDocument:text").to_pylist()}
        assert texts == {str([task])}
        assert {f"/observation.images.{cam}" for cam in Session(SAMPLE).cameras} <= set(by_path)
    # the action column is the annotated keyframe each frame heads to
    import pyarrow.parquet as pq

    data = pq.read_table(out / "data/chunk-000/file-000.parquet").to_pydict()
    kfs = Session(SAMPLE).keyframes()
    first = next(i for i, e in enumerate(data["episode_index"]) if e == 0)
    assert np.allclose(data["action"][first][:3], kfs[0].keyframe.position, atol=1e-6)
    at_kf = first + kfs[0].frame  # at a keyframe the action is the next one
    assert np.allclose(data["action"][at_kf][:3], kfs[1].keyframe.position, atol=1e-6) and data["is_keyframe"][at_kf] == 1
    assert sum(data["is_keyframe"][:n]) == len(kfs)
    assert main(["export", str(SAMPLE), "--format", "lerobot", "--out", str(out)]) == 2  # never over an export


def test_training_export_is_what_train_reads(tmp_path):
    from ogvla_model.network.dataset import Samples
    from ogvla_studio.cli import main

    out = tmp_path / "train-data"
    assert main(["export", str(SAMPLE), "--format", "training", "--out", str(out), "--augmentations", "1",
                 "--extra-states", "0.2"]) == 0
    samples = Samples.load(out)
    kfs = Session(SAMPLE).keyframes()
    meta = json.loads((out / "dataset.json").read_text())
    assert meta["extra_fraction"] == 0.2 and meta["samples"] == len(samples)
    assert len(samples) > 2 * len(kfs) and samples.views.shape[1:] == (4, 64, 64, 3)
    assert sorted(set(samples.steps)) == [1, 2, 3] and set(samples.instructions) == {Session(SAMPLE).instruction}
    # the targets carry the hotspots: they differ from the views
    assert np.abs(samples.targets.astype(int) - samples.views).max() > 100
    (out / "dataset.json").write_text("{}")
    with pytest.raises(ValueError, match="dataset.json: field 'instructions'"):
        Samples.load(out)
    bare = tmp_path / "bare"
    shutil.copytree(SAMPLE, bare)
    (bare / "keyframes.json").unlink()
    from ogvla_studio.datasets.training_export import export_training

    with pytest.raises(ValueError, match="no annotated keyframes to export"):
        export_training([bare], tmp_path / "nothing")
    assert not (tmp_path / "nothing").exists()


def test_annotation_json_errors_name_the_field(recording):
    (recording / "keyframes.json").write_text('{"keyframes": [{"frame": 1}]}')
    with pytest.raises(SessionError, match=r"keyframes\[0\]: missing field"):
        AnnotationStore(recording)


def test_annotate_command_names_a_bad_session(tmp_path):
    from ogvla_studio.cli import main

    (tmp_path / "empty").mkdir()
    assert main(["annotate", str(tmp_path / "empty"), "--port", "0"]) == 2
