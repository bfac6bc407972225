"""The LLM: a causal LM from transformers (Llama architecture, as Vicuna) with LoRA (peft).

Input: <s> Prompt(l) <view>x4 <img0..3> response </s>. Each <view> position takes that view's
projected CLS embedding; the hidden states at the four image tokens are the action embeddings the
image generator is conditioned on; the response is trained with the LM loss. LoRA adapts the
attention projections; the rows of the new special tokens are trained too.
"""

from __future__ import annotations

import torch
from peft import LoraConfig, get_peft_model
from torch import nn
from transformers import LlamaConfig, LlamaForCausalLM

from .tokenizer import BOS, EOS, IMAGE_TOKENS, PAD, VIEW


class LanguageModel(nn.Module):
    def __init__(self, config: dict, special: dict[str, int], vocab_size: int, lora_rank: int, lora_alpha: int,
                 lora_targets: tuple[str, ...], modules_to_save: tuple[str, ...] = ()):
        super().__init__()
        cfg = LlamaConfig(**{**config, "vocab_size": vocab_size}, pad_token_id=special[PAD],
                          bos_token_id=special[BOS], eos_token_id=special[EOS])
        base = LlamaForCausalLM(cfg)
        self.special = special
        self.hidden_size = cfg.hidden_size
        new_rows = [special[t] for t in (VIEW, *IMAGE_TOKENS)]
        lora = LoraConfig(r=lora_rank, lora_alpha=lora_alpha, target_modules=list(lora_targets), lora_dropout=0.0,
                          trainable_token_indices={"embed_tokens": new_rows}, modules_to_save=list(modules_to_save) or None)
        self.model = get_peft_model(base, lora)
        self.image_ids = torch.tensor([special[t] for t in IMAGE_TOKENS])

    def _embed(self, input_ids: torch.Tensor, view_embeds: torch.Tensor) -> torch.Tensor:
        embeds = self.model.get_input_embeddings()(input_ids)
        is_view = input_ids == self.special[VIEW]
        if int(is_view.sum()) != view_embeds.shape[0] * view_embeds.shape[1]:
            raise ValueError(f"the prompt holds {int(is_view.sum())} <view> tokens for {tuple(view_embeds.shape[:2])} views")
        return embeds.masked_scatter(is_view[..., None], view_embeds.to(embeds.dtype))

    @torch.no_grad()
    def respond(self, prefix_ids: torch.Tensor, view_embeds: torch.Tensor, max_tokens: int = 48) -> list[int]:
        """Greedy text after the image tokens: prefix_ids (1, L) ends with <img3>."""
        embeds = self._embed(prefix_ids, view_embeds)
        out: list[int] = []
        table = self.model.get_input_embeddings()
        for _ in range(max_tokens):
            logits = self.model(inputs_embeds=embeds).logits[0, -1]
            token = int(torch.argmax(logits))
            if token == self.special[EOS]:
                break
            out.append(token)
            embeds = torch.cat([embeds, table(torch.tensor([[token]], device=embeds.device))], dim=1)
        return out

    def forward(self, input_ids: torch.Tensor, attention_mask: torch.Tensor, view_embeds: torch.Tensor,
                labels: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor | None]:
        """input_ids (B, L) with V <view> and 4 image tokens each; view_embeds (B, V, H).
        Returns the image-token hidden states (B, 4, H) and the LM loss (None without labels)."""
        embeds = self._embed(input_ids, view_embeds)
        out = self.model(inputs_embeds=embeds, attention_mask=attention_mask, labels=labels, output_hidden_states=True)
        hidden = out.hidden_states[-1]
        pos = (input_ids[..., None] == self.image_ids.to(input_ids.device)).float().argmax(1)  # (B, 4)
        image_hidden = torch.gather(hidden, 1, pos[..., None].expand(-1, -1, hidden.shape[-1]))
        return image_hidden, out.loss
