"""A byte-level BPE tokenizer that exists offline (trained here with `tokenizers` in seconds), with
the special tokens the model needs: padding, begin/end of sequence, the four image tokens and the
view placeholder where each view's CLS embedding enters the LLM."""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers

from .prompt import prompt, response

PAD, BOS, EOS, VIEW = "<pad>", "<s>", "</s>", "<view>"
IMAGE_TOKENS = tuple(f"<img{i}>" for i in range(4))
SPECIAL = (PAD, BOS, EOS, VIEW, *IMAGE_TOKENS)

_NUMBERS = ["zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten", "twenty", "thirty",
            "forty", "fifty", "hundred", "percent", "centimeters", "cm"]


def corpus(instructions: Iterable[str] = ()) -> list[str]:
    """Training text: the prompt and response templates around task instructions and numbers."""
    base = ["raise the cube {} cm above the table", "open the door {} percent", "pick up the red cube",
            "the bottle should be {} centimeters from the ground."]
    texts = []
    for n in list(range(0, 101, 5)) + _NUMBERS:
        for b in base:
            ins = b.format(n)
            texts += [prompt(ins), response(ins, 1), ins]
    for ins in instructions:
        texts += [prompt(ins), response(ins, 1)]
    return texts


def train_tokenizer(vocab_size: int = 1024, instructions: Iterable[str] = ()) -> Tokenizer:
    tok = Tokenizer(models.BPE(unk_token=None))
    tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    tok.decoder = decoders.ByteLevel()
    trainer = trainers.BpeTrainer(vocab_size=vocab_size, special_tokens=list(SPECIAL),
                                  initial_alphabet=pre_tokenizers.ByteLevel.alphabet(), show_progress=False)
    tok.train_from_iterator(corpus(instructions), trainer)
    return tok


def load_tokenizer(path: str | Path) -> Tokenizer:
    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: tokenizer file missing (a checkpoint needs its tokenizer.json)")
    tok = Tokenizer.from_file(str(path))
    missing = [t for t in SPECIAL if tok.token_to_id(t) is None]
    if missing:
        raise ValueError(f"{path}: tokenizer lacks the special tokens {missing}")
    return tok


def special_ids(tok: Tokenizer) -> dict[str, int]:
    return {t: tok.token_to_id(t) for t in SPECIAL}
