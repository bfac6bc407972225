"""Visual encoder: each canonical view -> a CLS embedding and patch embeddings (frozen by default).

transformers' CLIP vision tower; at 224 px with 14 px patches it gives the paper's 256 patches.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn
from transformers import CLIPVisionConfig, CLIPVisionModel

CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)


class VisualEncoder(nn.Module):
    def __init__(self, config: dict, frozen: bool = True):
        super().__init__()
        self.model = CLIPVisionModel(CLIPVisionConfig(**config))
        self.size = int(config["image_size"])
        self.hidden_size = int(config["hidden_size"])
        self.register_buffer("mean", torch.tensor(CLIP_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(CLIP_STD).view(1, 3, 1, 1), persistent=False)
        self.frozen = frozen
        if frozen:
            self.model.requires_grad_(False)

    def forward(self, views: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """views (B, V, 3, H, W) in [0, 1] -> cls (B, V, D), patches (B, V, N, D)."""
        b, v = views.shape[:2]
        x = views.flatten(0, 1)
        if x.shape[-1] != self.size:
            x = F.interpolate(x, size=(self.size, self.size), mode="bilinear", align_corners=False)
        with torch.set_grad_enabled(not self.frozen and torch.is_grad_enabled()):
            hidden = self.model(pixel_values=(x - self.mean) / self.std).last_hidden_state
        hidden = hidden.unflatten(0, (b, v))
        return hidden[:, :, 0], hidden[:, :, 1:]
