"""OG-VLA: visual encoder -> LLM with image tokens -> image generator (paper §3, Fig. 2).

    views ──VisualEncoder──► CLS, patches
    CLS ──input projection──► <view> tokens ─┐
    Prompt(l) ───────────────────────────────┴► LLM ──► hidden at <img0..3> ──output projection──► e_a
    e_a + CLIP(Prompt(l)), patches, the view ──► ImageGenerator ──► one annotated image per view
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from tokenizers import Tokenizer
from torch import nn
from transformers import CLIPTextConfig, CLIPTextModel

from .config import OGVLAConfig
from .generator import ImageGenerator
from .language import LanguageModel
from .prompt import prompt, response
from .tokenizer import BOS, EOS, IMAGE_TOKENS, PAD, VIEW, special_ids
from .vision import VisualEncoder


@dataclass
class Batch:
    views: torch.Tensor  # (B, V, 3, H, W) float in [0, 1]
    input_ids: torch.Tensor  # (B, L)
    attention_mask: torch.Tensor
    labels: torch.Tensor  # -100 outside the response
    text_ids: torch.Tensor  # (B, T) for the CLIP text encoder
    text_mask: torch.Tensor
    targets: torch.Tensor | None = None  # (B, V, 3, H, W) float in [0, 1]

    def to(self, device) -> "Batch":
        return Batch(*(None if x is None else x.to(device) for x in (
            self.views, self.input_ids, self.attention_mask, self.labels, self.text_ids, self.text_mask, self.targets)))


def to_tensor(images: np.ndarray) -> torch.Tensor:
    """(..., H, W, 3) uint8 -> (..., 3, H, W) float in [0, 1]."""
    return torch.from_numpy(np.ascontiguousarray(images)).movedim(-1, -3).float() / 255.0


def to_uint8(images: torch.Tensor) -> np.ndarray:
    """(..., 3, H, W) float in [-1, 1] -> (..., H, W, 3) uint8."""
    return ((images.clamp(-1, 1) + 1) * 127.5).round().to(torch.uint8).movedim(-3, -1).cpu().numpy()


class OGVLA(nn.Module):
    def __init__(self, cfg: OGVLAConfig, tokenizer: Tokenizer):
        super().__init__()
        self.cfg = cfg
        self.tokenizer = tokenizer
        self.special = special_ids(tokenizer)
        vocab = tokenizer.get_vocab_size()
        self.vision = VisualEncoder(cfg.vision)
        self.llm = LanguageModel(cfg.llm, self.special, vocab, cfg.lora_rank, cfg.lora_alpha, cfg.lora_targets,
                                 cfg.lora_modules_to_save)
        self.text_encoder = CLIPTextModel(CLIPTextConfig(**{**cfg.text, "vocab_size": vocab}, pad_token_id=self.special[PAD],
                                                         bos_token_id=self.special[BOS], eos_token_id=self.special[EOS]))
        self.text_encoder.requires_grad_(False)  # SD's CLIP text encoder stays as it is
        self.input_projection = nn.Linear(self.vision.hidden_size, self.llm.hidden_size)
        self.output_projection = nn.Linear(self.llm.hidden_size, self.llm.hidden_size)
        self.generator = ImageGenerator(cfg, self.vision.hidden_size, self.llm.hidden_size, int(cfg.text["hidden_size"]))

    # --- inputs --------------------------------------------------------------------------
    def tokenize(self, instructions: list[str], steps: list[int] | None = None) -> dict[str, torch.Tensor]:
        """LLM sequences <s> prompt <view>xV <img0..3> response </s>, right-padded, and CLIP text ids."""
        sp, v = self.special, len(self.cfg.views)
        seqs, labels, texts = [], [], []
        for i, ins in enumerate(instructions):
            p = self.tokenizer.encode(prompt(ins)).ids[: self.cfg.max_prompt_tokens]
            r = self.tokenizer.encode(response(ins, steps[i] if steps else 1)).ids + [sp[EOS]]
            head = [sp[BOS], *p, *[sp[VIEW]] * v, *[sp[t] for t in IMAGE_TOKENS]]
            seqs.append(head + r)
            labels.append([-100] * len(head) + r)
            texts.append(p[: int(self.cfg.text["max_position_embeddings"]) - 1] + [sp[EOS]])

        def pad(rows, value):
            n = max(len(r) for r in rows)
            return torch.tensor([r + [value] * (n - len(r)) for r in rows]), torch.tensor([[1] * len(r) + [0] * (n - len(r)) for r in rows])

        ids, mask = pad(seqs, sp[PAD])
        lab, _ = pad(labels, -100)
        tids, tmask = pad(texts, sp[PAD])
        return {"input_ids": ids, "attention_mask": mask, "labels": lab, "text_ids": tids, "text_mask": tmask}

    def make_batch(self, views: np.ndarray, instructions: list[str], targets: np.ndarray | None = None,
                   steps: list[int] | None = None) -> Batch:
        """views, targets (B, V, H, W, 3) uint8."""
        t = self.tokenize(instructions, steps)
        return Batch(to_tensor(views), t["input_ids"], t["attention_mask"], t["labels"], t["text_ids"], t["text_mask"],
                     None if targets is None else to_tensor(targets))

    # --- the network ---------------------------------------------------------------------
    def encode(self, batch: Batch) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None]:
        cls, patches = self.vision(batch.views)
        hidden, lm_loss = self.llm(batch.input_ids, batch.attention_mask, self.input_projection(cls), batch.labels)
        actions = self.output_projection(hidden)
        text = self.text_encoder(input_ids=batch.text_ids, attention_mask=batch.text_mask).pooler_output
        return actions, text, cls, patches, lm_loss

    def forward(self, batch: Batch, generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        """Training losses: diffusion (+ weighted LM loss on the response)."""
        if batch.targets is None:
            raise ValueError("training needs target images")
        actions, text, cls, patches, lm_loss = self.encode(batch)
        keep = (torch.rand(actions.shape[0], generator=generator) >= self.cfg.condition_dropout).float().to(actions.device)
        context = self.generator.context(actions, text, cls, patches, keep)
        diffusion = self.generator.loss(batch.targets * 2 - 1, batch.views * 2 - 1, context, generator)
        total = diffusion + self.cfg.lm_loss_weight * lm_loss
        return {"loss": total, "diffusion": diffusion.detach(), "lm": lm_loss.detach()}

    @torch.no_grad()
    def generate(self, batch: Batch, steps: int = 100, guidance: float = 7.0, seed: int = 0, progress=None) -> np.ndarray:
        """(B, V, H, W, 3) uint8 generated images (paper: 100 DDIM steps, guidance 7.0)."""
        actions, text, cls, patches, _ = self.encode(batch)
        ones = torch.ones(actions.shape[0], device=actions.device)
        context = self.generator.context(actions, text, cls, patches, ones)
        uncond = self.generator.context(actions, text, cls, patches, 0 * ones)
        g = torch.Generator(device="cpu").manual_seed(seed)
        out = self.generator.sample(batch.views * 2 - 1, context, uncond, steps, guidance, g, progress)
        return to_uint8(out)

    @torch.no_grad()
    def respond(self, batch: Batch, max_tokens: int = 48) -> str:
        """The LLM's text response for the first sample (the appendix's sentence once trained)."""
        ids = batch.input_ids[:1]
        last = self.special[IMAGE_TOKENS[-1]]
        end = int((ids[0] == last).nonzero()[0]) + 1
        cls, _ = self.vision(batch.views[:1])
        tokens = self.llm.respond(ids[:, :end], self.input_projection(cls), max_tokens)
        return self.tokenizer.decode(tokens)

    def parameter_counts(self) -> dict[str, int]:
        parts = {"vision": self.vision, "llm": self.llm, "text_encoder": self.text_encoder, "unet": self.generator.unet,
                 "projections": nn.ModuleList([self.input_projection, self.output_projection])}
        if self.generator.vae is not None:
            parts["vae"] = self.generator.vae
        counts = {k: sum(p.numel() for p in m.parameters()) for k, m in parts.items()}
        counts["trainable"] = sum(p.numel() for p in self.parameters() if p.requires_grad)
        return counts
