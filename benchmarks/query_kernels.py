"""Where one FlowMaps query's time goes, kernel by kernel, and how fast the same kernels could make it.

    python benchmarks/query_kernels.py [--habit 2] [--samples 25] [--repeats 30] [--compiled]

The query is `benchmarks/speed.py`'s: the first minival validation home of the habit at hour 100, its
first object, 30 hours ahead, on one thread. Every ATen call of one query is recorded (a
`TorchDispatchMode`, which also sees inside the TorchScript-frozen graphs) and then replayed alone on
its own inputs, the fastest of five runs of 20 calls each, less the cost of calling a no-op ATen
function the same way (the Python call overhead of the replay). Calls that return a view of their
input (reshape, transpose, unbind, ...) are counted apart, as free. The rest is the time the query's
kernels take by themselves: any faster query that keeps the samples bit for bit must either run
these same kernels (and can gain at most `query / kernels`) or other kernels that round exactly as
these do. To see whether other kernels do, each distinct product shape of the query is also run by
MKL's pre-packed path, oneDNN and OpenBLAS (numpy) on its own inputs and compared bit for bit with
MKL's `F.linear`; `--compiled` times the query's 20 Euler steps through `torch.compile` as well.
Writes benchmarks/results/query_kernels.json and prints the table.
"""

from __future__ import annotations

import collections
import subprocess
import sys
import time
from pathlib import Path

import torch
from harness import add_habit_option, cpu_model, write_result
from harness import parser as benchmark_parser
from torch.utils._python_dispatch import TorchDispatchMode
from torch.utils._pytree import tree_map

ROOT = Path(__file__).resolve().parents[1]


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
    return per_call(lambda: func(*args, **kwargs), runs=5)


def _numpy_linear(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    return torch.from_numpy(x.numpy() @ weight.numpy().T + bias.numpy())


def other_products(calls: list[tuple]) -> list[dict]:
    """Each distinct product shape of the query run by other libraries on its own inputs: whether the
    result is MKL's (`F.linear`) bit for bit, and the time a call against MKL's."""
    alternatives = {
        "MKL pre-packed (torch.ops.mkl._mkl_linear)": lambda x, w, b, packed: torch.ops.mkl._mkl_linear(
            x, packed, w, b, x.shape[0]
        ),
        "oneDNN (mkldnn_linear, converting each call)": lambda x, w, b, packed: torch._C._nn.mkldnn_linear(
            x.to_mkldnn(), w.to_mkldnn(), b.to_mkldnn()
        ).to_dense(),
        "OpenBLAS (numpy matmul)": lambda x, w, b, packed: _numpy_linear(x, w, b),
    }
    seen, out = set(), []
    for func, args, _ in calls:
        if func.overloadpacket.__name__ != "linear" or len(args) < 3 or args[2] is None:
            continue
        x, weight, bias = args[0].reshape(-1, args[0].shape[-1]), args[1], args[2]
        key = (tuple(x.shape), tuple(weight.shape))
        if key in seen:
            continue
        seen.add(key)
        reference = torch.nn.functional.linear(x, weight, bias)
        row = {
            "rows": x.shape[0],
            "in": weight.shape[1],
            "out": weight.shape[0],
            "mkl_us": round(1e6 * per_call(lambda: torch.nn.functional.linear(x, weight, bias), 200), 2),
        }
        mkl = torch.backends.mkl.is_available()
        packed = torch.ops.mkl._mkl_reorder_linear_weight(weight, x.shape[0]) if mkl else None
        for name, run in alternatives.items():
            try:
                result = run(x, weight, bias, packed)
            except (RuntimeError, AttributeError) as error:  # a build without that library
                row[name] = {"unavailable": str(error).splitlines()[0][:80]}
                continue
            row[name] = {
                "identical": bool(torch.equal(result, reference)),
                "us": round(1e6 * per_call(lambda: run(x, weight, bias, packed), 200), 2),
            }
        out.append(row)
    return out


def compiled_steps(predictor, scene, classes, tau_f, samples: int) -> dict:
    """The predictor's solver steps (20 Euler steps by default) of the query through `torch.compile`
    (inductor) against the frozen graph: time for them all and the largest difference of the result (the
    compiled kernels round otherwise)."""
    from flowmaps import inference
    from flowmaps.flow import evaluation_times, ode_solve

    network, solver, nfe = predictor.network, predictor.solver, predictor.nfe
    with torch.inference_mode():
        context = inference.encode_scene(network, scene, frozen=True)
        plan = inference.plan(network, evaluation_times(solver, nfe), tau_f, classes, context, frozen=True)
        z0 = torch.randn((1, samples, network.latent_dim), generator=torch.Generator().manual_seed(0))
        compiled = torch.compile(lambda z, terms: inference._planned_velocity(network, z, terms, None), dynamic=False)

        def solve(step):
            return ode_solve(lambda z, t: step(z, plan.per_time[plan.times[float(t)]]), z0, solver, nfe)

        start = time.perf_counter()
        difference = float((solve(compiled) - solve(plan.step)).abs().max())
        compile_s = time.perf_counter() - start
        frozen_s, compiled_s = per_call(lambda: solve(plan.step), 5, 4), per_call(lambda: solve(compiled), 5, 4)
    return {
        "frozen_ms": round(1000 * frozen_s, 2),
        "compiled_ms": round(1000 * compiled_s, 2),
        "max_abs_difference": difference,
        "compile_s": round(compile_s, 1),
    }


def main() -> int:
    parser = benchmark_parser(__doc__, out="query_kernels.json", data=True)
    add_habit_option(parser, default=2)
    parser.add_argument("--samples", type=int, default=25)
    parser.add_argument("--repeats", type=int, default=30, help="timed queries (default 30; the fastest counts)")
    parser.add_argument(
        "--compiled",
        action="store_true",
        help="also time the Euler steps through torch.compile (about 20 s to compile)",
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    from sim.dataset import ensure_split, home_path, load_home

    from flowmaps.predict import FlowMapsPredictor
    from flowmaps.tokens import scene_from_arrays

    predictor = FlowMapsPredictor.from_checkpoint(ROOT / "checkpoints" / f"habit{args.habit}" / "cpu")
    record = load_home(home_path(args.data, args.habit, "val", ensure_split(args.data, args.habit)[0]))
    tau = 100
    scene = scene_from_arrays(
        record.receptacle_boxes, record.receptacle_classes, record.boxes[tau], record.object_classes, tau
    )
    classes = torch.tensor([int(record.object_classes[0])])
    query = lambda: predictor.sample_boxes(
        scene,
        classes,
        torch.full((1,), tau + 30),
        args.samples,  # noqa: E731
        torch.Generator().manual_seed(0),
        query_objects=torch.tensor([0]),  # the queried object, for a model conditioned on it
    )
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
        products = other_products(recorder.calls)
    compiled = None
    if args.compiled:
        compiled = compiled_steps(predictor, scene, classes, torch.full((1,), tau + 30), args.samples)
    kernels_s = sum(seconds for (_, view), (_, seconds) in by_op.items() if not view)
    views_s = sum(seconds for (_, view), (_, seconds) in by_op.items() if view)
    rows = sorted(by_op.items(), key=lambda item: -item[1][1])
    result = {
        "measured": {
            "date": time.strftime("%Y-%m-%d"),
            "commit": subprocess.run(
                ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
            ).stdout.strip(),
            "cpu": cpu_model(),
            "capability": torch.backends.cpu.get_cpu_capability(),
            "threads": 1,
        },
        "habit": args.habit,
        "samples": args.samples,
        "query_ms": round(1000 * query_s, 2),
        "aten_calls": len(recorder.calls),
        "call_overhead_us": round(1e6 * overhead_s, 2),
        "kernels_ms": round(1000 * kernels_s, 2),
        "views_ms": round(1000 * views_s, 2),
        "largest_exact_speedup": round(query_s / kernels_s, 2),
        "other_products": products,
        "compiled_steps": compiled,
        "ops": [
            {
                "op": name,
                "view": view,
                "calls": calls,
                "ms": round(1000 * seconds, 3),
                "share_of_query": round(seconds / query_s, 3),
            }
            for (name, view), (calls, seconds) in rows
        ],
    }
    write_result(args.out, result)
    print(
        f"one query x {args.samples} samples: {result['query_ms']} ms; its {len(recorder.calls)} ATen calls "
        f"replayed alone: {result['kernels_ms']} ms of kernels and {result['views_ms']} ms of views (less "
        f"{result['call_overhead_us']} us a call), so the same kernels allow at most "
        f"{result['largest_exact_speedup']}x"
    )
    print("| op | calls | ms | share of the query |\n|---|---|---|---|")
    for row in [row for row in result["ops"] if not row["view"]][:10]:
        print(f"| {row['op']} | {row['calls']} | {row['ms']:.2f} | {100 * row['share_of_query']:.1f} % |")
    for row in products:
        others = "; ".join(
            f"{name}: "
            + (f"{v['us']} us, {'identical' if v['identical'] else 'other bits'}" if "us" in v else "unavailable")
            for name, v in row.items()
            if isinstance(v, dict)
        )
        print(f"product {row['rows']} x {row['in']} -> {row['out']}: MKL {row['mkl_us']} us; {others}")
    if compiled:
        print(
            f"20 Euler steps: frozen graph {compiled['frozen_ms']} ms, torch.compile {compiled['compiled_ms']} ms "
            f"(largest difference {compiled['max_abs_difference']:.2g})"
        )
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
