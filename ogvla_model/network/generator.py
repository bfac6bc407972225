"""Image generator: a diffusers UNet2DConditionModel (+ AutoencoderKL when configured) per view.

Conditioning (paper §3.2): cross-attention context = the action embeddings e_a (+ the CLIP text
encoding of the prompt, the paper's residual) followed by the view's own CLS and patch embeddings
(+ a learned embedding per view). With `concat_input_view` the input view (or its latent) is
concatenated to the noisy sample, InstructPix2Pix-style: the generator then only has to draw the
hotspots over a scene it is given, which is what reconstruction mode asks. Classifier-free
guidance drops e_a and the text (the scene conditioning stays). v-prediction with a cosine
schedule (measured to converge where epsilon-prediction had not in the same budget).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from diffusers import AutoencoderKL, DDIMScheduler, DDPMScheduler, UNet2DConditionModel
from torch import nn

from .config import OGVLAConfig


def tile(x: torch.Tensor) -> torch.Tensor:
    """(B, 4, C, H, W) -> (B, 1, C, 2H, 2W): front top / left right."""
    top = torch.cat([x[:, 0], x[:, 1]], dim=-1)
    bottom = torch.cat([x[:, 2], x[:, 3]], dim=-1)
    return torch.cat([top, bottom], dim=-2)[:, None]


def untile(x: torch.Tensor) -> torch.Tensor:
    h, w = x.shape[-2] // 2, x.shape[-1] // 2
    x = x[:, 0]
    return torch.stack([x[..., :h, :w], x[..., :h, w:], x[..., h:, :w], x[..., h:, w:]], dim=1)


class ImageGenerator(nn.Module):
    def __init__(self, cfg: OGVLAConfig, vision_dim: int, action_dim: int, text_dim: int):
        super().__init__()
        self.cfg = cfg
        c = cfg.latent_channels
        unet_args = dict(cfg.unet)
        if cfg.tiling:
            unet_args["sample_size"] = 2 * int(unet_args["sample_size"])
        self.unet = UNet2DConditionModel(in_channels=c * (2 if cfg.concat_input_view else 1), out_channels=c, **unet_args)
        self.vae = AutoencoderKL(**cfg.vae) if cfg.vae else None
        d = int(cfg.unet["cross_attention_dim"])
        self.visual_proj = nn.Linear(vision_dim, d)
        self.action_proj = nn.Linear(action_dim, d)
        self.text_proj = nn.Linear(text_dim, d)
        self.view_embed = nn.Parameter(torch.zeros(len(cfg.views), d))
        self.scheduler = DDPMScheduler(num_train_timesteps=cfg.num_train_timesteps, beta_schedule=cfg.beta_schedule,
                                       prediction_type=cfg.prediction_type, clip_sample=False)

    # --- latents -------------------------------------------------------------------------
    def to_latent(self, images: torch.Tensor) -> torch.Tensor:
        """(N, 3, H, W) in [-1, 1] -> latents (pixels themselves without a VAE)."""
        if self.vae is None:
            return images
        return self.vae.encode(images).latent_dist.sample() * self.vae.config.scaling_factor

    def from_latent(self, latents: torch.Tensor) -> torch.Tensor:
        if self.vae is None:
            return latents
        return self.vae.decode(latents / self.vae.config.scaling_factor).sample

    # --- conditioning --------------------------------------------------------------------
    def context(self, actions: torch.Tensor, text: torch.Tensor, cls: torch.Tensor, patches: torch.Tensor,
                keep: torch.Tensor) -> torch.Tensor:
        """actions (B, 4, A), text (B, T), cls (B, V, Dv), patches (B, V, N, Dv), keep (B,) 1 = conditioned.
        -> (B*V, 4 + 1 + N, D), or (B, 4 + V(1 + N), D) when tiling."""
        a = (self.action_proj(actions) + self.text_proj(text)[:, None]) * keep[:, None, None]
        scene = self.visual_proj(torch.cat([cls[:, :, None], patches], dim=2)) + self.view_embed[None, :, None]
        if self.cfg.tiling:
            return torch.cat([a, scene.flatten(1, 2)], dim=1)
        v = scene.shape[1]
        return torch.cat([a[:, None].expand(-1, v, -1, -1), scene], dim=2).flatten(0, 1)

    def _layout(self, x: torch.Tensor) -> torch.Tensor:
        """(B, V, C, H, W) -> the UNet's batch: one sample per view, or one tiled sample."""
        return tile(x).flatten(0, 1) if self.cfg.tiling else x.flatten(0, 1)

    def _unet_input(self, noisy: torch.Tensor, scene: torch.Tensor | None) -> torch.Tensor:
        return torch.cat([noisy, scene], dim=1) if scene is not None else noisy

    # --- training ------------------------------------------------------------------------
    def loss(self, targets: torch.Tensor, views: torch.Tensor, context: torch.Tensor,
             generator: torch.Generator | None = None) -> torch.Tensor:
        """targets, views (B, V, 3, H, W) in [-1, 1]; the diffusion loss."""
        x0 = self.to_latent(self._layout(targets))
        scene = self.to_latent(self._layout(views)) if self.cfg.concat_input_view else None
        noise = torch.randn(x0.shape, generator=generator, device=x0.device, dtype=x0.dtype)
        t = torch.randint(0, self.scheduler.config.num_train_timesteps, (x0.shape[0],), generator=generator, device=x0.device)
        noisy = self.scheduler.add_noise(x0, noise, t)
        pred = self.unet(self._unet_input(noisy, scene), t, encoder_hidden_states=context).sample
        target = self.scheduler.get_velocity(x0, noise, t) if self.cfg.prediction_type == "v_prediction" else noise
        return F.mse_loss(pred, target)

    # --- sampling ------------------------------------------------------------------------
    @torch.no_grad()
    def sample(self, views: torch.Tensor, context: torch.Tensor, uncond: torch.Tensor, steps: int, guidance: float,
               generator: torch.Generator | None = None, progress=None) -> torch.Tensor:
        """views (B, V, 3, H, W) in [-1, 1] -> generated (B, V, 3, H, W) in [-1, 1] (DDIM, guidance)."""
        b, v = views.shape[:2]
        scene = self.to_latent(self._layout(views)) if self.cfg.concat_input_view else None
        shape = scene.shape if scene is not None else self.to_latent(self._layout(views)).shape
        ddim = DDIMScheduler.from_config(self.scheduler.config)
        ddim.set_timesteps(steps)
        x = torch.randn(shape, generator=generator, device=views.device, dtype=views.dtype)
        for i, t in enumerate(ddim.timesteps):
            tt = torch.full((x.shape[0],), int(t), device=x.device)
            if guidance != 1.0:
                both = self.unet(self._unet_input(torch.cat([x, x]), None if scene is None else torch.cat([scene, scene])),
                                 torch.cat([tt, tt]), encoder_hidden_states=torch.cat([context, uncond])).sample
                cond, free = both.chunk(2)
                pred = free + guidance * (cond - free)
            else:
                pred = self.unet(self._unet_input(x, scene), tt, encoder_hidden_states=context).sample
            x = ddim.step(pred, t, x).prev_sample
            if progress is not None:
                progress(i + 1, steps)
        out = self.from_latent(x).clamp(-1, 1)
        return untile(out[:, None]) if self.cfg.tiling else out.unflatten(0, (b, v))
