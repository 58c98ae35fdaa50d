"""The LLM client against the stand-in server: replies, the cache, concurrency, one-line failures."""

import json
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


@pytest.mark.parametrize("mode", ["invalid_json", "empty_choices", "html"])
def test_a_200_reply_that_is_no_completion_is_retried_then_one_line_naming_server_and_body(llm_server, mode):
    url, server = llm_server
    server.reply, server.mode, server.misbehave = (lambda messages: "Sofa_3"), mode, 1
    client = LLMClient(LLMSettings(url=url))
    assert client.ask("s", "u") == "Sofa_3"  # the retry got a good reply
    assert client.failed == 1 and client.requests == 1 and len(server.requests) == 2
    server.misbehave = None  # every request misbehaves: the retries are spent
    with pytest.raises(LLMError) as error:
        LLMClient(LLMSettings(url=url)).ask("s", "other")
    message = str(error.value)
    assert message.startswith(f"the LLM server at {url} gave no usable reply (2 tries): a 200 reply ")
    assert "\n" not in message and len(message) < 300
    assert {"invalid_json": "not JSON (application/json)", "empty_choices": "no choices", "html": "<html>"}[
        mode
    ] in message


def test_a_hung_server_times_out_after_the_timeout_setting_and_says_so(llm_server):
    import time

    url, server = llm_server
    server.mode, server.hang_s = "hang", 10
    started = time.perf_counter()
    with pytest.raises(LLMError, match=r"^the LLM server at .* timed out after 0.5 s \(2 tries\);.*--llm-timeout"):
        LLMClient(LLMSettings(url=url, timeout_s=0.5)).ask("s", "u")
    assert time.perf_counter() - started < 5


def test_a_torn_last_line_neither_swallows_the_next_entry_nor_loses_it(llm_server, tmp_path):
    url, server = llm_server
    server.reply = lambda messages: messages[-1]["content"].upper()
    cache = tmp_path / "cache.jsonl"
    settings = LLMSettings(url=url, cache=str(cache))
    LLMClient(settings).ask("s", "one")
    with open(cache, "a") as sink:
        sink.write('{"key": "torn", "request": {"mod')  # a kill mid-write
    LLMClient(settings).ask("s", "two")
    assert cache.read_text().splitlines()[-1].startswith('{"key": ')  # on a line of its own
    replay = LLMClient(LLMSettings(url=url, cache=str(cache)))
    assert replay.cache.skipped == 1 and len(replay.cache) == 2
    server.reply = lambda messages: "asked again"
    assert replay.ask("s", "one") == "ONE" and replay.ask("s", "two") == "TWO" and replay.requests == 0


def test_an_entry_glued_onto_a_torn_line_by_an_older_version_is_recovered(llm_server, tmp_path, capsys):
    url, server = llm_server
    server.reply = lambda messages: "Bed_2"
    cache = tmp_path / "cache.jsonl"
    LLMClient(LLMSettings(url=url, cache=str(cache))).ask("s", "u")
    cache.write_text('{"key": "torn", "reply": "x' + cache.read_text())
    replay = LLMClient(LLMSettings(url=url, cache=str(cache)))
    assert replay.ask("s", "u") == "Bed_2" and replay.requests == 0 and replay.cache.skipped == 1
    err = capsys.readouterr().err
    assert err.count("skipped 1 unreadable line(s) of the LLM cache") == 1 and str(cache) in err


def test_a_byte_that_is_not_utf8_costs_its_line_only_and_an_unreadable_cache_is_one_line(llm_server, tmp_path):
    from eval.llm.client import LLMCacheError

    url, server = llm_server
    server.reply = lambda messages: "Desk_3"
    cache = tmp_path / "cache.jsonl"
    LLMClient(LLMSettings(url=url, cache=str(cache))).ask("s", "u")
    cache.write_bytes(b'{"key": "k", "reply": "\xff\xfe"}\n' + cache.read_bytes())
    replay = LLMClient(LLMSettings(url=url, cache=str(cache)))
    assert replay.cache.skipped == 1 and replay.ask("s", "u") == "Desk_3" and replay.requests == 0
    folder = tmp_path / "folder.jsonl"
    folder.mkdir()
    with pytest.raises(
        LLMCacheError, match=r"^cannot read the LLM cache .*folder.jsonl: .*; delete it or pass another"
    ):
        LLMClient(LLMSettings(url=url, cache=str(folder)))
    assert issubclass(LLMCacheError, ValueError)  # the commands' option checks turn it into one line


def test_a_reply_of_one_server_is_not_replayed_for_another_but_replays_where_none_answers(tmp_path):
    from eval.llm.cache import request_key
    from eval.llm.standin import running_standin

    cache = str(tmp_path / "cache.jsonl")
    with running_standin() as (first, a), running_standin() as (second, b):
        a.reply, b.reply = (lambda messages: "from a"), (lambda messages: "from b")
        assert LLMClient(LLMSettings(url=first, cache=cache)).ask("s", "u") == "from a"
        other = LLMClient(LLMSettings(url=second + "/v1/", cache=cache))
        assert other.ask("s", "u") == "from b" and len(b.requests) == 1  # same model name, another server
        assert LLMClient(LLMSettings(url=first + "/v1", cache=cache)).ask("s", "u") == "from a"  # one server
    assert len(a.requests) == 1
    # no server answers: a cached reply is replayed only if the servers agree on it
    stopped = LLMClient(LLMSettings(url=f"http://127.0.0.1:{free_port()}", cache=cache, timeout_s=5))
    with pytest.raises(LLMError, match="no LLM server answers"):
        stopped.ask("s", "u")
    with open(cache, "a") as sink:  # an entry of a version that keyed without the URL
        key = request_key(
            "llama3.1:8b",
            [{"role": "system", "content": "s"}, {"role": "user", "content": "old"}],
            {"temperature": 0.0, "seed": 0, "json_schema": None},
        )
        sink.write(json.dumps({"key": key, "request": {}, "reply": "old reply"}) + "\n")
    replay = LLMClient(LLMSettings(url=f"http://127.0.0.1:{free_port()}", cache=cache, timeout_s=5))
    assert replay.ask("s", "old") == "old reply" and replay.replayed_any_server == 1
    with running_standin() as (third, c):
        c.reply = lambda messages: "from c"
        assert LLMClient(LLMSettings(url=third, cache=cache)).ask("s", "old") == "from c"  # a server answers


def test_the_llm_options_are_validated_with_their_names(capsys):
    import argparse

    from eval.cli import add_llm_options, llm_settings

    parser = argparse.ArgumentParser()
    add_llm_options(parser)
    for option, value, says in (
        ("--llm-concurrency", "0", "must be >= 1, got 0"),
        ("--llm-concurrency", "-1", "must be >= 1, got -1"),
        ("--llm-concurrency", "two", "must be a whole number >= 1"),
        ("--llm-timeout", "0", "must be a number of seconds > 0"),
        ("--llm-timeout", "-3", "must be a number of seconds > 0"),
        ("--llm-timeout", "nan", "must be a number of seconds > 0"),
    ):
        with pytest.raises(SystemExit):
            parser.parse_args([option, value])
        assert f"argument {option}: {says}" in capsys.readouterr().err
    settings = llm_settings(parser.parse_args(["--llm-timeout", "7.5", "--llm-concurrency", "3"]))
    assert settings.timeout_s == 7.5 and settings.concurrency == 3
    assert llm_settings(parser.parse_args([])).timeout_s == 120
