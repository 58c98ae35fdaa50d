"""How cost grows, so a run's time can be predicted: ObjNav episode cost against home size, FlowMaps
sampling cost against the number of samples, and data generation against the number of homes.

    python benchmarks/cost_growth.py --run <objnav output folder> [--data data] [--homes 50 100 200]

`--run` is a finished `eval/objnav.py` run (its episodes.jsonl: each row's wall_time_s, grouped by
the home's rooms and receptacles, with a least-squares fit of seconds per episode on control ticks
and receptacles). Sampling: one habit-2 query on one thread, 25 to 400 samples, the fastest of 10.
Data generation: habit 3, `python -m sim.dataset --workers 2` on N train homes (and one validation
homes), fresh folder each, and one home at a time on one process for the per-home cost against its
size. Only meaningful on an otherwise idle machine. Writes benchmarks/results/cost_growth.json (each part
with the date it was measured; without --run the episode part keeps its last values).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from harness import parser as benchmark_parser  # noqa: E402
from harness import write_result

ROOT = Path(__file__).resolve().parents[1]
SAMPLE_COUNTS = (25, 50, 100, 200, 400)


def fit(columns: dict[str, np.ndarray], y: np.ndarray) -> dict:
    """Least squares y ~ intercept + sum_k b_k x_k: coefficients and R^2."""
    names = list(columns)
    design = np.column_stack([np.ones(len(y))] + [columns[n] for n in names])
    coef, *_ = np.linalg.lstsq(design, y, rcond=None)
    residual = y - design @ coef
    r2 = 1.0 - float(residual @ residual) / float(((y - y.mean()) ** 2).sum())
    return {"intercept": float(coef[0]), **{n: float(c) for n, c in zip(names, coef[1:])}, "r2": r2}


def episodes(run: Path, data: Path) -> dict:
    from sim.dataset import home_path, load_home

    rows = [json.loads(line) for line in (run / "episodes.jsonl").read_text().splitlines() if line.strip()]
    habit = rows[0]["habit"]
    size = {}
    for seed in sorted({r["home_seed"] for r in rows}):
        home = load_home(home_path(data, habit, "val", seed)).home
        size[seed] = (len(home.rooms), len(home.receptacles))
    per_home = []
    for seed, (rooms, receptacles) in sorted(size.items(), key=lambda kv: kv[1]):
        mine = [r for r in rows if r["home_seed"] == seed]
        per_home.append(
            {
                "home": seed,
                "rooms": rooms,
                "receptacles": receptacles,
                "episodes": len(mine),
                "mean_steps": float(np.mean([r["steps"] for r in mine])),
                "mean_s": float(np.mean([r["wall_time_s"] for r in mine])),
            }
        )
    seconds = np.array([r["wall_time_s"] for r in rows])
    steps = np.array([r["steps"] for r in rows], dtype=float)
    receptacles = np.array([size[r["home_seed"]][1] for r in rows], dtype=float)
    return {
        "run": str(run),
        "method": rows[0]["method"],
        "habit": habit,
        "episodes": len(rows),
        "mean_s": float(seconds.mean()),
        "per_home": per_home,
        "fit_s_per_episode": fit({"steps": steps, "receptacles": receptacles}, seconds),
    }


def sampling(data: Path) -> dict:
    from sim.dataset import ensure_split, home_path, load_home

    import torch

    from flowmaps.data import scene_from_arrays
    from flowmaps.predict import FlowMapsPredictor

    torch.set_num_threads(1)
    predictor = FlowMapsPredictor.from_checkpoint(ROOT / "checkpoints" / "habit2" / "cpu")
    record = load_home(home_path(data, 2, "val", ensure_split(data, 2)[0]))
    tau = 100
    scene = scene_from_arrays(
        record.receptacle_boxes, record.receptacle_classes, record.boxes[tau], record.object_classes, tau
    )
    query, tau_f = torch.tensor([int(record.object_classes[0])]), torch.tensor([tau + 30])
    # the queried object itself, for a network conditioned on it (ignored otherwise)
    given = {"query_objects": torch.tensor([0])}
    out = {}
    for n in SAMPLE_COUNTS:
        times = []
        for _ in range(11):
            generator = torch.Generator().manual_seed(0)
            start = time.perf_counter()
            predictor.sample_boxes(scene, query, tau_f, n, generator, **given)
            times.append(time.perf_counter() - start)
        out[str(n)] = 1000 * min(times[1:])
    counts = np.array(SAMPLE_COUNTS, dtype=float)
    return {"one_query_ms": out, "fit_ms": fit({"samples": counts}, np.array(list(out.values())))}


def generation(counts: list[int], per_home: int) -> dict:
    from sim.dataset import VAL_SEED_BASE, home_file
    from sim.homes import generate_home

    totals = {}
    for n in counts:
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "sim.dataset",
                    "--habit",
                    "3",
                    "--train",
                    str(n),
                    "--val",
                    "1",
                    "--workers",
                    "2",
                    "--out",
                    tmp,
                ],
                cwd=ROOT,
                check=True,
                capture_output=True,
            )
            totals[str(n)] = time.perf_counter() - start
    homes = []
    home_file(3, VAL_SEED_BASE + 999)  # warm-up: the imports and the compiled placement loop's load stay out
    for seed in range(per_home):
        start = time.perf_counter()
        home_file(3, seed)
        seconds = time.perf_counter() - start
        home = generate_home(seed)
        homes.append((len(home.rooms), len(home.receptacles), len(home.objects), seconds))
    rooms, receptacles, objects, seconds = (np.array(c, dtype=float) for c in zip(*homes))
    by_rooms = {str(int(r)): float(seconds[rooms == r].mean()) for r in sorted(set(rooms))}
    return {
        "habit": 3,
        "workers": 2,
        "total_s": totals,
        "fit_total_s": fit({"homes": np.array(counts, dtype=float)}, np.array(list(totals.values()))),
        "one_process_per_home_s": {
            "homes": per_home,
            "mean": float(seconds.mean()),
            "by_rooms": by_rooms,
            "fit": fit({"receptacles": receptacles, "objects": objects}, seconds),
        },
    }


def main() -> int:
    parser = benchmark_parser(__doc__, out="cost_growth.json", data=True)
    parser.add_argument("--run", type=Path, help="a finished eval/objnav.py output folder (episode costs)")
    parser.add_argument("--homes", type=int, nargs="+", default=[50, 100, 200], help="data generation sizes")
    parser.add_argument("--per-home", type=int, default=60, help="homes timed one at a time (default 60)")
    args = parser.parse_args()
    if args.run is not None and not (args.run / "episodes.jsonl").is_file():
        parser.error(f"{args.run} holds no episodes.jsonl; give a finished eval/objnav.py output folder")
    # each part records the day it was measured; a part left out (episodes without --run) keeps its last values
    result = json.loads(args.out.read_text()) if args.out.is_file() else {}
    today = time.strftime("%Y-%m-%d")
    if args.run is not None:
        result["episodes"] = {**episodes(args.run, args.data), "date": today}
    result["sampling"] = {**sampling(args.data), "date": today}
    result["generation"] = {**generation(args.homes, args.per_home), "date": today}
    write_result(args.out, result)
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
