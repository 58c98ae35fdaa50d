"""The cluster paths, measured: ObjNav on a local Ray cluster against the local backend (rows and MCAP
messages compared, wall time of each), and data-parallel training (2 gloo ranks x batch 8 against one
process x batch 16 for 20 steps: the largest parameter difference).

    python benchmarks/cluster.py [--habit 2] [--episodes 25] [--data data]

Writes benchmarks/results/cluster.json. Wall times include starting the workers (and the Ray cluster).
"""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPOSITORY = Path(__file__).resolve().parents[1]


def _objnav(args, backend: str, out: Path) -> float:
    started = time.perf_counter()
    subprocess.run([sys.executable, "eval/objnav.py", "--habit", str(args.habit), "--method", "freqprior",
                    "--episodes", str(args.episodes), "--data", str(args.data), "--workers", "2", "--backend", backend,
                    "--out", str(out)], cwd=REPOSITORY, check=True, capture_output=True)
    return time.perf_counter() - started


def _rows(out: Path) -> list[dict]:
    return sorted(({k: v for k, v in json.loads(line).items() if k not in ("wall_time_s", "mcap")}
                   for line in (out / "episodes.jsonl").read_text().splitlines()), key=lambda r: r["index"])


def _messages(path: Path) -> list:
    from eval.logs.reader import read_messages

    kept = []
    for topic, t, message in read_messages(path):
        if topic in ("/episode/metadata", "/episode/outcome"):
            message = {k: v for k, v in message.items() if k not in ("provenance", "wall_time_s", "mcap")}
        kept.append((topic, t, message))
    return kept


def ddp_difference() -> float:
    """Largest |parameter difference| after 20 steps: 2 gloo ranks x 8 against 1 process x 16 (the test's script)."""
    sys.path.insert(0, str(REPOSITORY / "tests" / "flowmaps"))
    import torch

    from test_distributed import SCRIPT

    with tempfile.TemporaryDirectory() as tmp:
        script = Path(tmp) / "fit.py"
        script.write_text(SCRIPT)
        subprocess.run([sys.executable, str(script), f"{tmp}/one"], cwd=REPOSITORY, check=True, capture_output=True)
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        subprocess.run([sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2", "--master-addr",
                        "127.0.0.1", "--master-port", str(port), str(script), f"{tmp}/two"], cwd=REPOSITORY,
                       check=True, capture_output=True)
        a, b = torch.load(f"{tmp}/one/params.pt"), torch.load(f"{tmp}/two/params.pt")
        return max(float((a[k] - b[k]).abs().max()) for k in a)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--habit", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=25)
    parser.add_argument("--data", type=Path, default=Path("data"))
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "cluster.json")
    args = parser.parse_args()
    args.data = args.data.resolve()
    with tempfile.TemporaryDirectory() as tmp:
        local, ray = Path(tmp) / "local", Path(tmp) / "ray"
        seconds = {"local": _objnav(args, "local", local), "ray": _objnav(args, "ray", ray)}
        logs = sorted(p.name for p in (local / "mcap").glob("*.mcap"))
        same_logs = sum(_messages(local / "mcap" / n) == _messages(ray / "mcap" / n) for n in logs)
        result = {"habit": args.habit, "episodes": args.episodes, "method": "freqprior", "workers": 2,
                  "rows_equal": _rows(local) == _rows(ray), "mcap_logs_equal_message_by_message": f"{same_logs}/{len(logs)}",
                  "wall_s": {k: round(v, 1) for k, v in seconds.items()},
                  "ddp_max_parameter_difference": ddp_difference()}
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
