"""`RemotePolicy(url)`: a policy whose network runs on an `ogvla-studio serve` box.

The observation goes up as the push protocol's npz; the four generated images come back as PNG
and are decoded here against views rendered here (fusion and rendering are deterministic, so they
are the views the server saw), which gives the studio its diagnostics. Selectable as a policy in
the studio and in `eval --policy http://HOST:PORT`.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

from ogvla_model.cloud import Workspace
from ogvla_model.codec import CodecSpec, decode
from ogvla_model.frame import Observation
from ogvla_model.keyframe import Keyframe
from ogvla_model.policy import Prediction, observe

from .protocol import encode_observation


class RemotePolicyError(RuntimeError):
    """The server refused the request or could not be reached; the message says which."""


class RemotePolicy:
    def __init__(self, url: str, workspace: Workspace | None = None, combine: str = "product", eps: float = 1e-3):
        from gradio_client import Client

        if not url.startswith(("http://", "https://")):
            raise ValueError(f"remote policy URL must start with http:// or https://, got {url!r}")
        self.url = url
        try:
            self.client = Client(url, verbose=False, download_files=tempfile.mkdtemp(prefix="ogvla-remote-"))
        except Exception as e:  # connection refused, not a gradio app, ...
            raise RemotePolicyError(f"{url}: cannot reach the model server ({type(e).__name__}: {e})") from None
        self.workspace = workspace
        self.combine, self.eps = combine, eps

    def predict(self, observation: Observation) -> Prediction:
        from gradio_client import handle_file

        if self.workspace is None:
            raise ValueError("RemotePolicy needs a workspace (the session's or the simulator's)")
        with tempfile.TemporaryDirectory(prefix="ogvla-remote-") as tmp:
            path = Path(tmp) / "observation.npz"
            path.write_bytes(encode_observation(observation))
            try:
                *files, info = self.client.predict(handle_file(str(path)), observation.instruction,
                                                   json.dumps(list(self.workspace.bounds)), api_name="/predict")
            except Exception as e:
                raise RemotePolicyError(f"{self.url}: {e}") from None
        images = np.stack([np.asarray(Image.open(f).convert("RGB")) for f in files])
        cloud, views = observe(observation, self.workspace, images.shape[1])
        spec = CodecSpec(mode=info["codec_mode"], combine=self.combine, eps=self.eps)
        decoded = decode(images, views.cameras, spec, views.rgb)
        kf = Keyframe.from_json(info, f"{self.url} response")
        return Prediction(kf, views, images, decoded, cloud, text=info.get("text", ""))
