"""Every LLM request and its reply, stored by a key of (model, messages, options): a finished run
replays without a server, a crashed run resumes without asking again, and each result can be audited
prompt by prompt. One JSON line per entry, appended and flushed as it arrives."""

from __future__ import annotations

import hashlib
import json
import threading
from pathlib import Path


def request_key(model: str, messages: list[dict], options: dict) -> str:
    text = json.dumps({"model": model, "messages": messages, "options": options}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


class ResponseCache:
    """The entries of a JSONL file, by key; `put` appends one (a torn last line from a kill is skipped)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._replies: dict[str, str] = {}
        self._lock = threading.Lock()
        if self.path.is_file():
            for line in self.path.read_text().splitlines():
                try:
                    entry = json.loads(line)
                    self._replies[entry["key"]] = entry["reply"]
                except (ValueError, KeyError, TypeError):
                    continue

    def __len__(self) -> int:
        return len(self._replies)

    def get(self, key: str) -> str | None:
        return self._replies.get(key)

    def put(self, key: str, request: dict, reply: str) -> None:
        with self._lock:
            self._replies[key] = reply
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with open(self.path, "a") as sink:
                sink.write(json.dumps({"key": key, "request": request, "reply": reply}) + "\n")
