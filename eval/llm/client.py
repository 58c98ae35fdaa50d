"""A client for the LLM a method asks: an Ollama server (default http://localhost:11434, model
llama3.1:8b, as the paper) or any OpenAI-compatible server (vLLM, llama.cpp's server, LM Studio),
through one code path: the `openai` package against the server's /v1 API. Temperature 0 and a fixed
seed; an optional JSON schema constrains the reply. Replies come from the cache first."""

from __future__ import annotations

import json
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

from eval.llm.cache import CacheReadError, ResponseCache, request_key, server_url

DEFAULT_URL = "http://localhost:11434"
DEFAULT_MODEL = "llama3.1:8b"
DEFAULT_TIMEOUT_S = 120.0
RETRIES = 1  # a failed request (no answer, a 5xx, a reply that is not a completion) is tried once more


class LLMError(RuntimeError):
    """The LLM could not answer (no server, no such model, a failed request); the message says what to do."""


class LLMCacheError(LLMError, ValueError):
    """The LLM cache cannot be read or written; the message names the file and the remedy. A ValueError
    too, so the commands' option checks report it in one line wherever the method is built."""


class _BadReply(Exception):
    """A 200 reply that is not a chat completion; the message says what came back."""


@dataclass
class LLMSettings:
    url: str = DEFAULT_URL
    model: str = DEFAULT_MODEL
    concurrency: int = 4
    cache: str | None = None  # JSONL path; None: no cache
    seed: int = 0
    timeout_s: float = DEFAULT_TIMEOUT_S  # each try of a request
    retries: int = RETRIES


class LLMClient:
    def __init__(self, settings: LLMSettings = LLMSettings()):
        self.settings = settings
        try:
            self.cache = ResponseCache(settings.cache) if settings.cache else None
        except CacheReadError as exc:
            raise LLMCacheError(
                f"cannot read the LLM cache {settings.cache}: {exc.strerror}; delete it or pass another --llm-cache"
            ) from None
        self.requests = 0  # sent to the server and answered (cache hits are not)
        self.failed = 0  # tries that failed (no answer, an error status, a reply that is not a completion)
        self.replayed_any_server = 0  # replies replayed from other servers' entries while no server answers
        self._client = None
        self._count = threading.Lock()
        self._memo: dict[str, str] = {}  # this run's replies, cache or not
        self._no_server = False  # a request found no server listening

    def _server(self):
        if self._client is None:
            import openai

            base = self.settings.url.rstrip("/")
            self._client = openai.OpenAI(
                base_url=base if base.endswith("/v1") else base + "/v1",
                api_key="unused",
                max_retries=0,  # the retries are ours (_complete), for every kind of failure alike
                timeout=self.settings.timeout_s,
            )
        return self._client

    def ask(self, system: str, user: str, json_schema: dict | None = None) -> str:
        """The reply to one system + user prompt (temperature 0, the settings' seed)."""
        messages = [{"role": "system", "content": system}, {"role": "user", "content": user}]
        options = {"temperature": 0.0, "seed": self.settings.seed, "json_schema": json_schema}
        url, model = server_url(self.settings.url), self.settings.model
        key = request_key(model, messages, options, url)
        cached = self._memo.get(key) or (self.cache.get(key) if self.cache is not None else None)
        if cached is not None:
            return cached
        elsewhere = self.cache.any_server(request_key(model, messages, options)) if self.cache is not None else None
        if elsewhere is not None and self._no_server:
            return self._replay(key, elsewhere)
        try:
            reply = self._complete(messages, json_schema)
        except _NoServer as exc:
            self._no_server = True
            if elsewhere is not None:
                return self._replay(key, elsewhere)
            raise LLMError(str(exc)) from None
        self._memo[key] = reply
        if self.cache is not None:
            request = {"url": url, "model": model, "messages": messages, "options": options}
            try:
                self.cache.put(key, request, reply)
            except OSError as exc:
                raise LLMCacheError(
                    f"cannot write the LLM cache {self.cache.path}: {exc.strerror or exc}; pass another --llm-cache"
                ) from None
        return reply

    def _replay(self, key: str, reply: str) -> str:
        """A reply the cache holds from another server (or from before the URL was in the key), replayed
        because no server answers here; not written under this server's key."""
        with self._count:
            self.replayed_any_server += 1
        self._memo[key] = reply
        return reply

    def ask_many(self, prompts: list[tuple[str, str]], json_schema: dict | None = None) -> list[str]:
        """Replies to several (system, user) prompts, `concurrency` requests in flight, in order."""
        with ThreadPoolExecutor(max(1, self.settings.concurrency)) as pool:
            return list(pool.map(lambda prompt: self.ask(*prompt, json_schema=json_schema), prompts))

    def _complete(self, messages: list[dict], json_schema: dict | None) -> str:
        """The reply's text; a failed try is counted and tried again (`retries` times), then an LLMError
        (_NoServer where nothing listens) says what the last try got."""
        import openai

        url, model, timeout = self.settings.url, self.settings.model, self.settings.timeout_s
        extra = (
            {}
            if json_schema is None
            else {
                "response_format": {
                    "type": "json_schema",
                    "json_schema": {"name": "choice", "schema": json_schema, "strict": True},
                }
            }
        )
        tries = 1 + max(0, self.settings.retries)
        failures: list[str] = []
        for attempt in range(tries):
            if attempt:
                time.sleep(min(0.5 * attempt, 2.0))
            try:
                raw = self._server().chat.completions.with_raw_response.create(
                    model=model, messages=messages, temperature=0.0, seed=self.settings.seed, **extra
                )
                reply = _reply_text(raw.headers.get("content-type", ""), raw.text)
            except openai.APITimeoutError:
                failures.append("timeout")
            except openai.APIConnectionError:
                failures.append("connection")
            except openai.NotFoundError:
                raise LLMError(
                    f"the LLM server at {url} has no model {model!r}; `ollama pull {model}` or pass --llm-model"
                ) from None
            except openai.APIStatusError as exc:
                if exc.status_code < 500 and exc.status_code not in (408, 409, 429):
                    raise LLMError(f"the LLM server at {url} failed the request: {exc}") from None
                failures.append(f"status {exc.status_code}: {_shorten(str(exc))}")
            except openai.APIError as exc:
                failures.append(_shorten(str(exc)))
            except _BadReply as exc:
                failures.append(str(exc))
            else:
                with self._count:
                    self.requests += 1
                return reply
            with self._count:
                self.failed += 1
        last, times = failures[-1], f"{tries} tr{'ies' if tries > 1 else 'y'}"
        if last == "connection":
            raise _NoServer(
                f"no LLM server answers at {url}; start one (`ollama serve`, then "
                f"`ollama pull {model}`) or pass --llm-url"
            )
        if last == "timeout":
            raise LLMError(
                f"the LLM server at {url} timed out after {timeout:g} s ({times}); check that it runs "
                f"{model!r}, or pass a longer --llm-timeout"
            )
        raise LLMError(f"the LLM server at {url} gave no usable reply ({times}): {last}")


class _NoServer(LLMError):
    """Nothing listens at the URL (connection refused, no such host)."""


def _shorten(text: str, limit: int = 120) -> str:
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _reply_text(content_type: str, body: str) -> str:
    """The message text of a chat completion's body; _BadReply says what came back otherwise."""
    kind = content_type.split(";")[0].strip() or "no content type"
    try:
        completion = json.loads(body)
    except ValueError:
        raise _BadReply(f"a 200 reply that is not JSON ({kind}): {_shorten(repr(body))}") from None
    choices = completion.get("choices") if isinstance(completion, dict) else None
    if not isinstance(choices, list) or not choices:
        raise _BadReply(f"a 200 reply with no choices: {_shorten(body)}")
    message = choices[0].get("message") if isinstance(choices[0], dict) else None
    content = message.get("content") if isinstance(message, dict) else None
    if content is not None and not isinstance(content, str):
        raise _BadReply(f"a 200 reply whose message has no text: {_shorten(body)}")
    return content or ""
