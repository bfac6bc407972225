"""A small client for pushing observations to a running studio (e.g. from a robot's driver).

    import ogvla_studio
    studio = ogvla_studio.connect("http://127.0.0.1:8081")
    studio.push(observation)          # -> the frame number the studio gave it
"""

from __future__ import annotations

import json
import urllib.error
import urllib.request

from ogvla_model.frame import Observation

from .protocol import encode_observation


class PushError(RuntimeError):
    pass


class StudioClient:
    def __init__(self, url: str, timeout: float = 30.0):
        self.url = url.rstrip("/")
        self.timeout = timeout

    def push_bytes(self, body: bytes) -> int:
        req = urllib.request.Request(f"{self.url}/push", data=body, method="POST",
                                     headers={"Content-Type": "application/x-npz"})
        try:
            with urllib.request.urlopen(req, timeout=self.timeout) as r:
                return int(json.loads(r.read())["frame"])
        except urllib.error.HTTPError as e:
            try:
                msg = json.loads(e.read()).get("error", str(e))
            except ValueError:
                msg = str(e)
            raise PushError(f"studio rejected the observation: {msg}") from None

    def push(self, observation: Observation) -> int:
        return self.push_bytes(encode_observation(observation))


def connect(url: str, timeout: float = 30.0) -> StudioClient:
    return StudioClient(url, timeout)
