"""Speed, side by side with the code of an earlier commit: the main job, data generation, one
FlowMaps query and the distributional protocol, each run by both trees in turn on the same machine,
with the outputs compared (episodes row for row, data files byte for byte, samples value for value).

    python benchmarks/speed.py --before <commit> [--homes 200] [--repeats 2] [--skip data,...]

The earlier tree is checked out with `git worktree` into a temporary folder and run with this
interpreter (same packages). Parts: `main` (eval/objnav.py --habit 2 --method flowmaps, 625 episodes,
2 workers, MCAP on, minival homes generated in a fresh data folder as on a fresh clone), `data`
(python -m sim.dataset --habit 3 --workers 2 on the first `--homes` train and validation homes
each, or the whole data set with --homes 0), `query` (one query x 25 samples on one thread, the
fastest of 30 in a process, over 4 x `--repeats` processes a tree taken in turns; and one scene x
10 objects x 100 samples), `distributional` (eval/distributional.py
--habit 2 --methods flowmaps,freqprior, 2 workers). Times are wall clock, the fastest of
`--repeats` runs per tree; only meaningful on an otherwise idle machine. Writes
benchmarks/results/speed.json.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from harness import cpu_model, write_result
from harness import parser as benchmark_parser

ROOT = Path(__file__).resolve().parents[1]
PARTS = ("main", "data", "query", "distributional")
VOLATILE = ("wall_time_s", "mcap")  # per-run fields of an episode row
QUERY_PROCESSES = 4  # query processes per tree and repeat, alternating between the trees (the fastest counts)

QUERY = r"""
import hashlib, inspect, json, sys, time
import torch
torch.set_num_threads(1)
from flowmaps.data import scene_from_arrays
from flowmaps.predict import FlowMapsPredictor
from sim.dataset import ensure_split, home_path, load_home
data = sys.argv[1]
predictor = FlowMapsPredictor.from_checkpoint("checkpoints/habit2/cpu")
record = load_home(home_path(data, 2, "val", ensure_split(data, 2)[0]))
tau = 100
scene = scene_from_arrays(record.receptacle_boxes, record.receptacle_classes, record.boxes[tau],
                          record.object_classes, tau)
config = predictor.network.config
def fastest(classes, samples, repeats):
    times, out = [], None
    # the queried objects, for a model conditioned on them (older trees take no such arguments, or their
    # boxes as well)
    n = classes.shape[0]
    given = {}
    if getattr(config, "query_box", False) or getattr(config, "query_token", False):
        given["query_objects"] = torch.arange(n)
        if "query_boxes" in inspect.signature(predictor.sample_boxes).parameters:
            given["query_boxes"] = torch.from_numpy(record.boxes[tau, :n])
    for _ in range(repeats + 1):
        generator = torch.Generator().manual_seed(0)
        start = time.perf_counter()
        out = predictor.sample_boxes(scene, classes, torch.full(classes.shape, tau + 30), samples, generator, **given)
        times.append(time.perf_counter() - start)
    return min(times[1:]), hashlib.sha256(out.numpy().tobytes()).hexdigest()[:16]
one = fastest(torch.tensor([int(record.object_classes[0])]), 25, 30)
ten = fastest(torch.tensor([int(c) for c in record.object_classes[:10]]), 100, 5)
print(json.dumps({"one_query_25_s": one[0], "one_query_digest": one[1],
                  "ten_objects_100_s": ten[0], "ten_objects_digest": ten[1]}))
"""


def run(tree: Path, command: list[str], env: dict | None = None) -> float:
    """Seconds of wall clock of one command in `tree`; its output is dropped unless it fails."""
    start = time.perf_counter()
    done = subprocess.run(command, cwd=tree, capture_output=True, text=True, env={**os.environ, **(env or {})})
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed in {tree}:\n{done.stderr[-2000:]}")
    return seconds


def rows(path: Path) -> list[dict]:
    """An episodes.jsonl's rows by episode index (workers write them in the order their homes finish)."""
    found = [
        {k: v for k, v in json.loads(line).items() if k not in VOLATILE}
        for line in path.read_text().splitlines()
        if line.strip()
    ]
    return sorted(found, key=lambda row: row["index"])


def digest(folder: Path) -> str:
    h = hashlib.sha256()
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        h.update(str(path.relative_to(folder)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def main_job(trees: dict[str, Path], work: Path, repeats: int, keep: Path | None = None) -> dict:
    times, outputs = {name: [] for name in trees}, {}
    for k in range(repeats):
        for name, tree in trees.items():
            data, out = work / f"main_{name}_{k}" / "data", work / f"main_{name}_{k}" / "out"
            times[name].append(
                run(
                    tree,
                    [
                        sys.executable,
                        "eval/objnav.py",
                        "--habit",
                        "2",
                        "--method",
                        "flowmaps",
                        "--workers",
                        "2",
                        "--data",
                        str(data),
                        "--out",
                        str(out),
                    ],
                    {"MUJOCO_GL": "egl"},
                )
            )
            outputs[name] = rows(out / "episodes.jsonl")
            if keep is not None and name == "after" and k == repeats - 1:
                keep.mkdir(parents=True, exist_ok=True)
                for file in ("episodes.jsonl", "summary.json"):
                    shutil.copyfile(out / file, keep / file)
            if k < repeats - 1:
                shutil.rmtree(work / f"main_{name}_{k}")
    before, after = outputs["before"], outputs["after"]
    return {
        "command": "eval/objnav.py --habit 2 --method flowmaps --workers 2 (fresh data folder, MCAP on)",
        "episodes": len(after),
        "rows_differing": [r["index"] for r, s in zip(before, after) if r != s]
        + ([] if len(before) == len(after) else ["count"]),
        "seconds": times,
    }


def data_generation(trees: dict[str, Path], work: Path, repeats: int, homes: int) -> dict:
    split = [] if homes == 0 else ["--train", str(homes), "--val", str(homes)]
    times, digests = {name: [] for name in trees}, {}
    for k in range(repeats):
        for name, tree in trees.items():
            out = work / f"data_{name}_{k}"
            times[name].append(
                run(
                    tree,
                    [sys.executable, "-m", "sim.dataset", "--habit", "3", "--workers", "2", "--out", str(out), *split],
                )
            )
            digests[name] = digest(out)
            shutil.rmtree(out)
    return {
        "command": f"python -m sim.dataset --habit 3 --workers 2 {' '.join(split)}".strip(),
        "homes": "all (2706 + 918)" if homes == 0 else f"{homes} train + {homes} validation",
        "identical": digests["before"] == digests["after"],
        "digests": digests,
        "seconds": times,
    }


def query(trees: dict[str, Path], work: Path, repeats: int) -> dict:
    data = work / "query_data"
    found = {name: [] for name in trees}
    for _ in range(QUERY_PROCESSES * repeats):  # one process differs from the next by more than the code may
        for name, tree in trees.items():
            done = subprocess.run(
                [sys.executable, "-c", QUERY, str(data)],
                cwd=tree,
                capture_output=True,
                text=True,
                check=True,
                env={**os.environ, "OMP_NUM_THREADS": "1"},
            )
            found[name].append(json.loads(done.stdout.strip().splitlines()[-1]))
    out = {}
    for name, runs in found.items():
        out[name] = {
            "one_query_25_ms": min(1000 * r["one_query_25_s"] for r in runs),
            "ten_objects_100_ms": min(1000 * r["ten_objects_100_s"] for r in runs),
            "digests": [runs[0]["one_query_digest"], runs[0]["ten_objects_digest"]],
        }
    out["identical"] = out["before"]["digests"] == out["after"]["digests"]
    out["processes_per_tree"] = len(found["after"])
    return out


def distributional(trees: dict[str, Path], work: Path, repeats: int) -> dict:
    times, outputs = {name: [] for name in trees}, {}
    data = work / "dist_data"
    for k in range(repeats):
        for name, tree in trees.items():
            out = work / f"dist_{name}_{k}"
            times[name].append(
                run(
                    tree,
                    [
                        sys.executable,
                        "eval/distributional.py",
                        "--habit",
                        "2",
                        "--methods",
                        "flowmaps,freqprior",
                        "--workers",
                        "2",
                        "--data",
                        str(data),
                        "--out",
                        str(out),
                    ],
                )
            )
            outputs[name] = (out / "rows.jsonl").read_text()
            shutil.rmtree(out)
    return {
        "command": "eval/distributional.py --habit 2 --methods flowmaps,freqprior --workers 2",
        "identical": outputs["before"] == outputs["after"],
        "seconds": times,
    }


def main() -> int:
    parser = benchmark_parser(__doc__, out="speed.json")
    parser.add_argument("--before", required=True, help="the commit to compare against")
    parser.add_argument("--repeats", type=int, default=2, help="runs per tree and part (default 2; the fastest counts)")
    parser.add_argument(
        "--homes",
        type=int,
        default=200,
        help="data: train and validation homes each (default 200; 0: the whole habit-3 data set)",
    )
    parser.add_argument("--skip", default="", help=f"comma-separated parts to leave out ({', '.join(PARTS)})")
    parser.add_argument(
        "--keep-main",
        type=Path,
        help="copy the new code's main-job episodes.jsonl and summary.json here (for benchmarks/cost_growth.py --run)",
    )
    args = parser.parse_args()
    skip = {s for s in args.skip.split(",") if s}
    if skip - set(PARTS):
        parser.error(f"unknown parts {sorted(skip - set(PARTS))}; choose from {', '.join(PARTS)}")
    result = json.loads(args.out.read_text()) if args.out.is_file() else {}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        before = work / "before"
        subprocess.run(
            ["git", "worktree", "add", "--detach", str(before), args.before], cwd=ROOT, check=True, capture_output=True
        )
        try:
            trees = {"before": before, "after": ROOT}
            # what each part was measured on: parts are measured in different runs, so each keeps its own
            measured = {
                "date": time.strftime("%Y-%m-%d"),
                "cpu": cpu_model(),
                "cores": os.cpu_count(),
                "before": subprocess.run(
                    ["git", "rev-parse", "--short", args.before], cwd=ROOT, capture_output=True, text=True
                ).stdout.strip(),
                "after": subprocess.run(
                    ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
                ).stdout.strip(),
            }
            parts = {
                "main": lambda: main_job(trees, work, args.repeats, args.keep_main),
                "data": lambda: data_generation(trees, work, args.repeats, args.homes),
                "query": lambda: query(trees, work, args.repeats),
                "distributional": lambda: distributional(trees, work, args.repeats),
            }
            for name in PARTS:
                if name in skip:
                    continue
                print(f"measuring {name} ...", flush=True)
                entry = parts[name]()
                if "seconds" in entry:
                    fastest = {k: min(v) for k, v in entry["seconds"].items()}
                    entry["speedup"] = round(fastest["before"] / fastest["after"], 3)
                elif "before" in entry:
                    entry["speedup"] = round(entry["before"]["one_query_25_ms"] / entry["after"]["one_query_25_ms"], 3)
                entry["repeats"] = args.repeats
                entry["measured"] = measured
                result[name] = entry
                print(json.dumps(entry, indent=1), flush=True)
                write_result(args.out, result)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(before)], cwd=ROOT, capture_output=True)
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
