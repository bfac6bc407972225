"""Action <-> image codec: draw a keyframe as hotspots on the canonical views, and decode it back."""

from .augment import augment
from .decode import Decoded, ViewDiagnostics, decode, decode_heatmaps
from .draw_hotspots import ActionImages, check_encodable, encode
from .spec import IMAGE_MODES, CodecSpec

__all__ = ["ActionImages", "CodecSpec", "Decoded", "IMAGE_MODES", "ViewDiagnostics", "augment", "check_encodable",
           "decode", "decode_heatmaps", "encode"]
