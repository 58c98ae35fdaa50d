"""Where one FlowMaps query's time goes, kernel by kernel, and how fast the same kernels could make it.

    python benchmarks/query_kernels.py [--habit 2] [--samples 25] [--repeats 30]

The query is `benchmarks/speed.py`'s: the first minival validation home of the habit at hour 100, its
first object, 30 hours ahead, on one thread. Every ATen call of one query is recorded (a
`TorchDispatchMode`, which also sees inside the TorchScript-frozen graphs) and then replayed alone on
its own inputs, the fastest of three runs of 20 calls each, less the cost of calling a no-op ATen
function the same way (the Python call overhead of the replay). Calls that return a view of their
input (reshape, transpose, unbind, ...) are counted apart, as free. The rest is the time the query's
kernels take by themselves: any faster query that keeps the samples bit for bit must either run
these same kernels (and can gain at most `query / kernels`) or other kernels that round exactly as
these do. Writes benchmarks/results/query_kernels.json and prints the table.
"""

from __future__ import annotations

import argparse
import collections
import json
import subprocess
import sys
import time
from pathlib import Path

import torch
from torch.utils._python_dispatch import TorchDispatchMode
from torch.utils._pytree import tree_map

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
RESULTS = ROOT / "benchmarks" / "results" / "query_kernels.json"


class Recorder(TorchDispatchMode):
    """Every ATen call made under it, with its arguments (nested calls of a call are not seen)."""

    def __init__(self) -> None:
        super().__init__()
        self.calls: list[tuple] = []

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        self.calls.append((func, args, kwargs))
        return func(*args, **kwargs)


def per_call(function, calls: int = 20, runs: int = 3) -> float:
    """Seconds a call of `function()`, the fastest of `runs` loops of `calls` after one warm-up call."""
    function()
    best = float("inf")
    for _ in range(runs):
        start = time.perf_counter()
        for _ in range(calls):
            function()
        best = min(best, (time.perf_counter() - start) / calls)
    return best


def is_view(func) -> bool:
    """Whether the op returns a view of an input (an alias it does not write), i.e. moves no data."""
    return any(r.alias_info is not None and not r.alias_info.is_write for r in func._schema.returns)


def replay(func, args, kwargs) -> float:
    if func._schema.is_mutable:  # in-place and out= calls write into copies
        copy = lambda a: a.clone() if isinstance(a, torch.Tensor) else a  # noqa: E731
        args, kwargs = tree_map(copy, args), tree_map(copy, kwargs)
    return per_call(lambda: func(*args, **kwargs))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--habit", type=int, default=2)
    parser.add_argument("--samples", type=int, default=25)
    parser.add_argument("--repeats", type=int, default=30, help="timed queries (default 30; the fastest counts)")
    parser.add_argument("--data", default="data")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    torch.set_num_threads(1)
    from flowmaps.predict import FlowMapsPredictor
    from flowmaps.tokens import scene_from_arrays
    from sim.dataset import ensure_minival, home_path, load_home

    predictor = FlowMapsPredictor.from_checkpoint(ROOT / "checkpoints" / f"habit{args.habit}" / "cpu")
    record = load_home(home_path(args.data, args.habit, "val", ensure_minival(args.data, args.habit)[0]))
    tau = 100
    scene = scene_from_arrays(record.receptacle_boxes, record.receptacle_classes, record.boxes[tau],
                              record.object_classes, tau)
    classes = torch.tensor([int(record.object_classes[0])])
    query = lambda: predictor.sample_boxes(scene, classes, torch.full((1,), tau + 30), args.samples,  # noqa: E731
                                           torch.Generator().manual_seed(0))
    query_s = per_call(query, calls=1, runs=args.repeats)
    with Recorder() as recorder:
        query()
    with torch.inference_mode():
        probe = torch.zeros(1)
        overhead_s = min(per_call(lambda: torch.ops.aten.alias.default(probe), 2000) for _ in range(5))
        by_op: dict[tuple, list] = collections.defaultdict(lambda: [0, 0.0])
        for func, call_args, call_kwargs in recorder.calls:
            entry = by_op[func.overloadpacket.__name__, is_view(func)]
            entry[0] += 1
            entry[1] += max(replay(func, call_args, call_kwargs) - overhead_s, 0.0)
    kernels_s = sum(seconds for (_, view), (_, seconds) in by_op.items() if not view)
    views_s = sum(seconds for (_, view), (_, seconds) in by_op.items() if view)
    rows = sorted(by_op.items(), key=lambda item: -item[1][1])
    cpu = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
    result = {
        "measured": {"date": time.strftime("%Y-%m-%d"), "commit": subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip(),
            "cpu": next((line.split(":", 1)[1].strip() for line in cpu.splitlines() if line.startswith("Model name")),
                        ""), "avx512": "avx512f" in cpu, "threads": 1},
        "habit": args.habit, "samples": args.samples,
        "query_ms": round(1000 * query_s, 2), "aten_calls": len(recorder.calls),
        "call_overhead_us": round(1e6 * overhead_s, 2), "kernels_ms": round(1000 * kernels_s, 2),
        "views_ms": round(1000 * views_s, 2),
        "largest_exact_speedup": round(query_s / kernels_s, 2),
        "ops": [{"op": name, "view": view, "calls": calls, "ms": round(1000 * seconds, 3),
                 "share_of_query": round(seconds / query_s, 3)} for (name, view), (calls, seconds) in rows],
    }
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"one query x {args.samples} samples: {result['query_ms']} ms; its {len(recorder.calls)} ATen calls "
          f"replayed alone: {result['kernels_ms']} ms of kernels and {result['views_ms']} ms of views (less "
          f"{result['call_overhead_us']} us a call), so the same kernels allow at most "
          f"{result['largest_exact_speedup']}x")
    print("| op | calls | ms | share of the query |\n|---|---|---|---|")
    for row in [row for row in result["ops"] if not row["view"]][:10]:
        print(f"| {row['op']} | {row['calls']} | {row['ms']:.2f} | {100 * row['share_of_query']:.1f} % |")
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
