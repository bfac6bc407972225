"""The push protocol: an `Observation` as one npz body, and back (no pickle).

    POST <studio push url>/push   Content-Type: application/x-npz
    keys: "cameras" (names, unicode array), "instruction" (str), "timestamp" (float),
          per camera "<cam>.rgb" (H,W,3) uint8, "<cam>.depth" (H,W) float32 metres (or uint16
          with "depth_scale_m"), "<cam>.K" (3,3), "<cam>.T_world_cam" (4,4)
    answers 200 {"ok": true, "frame": n} or 400 {"ok": false, "error": "..."} (the field named)
"""

from __future__ import annotations

import io
import zipfile

import numpy as np

from ogvla_model.frame import Frame, Observation, depth_from_units

MAX_PUSH_BYTES = 64 * 1024 * 1024


def encode_observation(obs: Observation) -> bytes:
    arrays: dict[str, np.ndarray] = {
        "cameras": np.array(obs.camera_names),
        "instruction": np.array(obs.instruction),
        "timestamp": np.array(float(obs.timestamp)),
    }
    for f in obs.frames:
        arrays.update({f"{f.name}.rgb": f.rgb, f"{f.name}.depth": f.depth, f"{f.name}.K": f.K, f"{f.name}.T_world_cam": f.T_world_cam})
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def decode_observation(data: bytes) -> Observation:
    """Raises ValueError naming the field or camera for anything malformed."""
    if len(data) > MAX_PUSH_BYTES:
        raise ValueError(f"observation is {len(data)} bytes; the limit is {MAX_PUSH_BYTES}")
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as e:
        raise ValueError(f"body is not an npz archive without pickles ({e})") from None
    if "cameras" not in d:
        raise ValueError("field 'cameras' is missing")
    cams = [str(c) for c in np.atleast_1d(d["cameras"])]
    if not cams:
        raise ValueError("field 'cameras' is empty")
    scale = float(d["depth_scale_m"]) if "depth_scale_m" in d else None
    frames = []
    for cam in cams:
        missing = [k for k in ("rgb", "depth", "K", "T_world_cam") if f"{cam}.{k}" not in d]
        if missing:
            raise ValueError(f"camera '{cam}': missing field(s) {missing}")
        depth = depth_from_units(d[f"{cam}.depth"], scale, where=f"camera '{cam}'")
        frames.append(Frame(cam, d[f"{cam}.rgb"], depth, d[f"{cam}.K"], d[f"{cam}.T_world_cam"]))
    return Observation(tuple(frames), str(d.get("instruction", "")), float(d.get("timestamp", 0.0)))
