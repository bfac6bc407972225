"""An annotation as an immutable value, and the store that saves every edit as it happens.

`Annotation` holds the keyframes (by frame), the instruction and the rejected suggestions; its
methods return edited copies, so undo/redo are stacks of values. `AnnotationStore` writes the
session's keyframes.json atomically (temp file, fsync, rename: `ogvla_model.atomic`) on every
commit, with a revision number and the editor's id. Several editors of one session (browser tabs
on two studios, a script) resolve by last write wins: an editor that saves over a revision it has
not seen, or that finds a newer one on disk, gets a `ConflictNotice` to show its user.
"""

from __future__ import annotations

import json
import time
import uuid
from dataclasses import dataclass, field, replace
from pathlib import Path

from ogvla_model import atomic
from ogvla_model.keyframe import Keyframe
from ogvla_model.session import AnnotatedKeyframe, SessionError, parse_keyframes

FILE = "keyframes.json"


@dataclass(frozen=True)
class Annotation:
    keyframes: tuple[AnnotatedKeyframe, ...] = ()  # ascending frames, one per frame
    instruction: str = ""
    rejected: frozenset[int] = field(default_factory=frozenset)  # suggestions the user turned down

    @property
    def frames(self) -> list[int]:
        return [k.frame for k in self.keyframes]

    def at(self, frame: int) -> AnnotatedKeyframe | None:
        return next((k for k in self.keyframes if k.frame == frame), None)

    def put(self, frame: int, keyframe: Keyframe) -> "Annotation":
        """Add a keyframe at `frame`, or replace the one there."""
        old = self.at(frame)
        item = AnnotatedKeyframe(int(frame), keyframe, old.instruction if old else None)
        kept = [k for k in self.keyframes if k.frame != frame]
        return replace(self, keyframes=tuple(sorted(kept + [item], key=lambda k: k.frame)),
                       rejected=self.rejected - {frame})

    def delete(self, frame: int) -> "Annotation":
        if self.at(frame) is None:
            raise ValueError(f"no keyframe at frame {frame}")
        return replace(self, keyframes=tuple(k for k in self.keyframes if k.frame != frame))

    def move(self, frame: int, to: int, keyframe: Keyframe | None = None) -> "Annotation":
        """Move the keyframe at `frame` to frame `to` (with `keyframe` as its new pose, if given)."""
        old = self.at(frame)
        if old is None:
            raise ValueError(f"no keyframe at frame {frame}")
        if to != frame and self.at(to) is not None:
            raise ValueError(f"frame {to} already has a keyframe")
        return self.delete(frame).put(to, keyframe or old.keyframe)

    def reject(self, frame: int) -> "Annotation":
        return replace(self, rejected=self.rejected | {int(frame)})

    def with_instruction(self, text: str) -> "Annotation":
        return replace(self, instruction=text)

    # --- file form -------------------------------------------------------------------
    def to_json(self) -> dict:
        items = []
        for k in self.keyframes:
            item = {"frame": k.frame, **k.keyframe.to_json()}
            if k.instruction or self.instruction:
                item["instruction"] = k.instruction or self.instruction
            items.append(item)
        return {"keyframes": items, "instruction": self.instruction, "rejected_suggestions": sorted(self.rejected)}

    @classmethod
    def from_json(cls, d: dict, where: str) -> "Annotation":
        if not isinstance(d, dict) or not isinstance(d.get("keyframes"), list):
            raise SessionError(f"{where}: expected {{\"keyframes\": [...]}}")
        default = str(d.get("instruction") or "")
        # a keyframe carrying the default instruction is stored with it, but does not own it
        out = [replace(k, instruction=None) if k.instruction == default else k for k in parse_keyframes(d["keyframes"], where)]
        rejected = d.get("rejected_suggestions", [])
        if not isinstance(rejected, list) or not all(isinstance(f, int) for f in rejected):
            raise SessionError(f"{where}: field 'rejected_suggestions' must be a list of frame numbers")
        return cls(tuple(sorted(out, key=lambda k: k.frame)), default, frozenset(rejected))


@dataclass(frozen=True)
class ConflictNotice:
    message: str
    revision: int
    editor: str


def read(path: Path) -> tuple[Annotation, int, str]:
    """(annotation, revision, editor) from keyframes.json; an absent file is revision 0."""
    if not path.exists():
        return Annotation(), 0, ""
    try:
        d = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise SessionError(f"{path}: not valid JSON ({e})") from None
    ann = Annotation.from_json(d, str(path))
    return ann, int(d.get("revision", 0)), str(d.get("editor", ""))


class AnnotationStore:
    """The saved annotation of one session folder, with undo/redo. Not thread-safe on its own:
    the studio serialises calls under its lock."""

    def __init__(self, session_root: str | Path, editor: str | None = None, default_instruction: str = ""):
        self.path = Path(session_root) / FILE
        self.editor = editor or uuid.uuid4().hex[:8]
        ann, self.revision, _ = read(self.path)
        self.current = ann if ann.instruction or not default_instruction else ann.with_instruction(default_instruction)
        self._undo: list[Annotation] = []
        self._redo: list[Annotation] = []

    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        return bool(self._redo)

    def commit(self, annotation: Annotation) -> ConflictNotice | None:
        """Make `annotation` current and save it now. Returns a notice when this overwrote a
        revision another editor saved since this one last read or wrote the file."""
        notice = self._save(annotation)
        self._undo.append(self.current)
        self._redo.clear()
        self.current = annotation
        return notice

    def undo(self) -> ConflictNotice | None:
        return self._travel(self._undo, self._redo, "undo")

    def redo(self) -> ConflictNotice | None:
        return self._travel(self._redo, self._undo, "redo")

    def _travel(self, source: list[Annotation], dest: list[Annotation], what: str) -> ConflictNotice | None:
        """Undo or redo: save the state on top of `source` (popped only once saved)."""
        if not source:
            raise ValueError(f"nothing to {what}")
        notice = self._save(source[-1])
        dest.append(self.current)
        self.current = source.pop()
        return notice

    def poll(self) -> ConflictNotice | None:
        """Pick up a revision another editor saved: it becomes current (undo can go back)."""
        try:
            ann, rev, editor = read(self.path)
        except SessionError:
            return None  # a foreign half-written file cannot happen (atomic), a foreign bad one is not ours to fix
        if rev == self.revision or editor == self.editor:
            return None
        self._undo.append(self.current)
        self._redo.clear()
        self.current, self.revision = ann, rev
        return ConflictNotice(f"another editor ({editor or 'unknown'}) saved revision {rev}; showing it now", rev, editor)

    def _save(self, annotation: Annotation) -> ConflictNotice | None:
        try:
            _, disk, other = read(self.path)
        except SessionError:
            disk, other = self.revision + 1, "unknown"
        notice = None
        if disk != self.revision:
            notice = ConflictNotice(f"revision {disk} by another editor ({other or 'unknown'}) was overwritten "
                                    "(last write wins)", disk, other)
        self.revision = max(disk, self.revision) + 1
        atomic.write_json(self.path, {**annotation.to_json(), "revision": self.revision, "editor": self.editor,
                                      "saved_at": time.time()})
        return notice
