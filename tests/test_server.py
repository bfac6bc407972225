"""The model server on localhost (gradio on a real socket) and RemotePolicy against it."""

import urllib.request

import numpy as np
import pytest

from conftest import REPO, free_port
from ogvla_model.session import Session

SAMPLE = REPO / "sessions/sample-pickup"


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory):
    from ogvla_model.network import checkpoint
    from ogvla_model.network.config import tiny
    from ogvla_model.network.train import new_model

    path = tmp_path_factory.mktemp("ck") / "tiny"
    checkpoint.save(new_model(tiny(), [Session(SAMPLE).instruction]), path)
    return path


@pytest.fixture(scope="module")
def server(tiny_checkpoint):
    from ogvla_model.policy import OGVLAPolicy
    from ogvla_studio.server import build_app

    policy = OGVLAPolicy(tiny_checkpoint, steps=2, seed=3)
    app = build_app(policy, max_bytes=4_000_000)
    port = free_port()
    app.queue().launch(server_name="127.0.0.1", server_port=port, prevent_thread_lock=True, quiet=True,
                       max_file_size=4_000_000)
    yield f"http://127.0.0.1:{port}/", policy
    app.close()


def test_remote_policy_gets_the_local_keyframe_and_lossless_images(server, tiny_checkpoint):
    from ogvla_model.policy import OGVLAPolicy
    from ogvla_studio.remote import RemotePolicy

    url, _ = server
    s = Session(SAMPLE)
    obs = s.observation(0)
    local = OGVLAPolicy(tiny_checkpoint, steps=2, seed=3, workspace=s.workspace).predict(obs)
    remote = RemotePolicy(url, s.workspace).predict(obs)
    assert remote.images.shape == local.images.shape == (4, 64, 64, 3)
    assert np.array_equal(remote.images, local.images)  # PNG: not one value changed on the way
    assert np.allclose(remote.keyframe.position, local.keyframe.position, atol=1e-9)
    assert np.allclose(remote.keyframe.quaternion, local.keyframe.quaternion, atol=1e-9)
    assert remote.keyframe.gripper_open == local.keyframe.gripper_open
    assert np.allclose(remote.decoded.keyframe.position, local.keyframe.position, atol=1e-9)
    page = urllib.request.urlopen(url, timeout=10).read().decode()
    assert "OG-VLA model server" in page


def test_malformed_uploads_are_refused_and_the_server_keeps_serving(server, tmp_path):
    from gradio_client import Client, handle_file

    from ogvla_studio.protocol import encode_observation

    url, _ = server
    client = Client(url, verbose=False)
    s = Session(SAMPLE)
    ws = "[" + ", ".join(map(str, s.workspace.bounds)) + "]"

    def call(path, workspace=ws):
        return client.predict(handle_file(str(path)), "", workspace, api_name="/predict")

    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"this is not an npz archive")
    with pytest.raises(Exception, match="not an npz archive"):
        call(junk)
    obs = s.observation(0)
    bad = obs.frames[0]
    arrays = np.load(__import__("io").BytesIO(encode_observation(obs)))
    d = {k: arrays[k] for k in arrays.files}
    d[f"{bad.name}.depth"] = d[f"{bad.name}.depth"][:10]  # wrong shape
    wrong = tmp_path / "wrong.npz"
    np.savez(wrong, **d)
    with pytest.raises(Exception, match=f"camera '{bad.name}'"):
        call(wrong)
    big = tmp_path / "big.npz"
    big.write_bytes(np.random.default_rng(0).bytes(5_000_000))
    with pytest.raises(Exception, match="(?i)size|large|limit"):
        call(big)
    good = tmp_path / "good.npz"
    good.write_bytes(encode_observation(obs))
    with pytest.raises(Exception, match="field 'workspace'"):
        call(good, "[1, 2]")
    *files, info = call(good)  # still serving, and answers a good request
    assert len(files) == 4 and all(str(f).endswith(".png") for f in files)
    assert set(info) >= {"position", "quaternion", "gripper_open", "codec_mode"}


def test_eval_takes_a_model_server_url(server):
    from ogvla_studio.cli import _make_policy
    from ogvla_studio.remote import RemotePolicy, RemotePolicyError

    url, _ = server
    make = _make_policy(url, 224)

    class Source:
        workspace = Session(SAMPLE).workspace

    policy = make(Source(), None)
    assert isinstance(policy, RemotePolicy) and policy.workspace is Source.workspace
    with pytest.raises(RemotePolicyError, match="cannot reach"):
        RemotePolicy(f"http://127.0.0.1:{free_port()}/")


def test_the_studio_predicts_through_a_model_server(server, tmp_path):
    import shutil

    from ogvla_studio.studio.app import Studio

    url, _ = server
    shutil.copytree(SAMPLE, tmp_path / "s")
    studio = Studio(tmp_path, tmp_path / "s", port=free_port(), policy=url)
    try:
        assert studio.gui_policy.value == "remote" and studio.gui_remote.value == url
        pred = studio.request_predict().result(timeout=120)
        assert pred is not None and pred.images.shape == (4, 64, 64, 3) and "Predicted" in studio.gui_result.content
        studio.gui_remote.value = "file:///etc/passwd"
        assert studio.request_predict().result(timeout=30) is None
        assert "must start with http://" in studio.errors[-1]
    finally:
        studio.close()
