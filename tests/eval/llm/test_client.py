"""The LLM client against the stand-in server: replies, the cache, concurrency, one-line failures."""

import socket

import pytest

from eval.llm.client import LLMClient, LLMError, LLMSettings


def test_a_reply_comes_back_and_is_asked_at_temperature_0_with_the_seed(llm_server):
    url, server = llm_server
    server.reply = lambda messages: f"echo: {messages[-1]['content']}"
    client = LLMClient(LLMSettings(url=url, seed=7))
    assert client.ask("system", "hello") == "echo: hello"
    request = server.requests[-1]
    assert request["temperature"] == 0 and request["seed"] == 7 and request["model"] == "llama3.1:8b"
    assert [m["role"] for m in request["messages"]] == ["system", "user"]


def test_cache_hits_make_no_request_and_survive_a_new_client(llm_server, tmp_path):
    url, server = llm_server
    server.reply = lambda messages: "Sofa_3"
    settings = LLMSettings(url=url, cache=str(tmp_path / "cache.jsonl"))
    first = LLMClient(settings)
    assert first.ask("s", "where?") == "Sofa_3" and len(server.requests) == 1
    assert first.ask("s", "where?") == "Sofa_3" and len(server.requests) == 1
    replay = LLMClient(settings)  # a later run, e.g. without a server
    server.reply = lambda messages: "changed"
    assert replay.ask("s", "where?") == "Sofa_3" and replay.requests == 0
    assert replay.ask("s", "elsewhere?") == "changed" and len(server.requests) == 2


def test_concurrency_keeps_that_many_requests_in_flight(llm_server):
    url, server = llm_server
    server.reply, server.delay_s = (lambda messages: messages[-1]["content"]), 0.2
    client = LLMClient(LLMSettings(url=url, concurrency=8))
    prompts = [("s", f"q{k}") for k in range(16)]
    assert client.ask_many(prompts) == [f"q{k}" for k in range(16)]  # in order
    assert server.most_in_flight == 8


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_no_server_and_a_missing_model_say_what_to_do(llm_server):
    with pytest.raises(LLMError, match=r"no LLM server answers at .*`ollama serve`, then `ollama pull llama3.1:8b`"):
        LLMClient(LLMSettings(url=f"http://127.0.0.1:{free_port()}", timeout_s=5)).ask("s", "u")
    url, _ = llm_server
    with pytest.raises(LLMError, match=r"has no model 'tiny:1b'; `ollama pull tiny:1b`"):
        LLMClient(LLMSettings(url=url, model="tiny:1b")).ask("s", "u")
