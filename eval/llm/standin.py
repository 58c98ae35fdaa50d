"""A stand-in LLM server on 127.0.0.1 (a free port): the subset of the OpenAI-compatible API the client
uses (Ollama serves the same at /v1), answering with whatever `reply` returns. For the tests and the
client's overhead benchmark only: its answers are fixtures, never results."""

from __future__ import annotations

import json
import threading
import time
from contextlib import contextmanager
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer


class StandIn:
    def __init__(self):
        self.models = {"llama3.1:8b"}
        self.reply = lambda messages: "no reply set"
        self.delay_s = 0.0
        self.requests: list[dict] = []
        self.in_flight = self.most_in_flight = 0
        self.lock = threading.Lock()
        # A misbehaving server, for the client's failure paths: None (well-behaved), "invalid_json" (a 200
        # whose body is not JSON), "empty_choices" (a 200 with `choices: []`), "html" (a 200 HTML page, as a
        # proxy's error page), "hang" (no answer for `hang_s` seconds). `misbehave` requests misbehave, then
        # the server answers well (None: every request misbehaves).
        self.mode: str | None = None
        self.misbehave: int | None = None
        self.hang_s = 30.0
        self.misbehaved = 0
        self.stopped = threading.Event()  # set when the server stops: a hung request returns

    def _misbehaving(self) -> str | None:
        with self.lock:
            if self.mode is None or (self.misbehave is not None and self.misbehaved >= self.misbehave):
                return None
            self.misbehaved += 1
            return self.mode


def _handler(state: StandIn):
    class Handler(BaseHTTPRequestHandler):
        def log_message(self, *args):
            pass

        def _send(self, status: int, body, content_type: str = "application/json") -> None:
            data = body if isinstance(body, bytes) else json.dumps(body).encode()
            self.send_response(status)
            self.send_header("Content-Type", content_type)
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)

        def do_POST(self):
            body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
            if self.path != "/v1/chat/completions":
                return self._send(404, {"error": {"message": f"no route {self.path}"}})
            if body["model"] not in state.models:
                return self._send(
                    404, {"error": {"message": f"model '{body['model']}' not found", "type": "not_found_error"}}
                )
            with state.lock:
                state.requests.append(body)
                state.in_flight += 1
                state.most_in_flight = max(state.most_in_flight, state.in_flight)
            time.sleep(state.delay_s)
            mode = state._misbehaving()
            if mode == "hang":
                state.stopped.wait(state.hang_s)
            text = state.reply(body["messages"])
            with state.lock:
                state.in_flight -= 1
            reply = {
                "id": "standin",
                "object": "chat.completion",
                "created": 0,
                "model": body["model"],
                "choices": [{"index": 0, "finish_reason": "stop", "message": {"role": "assistant", "content": text}}],
            }
            if mode == "invalid_json":
                return self._send(200, b'{"id": "standin", "choices": [{"index": 0, "mess')
            if mode == "empty_choices":
                return self._send(200, {**reply, "choices": []})
            if mode == "html":
                page = b"<html><head><title>502 Bad Gateway</title></head><body>nginx</body></html>"
                return self._send(200, page, "text/html")
            self._send(200, reply)

    return Handler


class _QuietServer(ThreadingHTTPServer):
    def handle_error(self, request, client_address):
        pass  # a client that gave up on a hung request: its broken pipe is expected


@contextmanager
def running_standin():
    """(url, state) of a stand-in server running in a thread until the block ends."""
    state = StandIn()
    server = _QuietServer(("127.0.0.1", 0), _handler(state))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}", state
    finally:
        state.stopped.set()
        server.shutdown()
        server.server_close()
