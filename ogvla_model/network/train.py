"""Training: `ogvla-studio train --data SESSIONS... --preset tiny --steps N --out DIR [--resume]`.

Built on accelerate, so the same loop runs on a CPU, one GPU or many (`accelerate launch -m
ogvla_studio.cli train ...`; for the paper preset add a DeepSpeed ZeRO-2 config, docs/MODEL.md).
The visual and text encoders stay frozen; the LLM trains through LoRA (and the new token rows),
the projections and the image generator fully.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from . import checkpoint
from .config import OGVLAConfig, preset
from .dataset import Samples
from .model import OGVLA
from .tokenizer import train_tokenizer


@dataclass
class TrainOptions:
    steps: int = 1000
    batch_size: int = 4
    lr: float = 3e-4
    weight_decay: float = 0.01
    save_every: int = 200
    seed: int = 0
    log_every: int = 10


def new_model(cfg: OGVLAConfig, instructions: list[str], seed: int = 0) -> OGVLA:
    torch.manual_seed(seed)
    return OGVLA(cfg, train_tokenizer(instructions=sorted(set(instructions))))


def train(samples: Samples, out: str | Path, cfg: OGVLAConfig | None = None, options: TrainOptions = TrainOptions(),
          resume: bool = False, progress: bool = True) -> dict:
    """Train on `samples`, checkpointing to `out` (the newest checkpoint is `out` itself)."""
    from accelerate import Accelerator

    out = Path(out)
    start, history = 0, []
    if resume and (out / "trainer.json").exists():
        model = checkpoint.load(out)
        model.train()
        state = json.loads((out / "trainer.json").read_text())
        start, history = int(state["step"]), state.get("history", [])
    else:
        if resume:
            raise ValueError(f"{out}: nothing to resume from (no trainer.json)")
        model = new_model(cfg or preset("tiny"), samples.instructions, options.seed)
    model.vision.eval()  # frozen parts stay in eval mode
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=options.lr, weight_decay=options.weight_decay)
    if start:
        checkpoint.load_optimizer(out, opt)
    acc = Accelerator(cpu=not torch.cuda.is_available())
    model, opt = acc.prepare(model, opt)
    core = acc.unwrap_model(model)
    rng = np.random.default_rng(options.seed + start)
    gen = torch.Generator().manual_seed(options.seed + start)
    bar = tqdm(range(start, options.steps), desc="train", disable=not progress or not acc.is_main_process,
               initial=start, total=options.steps)
    t0 = time.perf_counter()
    for step in bar:
        idx = rng.choice(len(samples), size=options.batch_size, replace=len(samples) < options.batch_size)
        batch = core.make_batch(samples.views[idx], [samples.instructions[i] for i in idx], samples.targets[idx],
                                [samples.steps[i] for i in idx]).to(acc.device)
        losses = model(batch, generator=gen)
        opt.zero_grad()
        acc.backward(losses["loss"])
        opt.step()
        record = {k: float(v.detach()) for k, v in losses.items()}
        bar.set_postfix(loss=f"{record['loss']:.4f}", diff=f"{record['diffusion']:.4f}")
        if step % options.log_every == 0 or step == options.steps - 1:
            history.append({"step": step, **record})
        done = step + 1
        if acc.is_main_process and (done % options.save_every == 0 or done == options.steps):
            checkpoint.save(core, out, opt, {"step": done, "history": history, "options": vars(options),
                                             "seconds": time.perf_counter() - t0})
    return {"steps": options.steps, "history": history, "out": str(out)}
