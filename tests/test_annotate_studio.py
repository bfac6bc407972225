"""The studio's Annotate tab: gizmo edits through viser's own message path, and a real browser."""

import asyncio
import json
import shutil
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import REPO, free_port, open_page


@pytest.fixture
def annotating(tmp_path):
    from ogvla_studio.studio.app import Studio

    root = tmp_path / "sessions"
    shutil.copytree(REPO / "sessions/sample-pickup", root / "rec")
    (root / "rec/keyframes.json").unlink()
    s = Studio(root, root / "rec", port=free_port())
    yield s, root / "rec/keyframes.json"
    s.close()


def saved(path):
    return json.loads(path.read_text())


def wait_for(predicate, timeout=10.0):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return False


def test_gizmo_drag_saves_the_pose_through_viser_callbacks(annotating):
    from viser import _messages

    studio, path = annotating
    panel = studio.annotate
    assert panel.suggestions == [40, 69, 103]
    panel.accept_all()
    assert [k["frame"] for k in saved(path)["keyframes"]] == [40, 69, 103]
    panel.go_to(69)
    assert panel.selected == 69 and panel.gizmo is not None
    before = np.array(saved(path)["keyframes"][1]["position"])
    target = before + [0.02, -0.01, 0.03]
    q = Rotation.from_euler("z", 20, degrees=True) * Rotation.from_quat(saved(path)["keyframes"][1]["quaternion"])
    x, y, z, w = q.as_quat()
    scene = studio.server.scene
    hotspots_before = studio.gui_generated.image.copy()
    # what the browser sends while dragging and on release
    asyncio.run(scene._handle_transform_controls_updates(0, _messages.TransformControlsUpdateMessage(
        panel.gizmo.name, (w, x, y, z), tuple(target), owner=scene._owner_id)))
    assert wait_for(lambda: not np.array_equal(studio.gui_generated.image, hotspots_before))  # live hotspots
    assert np.allclose(saved(path)["keyframes"][1]["position"], before)  # nothing saved while dragging
    asyncio.run(scene._handle_transform_controls_drag_end(0, _messages.TransformControlsDragEndMessage(
        panel.gizmo.name, owner=scene._owner_id)))
    assert wait_for(lambda: np.allclose(saved(path)["keyframes"][1]["position"], target, atol=1e-6))
    kf = saved(path)["keyframes"][1]
    assert np.degrees((Rotation.from_quat(kf["quaternion"]).inv() * q).magnitude()) < 1e-4
    # undo restores the saved pose
    panel.store.undo()
    assert np.allclose(saved(path)["keyframes"][1]["position"], before)
    assert studio.errors == []


def test_browser_click_marks_a_keyframe_that_persists_and_the_other_tab_is_told(browser, annotating):
    studio, path = annotating
    page, hosts = open_page(browser, studio)
    other, _ = open_page(browser, studio)
    page.get_by_role("tab", name="Annotate").click()
    page.get_by_role("button", name="Add keyframe here").click()
    assert wait_for(lambda: path.exists() and [k["frame"] for k in saved(path)["keyframes"]] == [0])
    kf = saved(path)["keyframes"][0]
    assert np.allclose(kf["position"], studio.session.trajectory.position[0])
    assert wait_for(lambda: "Saved revision 1" in studio.annotate.gui_saved.content)
    other.get_by_text("Annotation changed").first.wait_for(timeout=10_000)  # the other tab hears of it
    page.get_by_role("button", name="Accept all suggestions").click()
    assert wait_for(lambda: [k["frame"] for k in saved(path)["keyframes"]] == [0, 40, 69, 103])
    page.get_by_role("button", name="Undo").click()
    assert wait_for(lambda: [k["frame"] for k in saved(path)["keyframes"]] == [0])
    assert set(hosts) == {f"127.0.0.1:{studio.server.get_port()}"}
    page.close()
    other.close()


def test_a_revision_saved_elsewhere_is_picked_up_and_announced(annotating):
    from ogvla_studio.annotation import AnnotationStore

    studio, path = annotating
    studio.annotate.accept_all()
    script = AnnotationStore(path.parent, "script")
    script.commit(script.current.delete(40))
    assert wait_for(lambda: studio.annotate.current.frames == [69, 103], timeout=5)
    # the studio's next edit is saved on top of the script's revision, not over it unknowingly
    studio.annotate.go_to(103)
    studio.annotate.delete_selected()
    assert [k["frame"] for k in saved(path)["keyframes"]] == [69]
    assert saved(path)["revision"] == 3


def test_a_recording_with_fewer_poses_than_frames_still_annotates(annotating):
    from ogvla_model.session import Session, Trajectory, write_trajectory

    studio, _ = annotating
    short = studio.root / "short"
    shutil.copytree(REPO / "sessions/sample-pickup", short)
    t = Session(short).trajectory
    write_trajectory(short, Trajectory(t.position[:80], t.quaternion[:80], t.gripper_open[:80]))
    studio.load_session(short)
    panel = studio.annotate
    assert "80 poses for 104 frames" in panel.gui_status.content
    assert panel.suggestions[:2] == [40, 69] and max(panel.suggestions) < 80
    panel.go_to(100)  # past the poses: shown, but no keyframe can go there
    with pytest.raises(ValueError, match="not usable"):
        panel.add_here()
    assert studio.errors == []
