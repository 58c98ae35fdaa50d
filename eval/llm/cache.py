"""Every LLM request and its reply, stored by a key of (server URL, model, messages, options): a finished
run replays without a server, a crashed run resumes without asking again, and each result can be audited
prompt by prompt. One JSON line per entry, appended and flushed as it arrives.

The key holds the server's URL, so a reply of one server is never replayed for another that serves a
model of the same name. Entries written before the URL was part of the key (their request has no "url")
miss for every server; they, and entries of other servers, are replayed only where no server answers at
all (`ResponseCache.any_server`, what `LLMClient` uses to replay a cache on a machine without a server).
A line that cannot be read (a torn write from a kill, a byte that is not UTF-8) is skipped and counted
(`skipped`), never the entries after it."""

from __future__ import annotations

import hashlib
import json
import re
import sys
import threading
from pathlib import Path

_ENTRY_START = re.compile(rb'\{"key": ')
_CONFLICT = object()  # any_server: several servers replied differently to one request


def server_url(url: str) -> str:
    """The server part of an LLM URL, as keys hold it: no trailing slash, no /v1 (Ollama's http://host:11434
    and http://host:11434/v1/ are one server)."""
    url = url.strip().rstrip("/")
    return url[: -len("/v1")] if url.endswith("/v1") else url


def request_key(model: str, messages: list[dict], options: dict, url: str | None = None) -> str:
    """The key of a request to `url` (None: the server-less key, as entries were keyed before the URL)."""
    request = {"model": model, "messages": messages, "options": options}
    if url is not None:
        request["url"] = server_url(url)
    return hashlib.sha256(json.dumps(request, sort_keys=True).encode()).hexdigest()


class CacheReadError(OSError):
    """The cache file exists but cannot be read (not a file, no permission)."""


class ResponseCache:
    """The entries of a JSONL file, by key; `put` appends one on a line of its own."""

    def __init__(self, path: str | Path, warn: bool = True):
        self.path = Path(path)
        self._replies: dict[str, str] = {}
        self._any_server: dict[str, object] = {}  # server-less key -> reply (or _CONFLICT)
        self._lock = threading.Lock()
        self.skipped = 0  # unreadable lines
        if self.path.exists():
            try:
                data = self.path.read_bytes()
            except OSError as exc:
                raise CacheReadError(exc.errno, exc.strerror, str(self.path)) from None
            for line in data.split(b"\n"):
                if line.strip() and not self._load(line):
                    self.skipped += 1
        if self.skipped and warn:
            print(
                f"warning: skipped {self.skipped} unreadable line(s) of the LLM cache {self.path} "
                "(a torn write or a damaged file); their requests are asked again",
                file=sys.stderr,
            )

    def _load(self, line: bytes) -> bool:
        """Takes the entry of one line; False if the line is not one entry. A line onto which an entry was
        appended after a torn write still gives that entry (and counts as unreadable for the torn part)."""
        if self._entry(line):
            return True
        for start in _ENTRY_START.finditer(line, 1):
            if self._entry(line[start.start() :]):
                break
        return False

    def _entry(self, text: bytes) -> bool:
        try:
            entry = json.loads(text.decode("utf-8"))
            key, reply = entry["key"], entry["reply"]
            request = entry.get("request") or {}
            if not isinstance(key, str) or not isinstance(reply, str) or not isinstance(request, dict):
                return False
        except (ValueError, KeyError, TypeError, AttributeError):
            return False
        self._replies[key] = reply
        if "url" not in request:  # keyed before the URL: its key is the server-less one
            loose = key
        else:
            try:
                loose = request_key(request["model"], request["messages"], request["options"])
            except (KeyError, TypeError):
                return True
        known = self._any_server.get(loose)
        self._any_server[loose] = reply if known is None or known == reply else _CONFLICT
        return True

    def __len__(self) -> int:
        return len(self._replies)

    def get(self, key: str) -> str | None:
        return self._replies.get(key)

    def any_server(self, loose_key: str) -> str | None:
        """The reply any server gave to the request of this server-less key, if the cache holds one (and no
        server replied differently)."""
        reply = self._any_server.get(loose_key)
        return reply if isinstance(reply, str) else None

    def put(self, key: str, request: dict, reply: str) -> None:
        line = (json.dumps({"key": key, "request": request, "reply": reply}) + "\n").encode()
        with self._lock:
            self._replies[key] = reply
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with open(self.path, "a+b") as sink:
                sink.seek(0, 2)
                if sink.tell() > 0:  # a torn last line (a kill mid-write) must not swallow this entry
                    sink.seek(-1, 2)
                    if sink.read(1) != b"\n":
                        line = b"\n" + line
                sink.write(line)
