"""Keyframe annotation of recorded demonstrations: check a recording, suggest keyframes, edit and
save them durably. No UI here: the studio's Annotate tab calls these."""

from .document import Annotation, AnnotationStore, ConflictNotice
from .suggest import suggest_keyframes
from .validate import RecordingReport, check_recording

__all__ = ["Annotation", "AnnotationStore", "ConflictNotice", "RecordingReport", "check_recording", "suggest_keyframes"]
