"""The studio in a real browser (Playwright driving Debian's headless Chromium) and its server state."""

import json
import shutil
import urllib.request

import numpy as np
import pytest

from conftest import REPO, free_port, open_page
from ogvla_studio import connect
from ogvla_studio.client import PushError
from ogvla_studio.protocol import decode_observation, encode_observation


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    r = tmp_path_factory.mktemp("sessions")
    shutil.copytree(REPO / "sessions/sample-pickup", r / "sample-pickup")
    bad = r / "broken"
    bad.mkdir()
    (bad / "manifest.json").write_text('{"format": "ogvla-session", "version": 99}')
    return r


@pytest.fixture(scope="module")
def studio(root):
    from ogvla_studio.studio.app import Studio

    s = Studio(root, root / "sample-pickup", port=free_port(), push_port=free_port())
    yield s
    s.close()


def test_page_shows_the_sample_and_predicts_with_the_oracle(browser, studio, tmp_path):
    page, hosts = open_page(browser, studio)
    # server side: the sample's cloud, four views and the ground truth are loaded and sent
    assert studio.session.name == "sample-pickup" and len(studio.cloud) > 10_000
    assert studio.cloud_handle.points.shape[0] == len(studio.cloud)
    assert studio.views.rgb.shape == (4, 224, 224, 3) and studio.views.coverage["top"] > 0.5
    assert studio.gui_views.image.shape[0] > 400 and studio.gui_views.image.std() > 10
    page.get_by_text("sample-pickup").first.wait_for()

    page.get_by_role("tab", name="Predict").click()
    page.get_by_role("button", name="Predict").click()
    page.get_by_text("Error").first.wait_for(timeout=30_000)
    pred = studio.prediction
    assert pred is not None and studio.truth is not None
    assert np.linalg.norm(pred.keyframe.position - studio.truth.position) < 0.01
    assert pred.keyframe.gripper_open == studio.truth.gripper_open
    assert studio.gui_generated.image.std() > 10 and not studio.busy
    assert "Error** 0.0" in studio.gui_result.content
    page.screenshot(path=str(tmp_path / "studio.png"))
    assert (tmp_path / "studio.png").stat().st_size > 20_000
    assert set(hosts) == {f"127.0.0.1:{studio.server.get_port()}"}, hosts  # nothing leaves this machine
    page.close()


def test_a_bad_session_shows_a_notification_and_the_server_lives_on(browser, studio):
    page, _ = open_page(browser, studio)
    n = len(studio.errors)
    studio.gui_session.value = "broken"  # what choosing it in the dropdown does
    page.get_by_text("Could not open session").wait_for(timeout=10_000)
    assert "unknown format version 99" in studio.errors[n]
    assert studio.session.name == "sample-pickup"  # the previous scene is kept
    with pytest.raises(ValueError, match="not a session inside"):
        studio.open_session_by_name("../../etc")
    studio.gui_session.value = "sample-pickup"
    page.close()


def test_several_clients_see_the_same_frame(browser, studio):
    a, _ = open_page(browser, studio)
    b, _ = open_page(browser, studio)
    studio.show_frame(30)  # what moving the slider does
    for page in (a, b):
        page.get_by_text(f"frame 30/{len(studio.session) - 1}").first.wait_for(timeout=10_000)
    assert studio.frame_index == 30 and int(studio.gui_frame.value) == 30 and len(studio.server.get_clients()) >= 2
    studio.show_frame(0)
    a.close()
    b.close()


def test_second_click_does_not_queue_runs(studio):
    first = studio.request_predict()
    second = studio.request_predict()
    assert first is not None and second is None
    first.result(timeout=30)
    assert not studio.busy and studio.request_predict().result(timeout=30) is not None


def test_pushed_frames_appear_and_malformed_pushes_are_rejected(studio):
    from ogvla_model.session import Session

    client = connect(studio.push.url)
    obs = Session(REPO / "sessions/sample-pickup")[40]
    n0 = studio.pushed
    frame = client.push(obs)
    assert frame == n0 + 1 and studio.session is None
    assert studio.observation.frames[0].rgb.tobytes() == obs.frames[0].rgb.tobytes()
    assert "live frame" in studio.gui_info.content
    with pytest.raises(PushError, match="not an npz archive"):
        client.push_bytes(b"this is not an npz")
    bad = dict(np.load(__import__("io").BytesIO(encode_observation(obs))))
    bad["frontview.depth"] = bad["frontview.depth"][:10]
    buf = __import__("io").BytesIO()
    np.savez(buf, **bad)
    with pytest.raises(PushError, match=r"camera 'frontview': depth shape"):
        client.push_bytes(buf.getvalue())
    assert client.push(obs) == frame + 1  # the stream goes on
    status = json.loads(urllib.request.urlopen(studio.push.url).read())
    assert status["frames"] >= 2
    studio.load_session(REPO / "sessions/sample-pickup")


def test_protocol_round_trip_and_refuses_pickles():
    from ogvla_model.synthetic import tabletop_observation

    obs = tabletop_observation(0, 32)
    back = decode_observation(encode_observation(obs))
    assert back.camera_names == obs.camera_names and back.instruction == obs.instruction
    np.testing.assert_array_equal(back.frames[1].depth, obs.frames[1].depth)
    buf = __import__("io").BytesIO()
    np.savez(buf, cameras=np.array([object()], dtype=object))
    with pytest.raises(ValueError, match="without pickles"):
        decode_observation(buf.getvalue())
    buf = __import__("io").BytesIO()
    np.savez(buf, cameras=np.array(["a"]))
    with pytest.raises(ValueError, match=r"camera 'a': missing field"):
        decode_observation(buf.getvalue())


def test_recording_the_live_stream_writes_a_session(studio, root):
    from ogvla_model.session import Session

    sample = Session(REPO / "sessions/sample-pickup")
    studio.gui_record.value = True
    try:
        client = connect(studio.push.url)
        for i in (5, 6, 7):
            client.push(sample[i])
    finally:
        studio.gui_record.value = False
    rec = Session(studio.live_writer.root)
    assert rec.root.parent == root and len(rec) == 3
    np.testing.assert_array_equal(rec[2].frames[0].rgb, sample[7].frames[0].rgb)
    studio.live_writer = None
    studio.load_session(REPO / "sessions/sample-pickup")


@pytest.mark.sim
def test_live_simulator_closed_loop_in_the_studio(studio):
    pytest.importorskip("robosuite")
    studio.gui_seed.value = 100_003
    errors = len(studio.errors)
    studio.sim_reset()
    rest = studio.sim[0].state().object_position[2]
    t0 = studio.observation.timestamp
    studio.sim_step()  # the Step button: time moves on, the arm holds still
    assert studio.observation.timestamp == pytest.approx(t0 + 10 / studio.sim[0].control_freq)
    for _ in range(3):  # pre-grasp, grasp, lift: predict with the oracle, then execute
        assert studio.request_predict().result(timeout=60) is not None
        studio.sim_execute()
    lifted = studio.sim[0].state().object_position[2] - rest
    assert lifted == pytest.approx(studio.sim[0].goal, abs=0.05)
    assert "live frame" in studio.gui_info.content and len(studio.errors) == errors
    studio.load_session(REPO / "sessions/sample-pickup")


def test_checkpoint_policy_in_the_studio(studio, tmp_path):
    """A checkpoint folder as the policy: a missing one is a notification, a real one predicts."""
    from ogvla_model.network import checkpoint
    from ogvla_model.network.config import tiny
    from ogvla_model.network.train import new_model

    studio.gui_policy.value = "checkpoint"
    studio.checkpoints_root = tmp_path
    try:
        studio.gui_checkpoint.value = "missing"
        n = len(studio.errors)
        assert studio.request_predict().result(timeout=30) is None
        assert "not a checkpoint folder" in studio.errors[n]
        studio.gui_checkpoint.value = "../../etc"  # a path from the browser stays inside its root
        assert studio.request_predict().result(timeout=30) is None
        assert "is not a checkpoint inside" in studio.errors[n + 1]
        checkpoint.save(new_model(tiny(), ["raise the cube 10 cm above the table"]), tmp_path / "ck")
        studio.gui_checkpoint.value = "ck"
        studio.gui_steps.value = 2
        pred = studio.request_predict().result(timeout=120)
        assert pred is not None and pred.images.shape == (4, 64, 64, 3)
        assert studio.gui_generated.image is not None and "Predicted" in studio.gui_result.content
    finally:
        studio.gui_policy.value = "oracle"
