"""Policies: anything with `predict(observation) -> Prediction`.

`Prediction` is what every policy returns (the oracle here, OG-VLA networks and remote servers
later): the decoded keyframe, the views it saw, the annotated images and the decoder's diagnostics.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np

from .cloud import PointCloud, Workspace, fuse
from .codec import CodecSpec, Decoded, decode, encode
from .codec.noise import corrupt
from .frame import Observation
from .keyframe import Keyframe
from .ortho import canonical_views
from .render import OrthoViews, render_views


@dataclass(frozen=True, eq=False)
class Prediction:
    keyframe: Keyframe
    views: OrthoViews  # the canonical views the policy saw
    images: np.ndarray  # (V, H, W, 3) uint8 annotated / generated images
    decoded: Decoded
    cloud: PointCloud | None = None
    text: str = ""


class Policy(Protocol):
    workspace: Workspace

    def predict(self, observation: Observation) -> Prediction: ...


def observe(observation: Observation, workspace: Workspace, resolution: int = 224, splat_radius: int = 1) -> tuple[PointCloud, OrthoViews]:
    """The shared front of every policy: fuse the frames and render the canonical views."""
    cloud = fuse(observation.frames, workspace)
    return cloud, render_views(cloud, canonical_views(workspace, resolution=resolution), splat_radius)


class OraclePolicy:
    """Takes the expert's next keyframe, draws it with the codec and decodes it back, so that every
    oracle step exercises the codec end to end."""

    def __init__(self, next_keyframe: Callable[[], Keyframe], workspace: Workspace,
                 spec: CodecSpec = CodecSpec(), resolution: int = 224, noise: float = 0.0, seed: int = 0):
        self.next_keyframe = next_keyframe
        self.workspace = workspace
        self.spec = spec
        self.resolution = resolution
        self.noise = noise  # > 0: blur and pixel noise of this sigma (0-1) before decoding
        self.rng = np.random.default_rng(seed)

    def predict(self, observation: Observation) -> Prediction:
        cloud, views = observe(observation, self.workspace, self.resolution)
        target = self.next_keyframe()
        images = encode(target, views.cameras, self.workspace, self.spec, views.rgb).images
        if self.noise > 0:
            images = corrupt(images, self.rng, self.noise)
        decoded = decode(images, views.cameras, self.spec, views.rgb)
        kf = Keyframe(decoded.keyframe.position, decoded.keyframe.quaternion, decoded.keyframe.gripper_open,
                      target.ignore_collisions)
        return Prediction(kf, views, images, decoded, cloud, text="oracle")


class OGVLAPolicy:
    """A trained OG-VLA network: fuse, render, generate the four annotated images, decode."""

    def __init__(self, checkpoint_dir, steps: int = 20, guidance: float = 7.0, seed: int = 0,
                 workspace: Workspace | None = None, combine: str = "product", eps: float = 1e-3, device: str = "cpu",
                 response_tokens: int = 48):
        from .network import checkpoint

        self.model = checkpoint.load(checkpoint_dir, device)
        self.cfg = self.model.cfg
        self.workspace = workspace
        self.steps, self.guidance, self.seed = steps, guidance, seed
        self.spec = CodecSpec(mode=self.cfg.codec_mode, combine=combine, eps=eps)
        self.device = device
        self.response_tokens = response_tokens  # 0: skip the text response

    def predict(self, observation: Observation, progress=None) -> Prediction:
        if self.workspace is None:
            raise ValueError("OGVLAPolicy needs a workspace (the session's or the simulator's)")
        cloud, views = observe(observation, self.workspace, self.cfg.image_size)
        batch = self.model.make_batch(views.rgb[None], [observation.instruction]).to(self.device)
        images = self.model.generate(batch, self.steps, self.guidance, self.seed, progress)[0]
        decoded = decode(images, views.cameras, self.spec, views.rgb)
        text = self.model.respond(batch, self.response_tokens) if self.response_tokens else ""
        return Prediction(decoded.keyframe, views, images, decoded, cloud, text=text)
