"""A client for the LLM a method asks: an Ollama server (default http://localhost:11434, model
llama3.1:8b, as the paper) or any OpenAI-compatible server (vLLM, llama.cpp's server, LM Studio),
through one code path: the `openai` package against the server's /v1 API. Temperature 0 and a fixed
seed; an optional JSON schema constrains the reply. Replies come from the cache first."""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

from eval.llm.cache import ResponseCache, request_key

DEFAULT_URL = "http://localhost:11434"
DEFAULT_MODEL = "llama3.1:8b"


class LLMError(RuntimeError):
    """The LLM could not answer (no server, no such model, a failed request); the message says what to do."""


@dataclass
class LLMSettings:
    url: str = DEFAULT_URL
    model: str = DEFAULT_MODEL
    concurrency: int = 4
    cache: str | None = None  # JSONL path; None: no cache
    seed: int = 0
    timeout_s: float = 120.0


class LLMClient:
    def __init__(self, settings: LLMSettings = LLMSettings()):
        self.settings = settings
        self.cache = ResponseCache(settings.cache) if settings.cache else None
        self.requests = 0  # sent to the server (cache hits are not)
        self._client = None
        self._count = threading.Lock()
        self._memo: dict[str, str] = {}  # this run's replies, cache or not

    def _server(self):
        if self._client is None:
            import openai

            base = self.settings.url.rstrip("/")
            self._client = openai.OpenAI(
                base_url=base if base.endswith("/v1") else base + "/v1",
                api_key="unused",
                max_retries=1,
                timeout=self.settings.timeout_s,
            )
        return self._client

    def ask(self, system: str, user: str, json_schema: dict | None = None) -> str:
        """The reply to one system + user prompt (temperature 0, the settings' seed)."""
        messages = [{"role": "system", "content": system}, {"role": "user", "content": user}]
        options = {"temperature": 0.0, "seed": self.settings.seed, "json_schema": json_schema}
        key = request_key(self.settings.model, messages, options)
        cached = self._memo.get(key) or (self.cache.get(key) if self.cache is not None else None)
        if cached is not None:
            return cached
        reply = self._complete(messages, json_schema)
        self._memo[key] = reply
        if self.cache is not None:
            self.cache.put(key, {"model": self.settings.model, "messages": messages, "options": options}, reply)
        return reply

    def ask_many(self, prompts: list[tuple[str, str]], json_schema: dict | None = None) -> list[str]:
        """Replies to several (system, user) prompts, `concurrency` requests in flight, in order."""
        with ThreadPoolExecutor(max(1, self.settings.concurrency)) as pool:
            return list(pool.map(lambda prompt: self.ask(*prompt, json_schema=json_schema), prompts))

    def _complete(self, messages: list[dict], json_schema: dict | None) -> str:
        import openai

        url, model = self.settings.url, self.settings.model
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
        try:
            response = self._server().chat.completions.create(
                model=model, messages=messages, temperature=0.0, seed=self.settings.seed, **extra
            )
        except openai.APIConnectionError:
            raise LLMError(
                f"no LLM server answers at {url}; start one (`ollama serve`, then "
                f"`ollama pull {model}`) or pass --llm-url"
            ) from None
        except openai.NotFoundError:
            raise LLMError(
                f"the LLM server at {url} has no model {model!r}; `ollama pull {model}` or pass --llm-model"
            ) from None
        except openai.APIError as exc:
            raise LLMError(f"the LLM server at {url} failed the request: {exc}") from None
        with self._count:
            self.requests += 1
        return response.choices[0].message.content or ""
