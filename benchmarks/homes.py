"""Acceptance benchmark of the procedural homes (issue: foundation).

    python benchmarks/homes.py --seeds 500

For seeds 0..N-1: generate + compile (timed, one process, one core), validate (exact box tests for
furniture interpenetration, the bound, classes), check that every receptacle's front is reachable on
the robot-inflated free space, that every object has >= 2 compatible receptacles, and that the same
seed gives byte-identical JSON and an identical compiled model. Writes benchmarks/results/homes.json.
"""

from __future__ import annotations

import json
import time

import sim  # noqa: F401
from sim.freespace import reachable_receptacles
from sim.homes import generate_home
from sim.homespec import HomeSpec, validate
from sim.mjcf import compile_home, home_spec

import numpy as np
from harness import parser as benchmark_parser
from harness import write_result
from tqdm import tqdm


def main() -> None:
    parser = benchmark_parser(__doc__, out="homes.json")
    parser.add_argument("--seeds", type=int, default=500)
    args = parser.parse_args()
    rows, failures = [], []
    for seed in tqdm(range(args.seeds), desc="homes"):
        t0 = time.perf_counter()
        home = generate_home(seed)
        t1 = time.perf_counter()
        compile_home(home)
        t2 = time.perf_counter()
        problems = []
        try:
            validate(home)
        except Exception as exc:  # a benchmark records every failure instead of stopping at one
            problems.append(f"invalid: {exc}")
        if not reachable_receptacles(home).all():
            problems.append("unreachable receptacle front")
        if any(len(home.compatible_receptacles(o.cls)) < 2 for o in home.objects):
            problems.append("object with < 2 compatible receptacles")
        if HomeSpec.from_json(home.to_json()) != home:
            problems.append("JSON round trip differs")
        if seed % 25 == 0:
            again = generate_home(seed)
            if again.to_json() != home.to_json() or home_spec(again).to_xml() != home_spec(home).to_xml():
                problems.append("same seed, different home or model")
        if problems:
            failures.append({"seed": seed, "problems": problems})
        rows.append(
            (len(home.rooms), home.area, len(home.receptacles), len(home.objects), (t1 - t0) * 1e3, (t2 - t1) * 1e3)
        )
    a = np.array(rows)
    rooms, counts = np.unique(a[:, 0].astype(int), return_counts=True)
    total = a[:, 4] + a[:, 5]
    result = {
        "command": f"python benchmarks/homes.py --seeds {args.seeds}",
        "date": time.strftime("%Y-%m-%d"),
        "homes": args.seeds,
        "failures": failures,
        "rooms_per_home": {str(r): int(c) for r, c in zip(rooms, counts)},
        "area_m2": {
            "median": round(float(np.median(a[:, 1])), 1),
            "p5": round(float(np.percentile(a[:, 1], 5)), 1),
            "p95": round(float(np.percentile(a[:, 1], 95)), 1),
            "mean": round(float(a[:, 1].mean()), 1),
        },
        "receptacles_per_home_median": float(np.median(a[:, 2])),
        "objects_per_home_mean": round(float(a[:, 3].mean()), 2),
        "generate_ms_mean": round(float(a[:, 4].mean()), 1),
        "compile_ms_mean": round(float(a[:, 5].mean()), 1),
        "generate_plus_compile_ms": {
            "mean": round(float(total.mean()), 1),
            "median": round(float(np.median(total)), 1),
            "p95": round(float(np.percentile(total, 95)), 1),
        },
    }
    write_result(args.out, result)
    print(json.dumps(result, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
