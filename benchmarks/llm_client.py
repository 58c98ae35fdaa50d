"""The LLM layer's cost, against the stand-in server (eval.llm.standin, which answers at once): the
client's overhead per request (prompt filling, the HTTP round trip through the `openai` package,
parsing, caching), and how many requests `--llm-concurrency N` keeps in flight.

    python benchmarks/llm_client.py [--requests 200] [--out benchmarks/results/llm_client.json]

Overhead is the mean wall time per request on one thread with a server that answers immediately;
concurrency is the most requests the server saw at once while each answer takes 50 ms.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

from harness import parser as benchmark_parser
from harness import write_result

from eval.llm.client import LLMClient, LLMSettings
from eval.llm.standin import running_standin


def main() -> None:
    parser = benchmark_parser(__doc__, out="llm_client.json")
    parser.add_argument("--requests", type=int, default=200)
    args = parser.parse_args()
    result = {}
    with running_standin() as (url, server), tempfile.TemporaryDirectory() as tmp:
        server.reply = lambda messages: "Sofa_1\nBed_2\nDesk_3"
        client = LLMClient(LLMSettings(url=url, cache=str(Path(tmp) / "cache.jsonl")))
        client.ask("s", "warm-up")
        started = time.perf_counter()
        for k in range(args.requests):
            client.ask("system", f"query {k}")
        result["overhead_ms_per_request"] = round(1000 * (time.perf_counter() - started) / args.requests, 2)
        started = time.perf_counter()
        for k in range(args.requests):
            client.ask("system", f"query {k}")
        result["cache_hit_ms"] = round(1000 * (time.perf_counter() - started) / args.requests, 3)
        for concurrency in (1, 8):
            server.delay_s, server.most_in_flight = 0.05, 0
            client = LLMClient(LLMSettings(url=url, concurrency=concurrency))
            started = time.perf_counter()
            client.ask_many([("s", f"c{concurrency} q{k}") for k in range(32)])
            result[f"concurrency_{concurrency}"] = {
                "most_in_flight": server.most_in_flight,
                "seconds_for_32": round(time.perf_counter() - started, 2),
            }
    write_result(args.out, result)
    print(json.dumps(result, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
