"""The cluster paths, measured: ObjNav on a local Ray cluster against the local backend (rows and MCAP
messages compared, wall time of each), and data-parallel training (2 gloo ranks x batch 8 against one
process x batch 16 for 20 steps: the largest parameter difference).

    python benchmarks/cluster.py [--habit 2] [--episodes 25] [--data data]

Writes benchmarks/results/cluster.json. Wall times include starting the workers (and the Ray cluster).
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from harness import add_habit_option, write_result
from harness import parser as benchmark_parser

REPOSITORY = Path(__file__).resolve().parents[1]


def _objnav(args, backend: str, out: Path) -> float:
    started = time.perf_counter()
    subprocess.run(
        [
            sys.executable,
            "eval/objnav.py",
            "--habit",
            str(args.habit),
            "--method",
            "freqprior",
            "--episodes",
            str(args.episodes),
            "--data",
            str(args.data),
            "--workers",
            "2",
            "--backend",
            backend,
            "--out",
            str(out),
        ],
        cwd=REPOSITORY,
        check=True,
        capture_output=True,
    )
    return time.perf_counter() - started


def _rows(out: Path) -> list[dict]:
    return sorted(
        (
            {k: v for k, v in json.loads(line).items() if k not in ("wall_time_s", "mcap")}
            for line in (out / "episodes.jsonl").read_text().splitlines()
        ),
        key=lambda r: r["index"],
    )


def _messages(path: Path) -> list:
    from eval.logs.reader import read_messages

    kept = []
    for topic, t, message in read_messages(path):
        if topic in ("/episode/metadata", "/episode/outcome"):
            message = {k: v for k, v in message.items() if k not in ("provenance", "wall_time_s", "mcap")}
        kept.append((topic, t, message))
    return kept


def ddp_difference() -> float:
    """Largest |parameter difference| after 20 steps: 2 gloo ranks x 8 against 1 process x 16
    (`flowmaps.rank_split`, as tests/flowmaps/test_distributed.py runs it)."""
    import torch

    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(
            [sys.executable, "-m", "flowmaps.rank_split", f"{tmp}/one"], cwd=REPOSITORY, check=True, capture_output=True
        )
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        subprocess.run(
            [
                sys.executable,
                "-m",
                "torch.distributed.run",
                "--nproc-per-node",
                "2",
                "--master-addr",
                "127.0.0.1",
                "--master-port",
                str(port),
                "-m",
                "flowmaps.rank_split",
                f"{tmp}/two",
            ],
            cwd=REPOSITORY,
            check=True,
            capture_output=True,
        )
        a, b = torch.load(f"{tmp}/one/params.pt"), torch.load(f"{tmp}/two/params.pt")
        return max(float((a[k] - b[k]).abs().max()) for k in a)


def main() -> None:
    parser = benchmark_parser(__doc__, out="cluster.json", data=True)
    add_habit_option(parser, default=2)
    parser.add_argument("--episodes", type=int, default=25)
    args = parser.parse_args()
    args.data = args.data.resolve()
    with tempfile.TemporaryDirectory() as tmp:
        local, ray = Path(tmp) / "local", Path(tmp) / "ray"
        seconds = {"local": _objnav(args, "local", local), "ray": _objnav(args, "ray", ray)}
        logs = sorted(p.name for p in (local / "mcap").glob("*.mcap"))
        same_logs = sum(_messages(local / "mcap" / n) == _messages(ray / "mcap" / n) for n in logs)
        result = {
            "habit": args.habit,
            "episodes": args.episodes,
            "method": "freqprior",
            "workers": 2,
            "rows_equal": _rows(local) == _rows(ray),
            "mcap_logs_equal_message_by_message": f"{same_logs}/{len(logs)}",
            "wall_s": {k: round(v, 1) for k, v in seconds.items()},
            "ddp_max_parameter_difference": ddp_difference(),
        }
    write_result(args.out, result)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
