"""The model server: `ogvla-studio serve --checkpoint DIR [--host 127.0.0.1] [--port 7860]`.

A gradio app around one `OGVLAPolicy`, so a GPU box can serve a laptop's studio or eval
(`RemotePolicy(url)`). One API endpoint, `/predict`: an observation file (the push protocol's npz,
`ogvla_studio/protocol.py`), an instruction and the workspace (JSON, six numbers) in; the four
generated images as PNG (lossless: gradio's default is webp) and the decoded keyframe as JSON out.
A page with the same form comes with it. A malformed upload (not an npz, wrong shapes, too large)
is answered with an error naming the field; the server keeps serving.
"""

from __future__ import annotations

import json
import os
import threading
from dataclasses import replace
from pathlib import Path

import numpy as np

from ogvla_model.cloud import Workspace

from .protocol import MAX_PUSH_BYTES, decode_observation

os.environ.setdefault("GRADIO_ANALYTICS_ENABLED", "False")  # nothing leaves the machine


def parse_workspace(text: str) -> Workspace:
    try:
        return Workspace(tuple(json.loads(text)))
    except (json.JSONDecodeError, TypeError, ValueError) as e:
        raise ValueError(f"field 'workspace' must be JSON [xmin, ymin, zmin, xmax, ymax, zmax] in metres ({e})") from None


def keyframe_json(pred, codec_mode: str) -> dict:
    d = pred.decoded
    return {**pred.keyframe.to_json(), "confidence": float(d.confidence), "odd_views": list(d.odd_views),
            "views": [v.name for v in d.views], "codec_mode": codec_mode, "text": pred.text}


def build_app(policy, max_bytes: int = MAX_PUSH_BYTES, default_workspace: Workspace | None = None):
    import gradio as gr

    lock = threading.Lock()  # one network, one prediction at a time

    def predict(observation_file, instruction: str, workspace: str):
        if not observation_file:
            raise gr.Error("field 'observation': upload an observation .npz (ogvla_studio.protocol.encode_observation)")
        path = Path(observation_file)
        size = path.stat().st_size
        if size > max_bytes:
            raise gr.Error(f"field 'observation': {size} bytes; the limit is {max_bytes}")
        try:
            obs = decode_observation(path.read_bytes())
        except ValueError as e:
            raise gr.Error(f"field 'observation': {e}") from None
        try:
            ws = parse_workspace(workspace)
        except ValueError as e:
            raise gr.Error(str(e)) from None
        if instruction:
            obs = replace(obs, instruction=instruction)
        with lock:
            policy.workspace = ws
            try:
                pred = policy.predict(obs)
            except ValueError as e:  # e.g. frames that fuse to nothing inside the workspace
                raise gr.Error(f"prediction: {e}") from None
        return (*[np.ascontiguousarray(im) for im in pred.images], keyframe_json(pred, policy.cfg.codec_mode))

    ws_text = json.dumps(list(default_workspace.bounds)) if default_workspace else ""
    with gr.Blocks(title="OG-VLA model server", analytics_enabled=False) as app:
        gr.Markdown("# OG-VLA model server\nUpload an observation (`.npz`, the studio's push protocol), "
                    "an instruction and the workspace; get the four generated views and the decoded keyframe.")
        with gr.Row():
            f = gr.File(label="observation (.npz)", file_types=[".npz"], type="filepath")
            with gr.Column():
                ins = gr.Textbox(label="instruction (empty: the observation's)")
                ws = gr.Textbox(label="workspace [xmin, ymin, zmin, xmax, ymax, zmax]", value=ws_text)
                go = gr.Button("Predict", variant="primary")
        views = list(policy.cfg.views)
        with gr.Row():
            images = [gr.Image(label=v, format="png", type="numpy") for v in views]
        kf = gr.JSON(label="decoded keyframe")
        go.click(predict, [f, ins, ws], images + [kf], api_name="predict", concurrency_limit=1)
    return app


def serve(args) -> int:
    from .policies import is_remote, learned_policy

    if is_remote(args.checkpoint):
        raise ValueError(f"--checkpoint must be a checkpoint folder or 'demo', got the URL {args.checkpoint!r}")
    policy = learned_policy(args.checkpoint, args.steps, args.guidance)
    policy.seed = args.seed
    app = build_app(policy)
    print(f"ogvla-studio serve: {args.checkpoint} at http://{args.host}:{args.port}", flush=True)
    app.queue().launch(server_name=args.host, server_port=args.port, max_file_size=MAX_PUSH_BYTES, show_error=True,
                       quiet=True)
    return 0
