"""The commands against a misbehaving stand-in server: a bad reply is retried; when the retries are spent
the run ends with one line naming the server and what came back, never a traceback."""

import json

from eval import distributional, objnav


def _ids(messages):
    return "\n".join(
        line.split(":")[0].lstrip("- ") for line in messages[-1]["content"].splitlines() if line.startswith("- ")
    )


def test_distributional_says_in_one_line_that_the_server_sent_html(data_root, tmp_path, llm_server, capsys):
    url, server = llm_server
    server.reply, server.mode = _ids, "html"
    args = ["--habit", "1", "--methods", "llm_prior", "--data", str(data_root), "--homes", "1", "--workers", "1"]
    args += ["--llm-url", url, "--llm-cache", str(tmp_path / "c.jsonl"), "--out", str(tmp_path / "out")]
    assert distributional.main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith(
        f"error: the LLM server at {url} gave no usable reply (2 tries): a 200 reply that is not JSON"
    )
    assert "text/html" in err


def test_objnav_retries_a_reply_with_no_choices_and_finishes(data_root, tmp_path, llm_server):
    url, server = llm_server
    server.reply, server.mode, server.misbehave = _ids, "empty_choices", 1
    args = ["--habit", "1", "--method", "naive_llm", "--episodes", "1", "--data", str(data_root), "--no-mcap"]
    args += ["--workers", "1", "--llm-url", url, "--llm-cache", str(tmp_path / "c.jsonl"), "--out", str(tmp_path / "o")]
    assert objnav.main(args) == 0
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["llm_replies"] == 1 and len(server.requests) == 2
