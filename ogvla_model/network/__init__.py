"""The OG-VLA network (paper §3): one module per part.

    config.py     sizes and switches, the `tiny` and `paper` presets
    prompt.py     the paper's prompt and response text
    tokenizer.py  an offline byte-level BPE with the image and view tokens
    vision.py     visual encoder (CLIP vision tower, frozen)
    language.py   the LLM with image tokens and LoRA
    generator.py  the image generator (UNet2DConditionModel [+ AutoencoderKL], DDPM/DDIM)
    model.py      OGVLA: the parts wired together; training losses and generation
"""
