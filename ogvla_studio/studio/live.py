"""Live frames for the studio: the simulator in closed loop, and observations pushed over HTTP."""

from __future__ import annotations

import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Callable

from ogvla_model.frame import Observation

from ..protocol import MAX_PUSH_BYTES, decode_observation


class PushReceiver:
    """A small HTTP server: POST /push with an npz observation (see `ogvla_studio.protocol`).
    Each accepted observation goes to `on_observation`, which returns its frame number; a
    malformed one gets a 400 with the reason and the receiver keeps serving."""

    def __init__(self, host: str, port: int, on_observation: Callable[[Observation], int]):
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):  # quiet: the studio logs what matters
                pass

            def _reply(self, code: int, payload: dict) -> None:
                body = json.dumps(payload).encode()
                self.send_response(code)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def do_GET(self):
                self._reply(200, {"ok": True, "push": "POST /push with an npz observation", "frames": outer.count})

            def do_POST(self):
                if self.path.rstrip("/") != "/push":
                    return self._reply(404, {"ok": False, "error": f"unknown path {self.path}; use /push"})
                try:
                    length = int(self.headers.get("Content-Length", "0"))
                except ValueError:
                    return self._reply(400, {"ok": False, "error": "bad Content-Length"})
                if length <= 0 or length > MAX_PUSH_BYTES:
                    return self._reply(400 if length <= 0 else 413, {"ok": False, "error": f"body of {length} bytes; expected 1..{MAX_PUSH_BYTES}"})
                try:
                    obs = decode_observation(self.rfile.read(length))
                    frame = on_observation(obs)
                except ValueError as e:
                    outer.rejected += 1
                    return self._reply(400, {"ok": False, "error": str(e)})
                outer.count += 1
                self._reply(200, {"ok": True, "frame": frame})

        self.count = 0
        self.rejected = 0
        self.httpd = ThreadingHTTPServer((host, port), Handler)
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True, name="push-receiver")
        self.thread.start()

    @property
    def url(self) -> str:
        host, port = self.httpd.server_address[:2]
        return f"http://{host}:{port}"

    def stop(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
