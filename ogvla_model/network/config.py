"""`OGVLAConfig`: every size and switch of the network, with the `tiny` and `paper` presets.

Component configs are the keyword arguments of the Hugging Face classes they build
(`CLIPVisionConfig`, `LlamaConfig`, `CLIPTextConfig`, `UNet2DConditionModel`, `AutoencoderKL`), so
a config file reads like the libraries' own. Validation raises ValueError naming the field.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..ortho import DEFAULT_VIEWS

CONFIG_VERSION = 1


@dataclass
class OGVLAConfig:
    preset: str = "tiny"
    image_size: int = 64  # the canonical views the model sees and draws
    views: tuple[str, ...] = DEFAULT_VIEWS
    codec_mode: str = "reconstruction"  # the paper reports reconstruction
    vision: dict[str, Any] = field(default_factory=dict)  # CLIPVisionConfig
    llm: dict[str, Any] = field(default_factory=dict)  # LlamaConfig (vocab_size set by the tokenizer)
    text: dict[str, Any] = field(default_factory=dict)  # CLIPTextConfig (vocab_size set by the tokenizer)
    unet: dict[str, Any] = field(default_factory=dict)  # UNet2DConditionModel
    vae: dict[str, Any] | None = None  # AutoencoderKL; None: the UNet works in pixel space
    concat_input_view: bool = True  # InstructPix2Pix-style: the input view (latent) joins the UNet input
    tiling: bool = False  # ablation: one 2x2 tiled image instead of one image per view
    lora_rank: int = 8
    lora_alpha: int = 16
    lora_targets: tuple[str, ...] = ("q_proj", "k_proj", "v_proj", "o_proj")
    lora_modules_to_save: tuple[str, ...] = ()  # trained in full beside LoRA (tiny: the randomly initialised head)
    condition_dropout: float = 0.1  # classifier-free guidance
    lm_loss_weight: float = 0.1
    prediction_type: str = "v_prediction"
    beta_schedule: str = "squaredcos_cap_v2"
    num_train_timesteps: int = 1000
    max_prompt_tokens: int = 160
    version: int = CONFIG_VERSION

    def __post_init__(self) -> None:
        self.views = tuple(self.views)
        self.lora_targets = tuple(self.lora_targets)
        self.lora_modules_to_save = tuple(self.lora_modules_to_save)
        if self.image_size <= 0 or self.image_size % 8:
            raise ValueError(f"config field 'image_size' must be a positive multiple of 8, got {self.image_size}")
        if len(self.views) != 4 and self.tiling:
            raise ValueError("config field 'tiling' needs exactly four views")
        if not 0.0 <= self.condition_dropout < 1.0:
            raise ValueError(f"config field 'condition_dropout' must be in [0, 1), got {self.condition_dropout}")
        if self.prediction_type not in ("v_prediction", "epsilon"):
            raise ValueError(f"config field 'prediction_type' must be 'v_prediction' or 'epsilon', got {self.prediction_type!r}")
        for name in ("vision", "llm", "text", "unet"):
            if not isinstance(getattr(self, name), dict) or not getattr(self, name):
                raise ValueError(f"config field '{name}' must be a non-empty mapping of the component's arguments")
        if self.version != CONFIG_VERSION:
            raise ValueError(f"config field 'version' is {self.version}; this code reads version {CONFIG_VERSION}")

    @property
    def latent_channels(self) -> int:
        return int(self.vae.get("latent_channels", 4)) if self.vae else 3

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, d: dict[str, Any], where: str = "config") -> "OGVLAConfig":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"{where}: unknown field(s) {unknown}")
        try:
            return cls(**d)
        except (TypeError, ValueError) as e:
            raise ValueError(f"{where}: {e}") from None

    @classmethod
    def load(cls, path: str | Path) -> "OGVLAConfig":
        path = Path(path)
        try:
            return cls.from_json(json.loads(path.read_text()), str(path))
        except json.JSONDecodeError as e:
            raise ValueError(f"{path}: not valid JSON ({e})") from None


def tiny() -> OGVLAConfig:
    """~5 M parameters, random init, 64 px pixel-space generator: trains on a 2-core CPU."""
    return OGVLAConfig(
        preset="tiny", image_size=64,
        vision=dict(hidden_size=64, intermediate_size=128, num_hidden_layers=2, num_attention_heads=4,
                    image_size=64, patch_size=8, projection_dim=64),
        llm=dict(hidden_size=128, intermediate_size=256, num_hidden_layers=2, num_attention_heads=4,
                 num_key_value_heads=4, max_position_embeddings=512),
        text=dict(hidden_size=64, intermediate_size=128, num_hidden_layers=2, num_attention_heads=4,
                  max_position_embeddings=128, projection_dim=64),
        # attention only at 16² and 8²: at 64² one self-attention layer costs seconds on a CPU
        unet=dict(sample_size=64, block_out_channels=(16, 32, 64, 64), layers_per_block=1,
                  down_block_types=("DownBlock2D", "DownBlock2D", "CrossAttnDownBlock2D", "CrossAttnDownBlock2D"),
                  up_block_types=("CrossAttnUpBlock2D", "CrossAttnUpBlock2D", "UpBlock2D", "UpBlock2D"),
                  cross_attention_dim=64, attention_head_dim=8, norm_num_groups=8),
        vae=None, lora_rank=16, lora_alpha=32,
        # a random base LLM: LoRA also on the MLPs, and the output head trained in full
        lora_targets=("q_proj", "k_proj", "v_proj", "o_proj", "gate_proj", "up_proj", "down_proj"),
        lora_modules_to_save=("lm_head",),
    )


def paper() -> OGVLAConfig:
    """The paper's sizes: CLIP ViT-L/14-class encoder (224 px, 256 patches), Vicuna-7B-class LLM
    (Llama architecture), SD-1.5-class UNet and VAE. Weights come from local directories."""
    return OGVLAConfig(
        preset="paper", image_size=512,
        vision=dict(hidden_size=1024, intermediate_size=4096, num_hidden_layers=24, num_attention_heads=16,
                    image_size=224, patch_size=14, projection_dim=768),
        llm=dict(hidden_size=4096, intermediate_size=11008, num_hidden_layers=32, num_attention_heads=32,
                 num_key_value_heads=32, max_position_embeddings=4096, vocab_size=32000),
        text=dict(hidden_size=768, intermediate_size=3072, num_hidden_layers=12, num_attention_heads=12,
                  max_position_embeddings=77, projection_dim=768, vocab_size=49408),
        unet=dict(sample_size=64, block_out_channels=(320, 640, 1280, 1280), layers_per_block=2,
                  down_block_types=("CrossAttnDownBlock2D", "CrossAttnDownBlock2D", "CrossAttnDownBlock2D", "DownBlock2D"),
                  up_block_types=("UpBlock2D", "CrossAttnUpBlock2D", "CrossAttnUpBlock2D", "CrossAttnUpBlock2D"),
                  cross_attention_dim=768, attention_head_dim=8, norm_num_groups=32),
        vae=dict(block_out_channels=(128, 256, 512, 512), layers_per_block=2, latent_channels=4,
                 down_block_types=("DownEncoderBlock2D",) * 4, up_block_types=("UpDecoderBlock2D",) * 4, sample_size=512),
        lora_rank=128, lora_alpha=256,
    )


PRESETS = {"tiny": tiny, "paper": paper}


def preset(name: str) -> OGVLAConfig:
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; valid: {sorted(PRESETS)}")
    return PRESETS[name]()
