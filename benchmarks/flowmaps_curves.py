"""Learning curves of FlowMaps trainings on the development homes (benchmarks/val100.json): validation loss,
minFDE@50 and the receptacle log-loss at each snapshot, beside FreqPrior, HOMER and the oracle.

    python benchmarks/flowmaps_curves.py --habit 2 --runs RUN [RUN ...] [--labels NAME ...] [--homes 15] [--every 1]

A RUN is a training's output folder for one habit and configuration (`python -m flowmaps.train --out OUT
--snapshots N` writes OUT/habit<h>/<config>/flow/ with metrics.jsonl and snapshots/stepNNNNNN/). The
validation loss is the trainer's (metrics.jsonl: the flow-matching loss on validation homes, every 500
steps); minFDE@50 and the log-loss are `benchmarks/flowmaps_val.py`'s, on its protocol queries (10 an
object) of the first --homes homes, with the same per-query cache (outputs/flowmaps_val), so a snapshot
scored once is not scored again and a later full run reuses its homes. The references are scored on the
same homes (from the cache when present). `--every K` scores every K-th snapshot (the last always);
`--checkpoint PATH` adds a finished model (by default the habit's shipped one) as a star at its step.
Writes benchmarks/results/flowmaps_curves_habit<h>.json (`--out`) and the figure flowmaps_curves_habit<h>.png
beside it.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import sim  # noqa: F401  (MUJOCO_GL before anything imports mujoco)
from sim.dataset import home_path

import matplotlib
import torch
from flowmaps_val import BASELINES, HOMES_FILE, rows_of, summarise
from harness import RESULTS, add_habit_option, write_result
from harness import parser as benchmark_parser

from eval.methods import build_method
from eval.methods.flowmaps_method import FlowMaps

matplotlib.use("Agg")
from matplotlib import pyplot as plt  # noqa: E402

METRICS = {"minFDE@50": "minFDE@50 (m)", "logloss (exact where the method has it)": "receptacle log-loss (nats)"}
REFERENCE_STYLE = {
    "freqprior": ("FreqPrior", "tab:gray"),
    "homer": ("HOMER", "tab:green"),
    "oracle_posterior": ("oracle", "k"),
}


def snapshots(run: Path, every: int) -> list[tuple[int, Path]]:
    """(step, folder) of the run's snapshots, every `every`-th and the last."""
    found = sorted(
        (int(m[1]), p) for p in (run / "flow" / "snapshots").glob("step*") if (m := re.fullmatch(r"step(\d+)", p.name))
    )
    return [s for k, s in enumerate(found) if k % every == every - 1 or k == len(found) - 1]


def validation_losses(run: Path) -> list[tuple[int, float]]:
    path = run / "flow" / "metrics.jsonl"
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.is_file() else []
    return [(r["step"], r["validation_loss"]) for r in rows if "validation_loss" in r]


def plot(result: dict, path: Path) -> None:
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), constrained_layout=True)
    for run in result["runs"]:
        steps, losses = zip(*run["validation_loss"]) if run["validation_loss"] else ((), ())
        axes[0].plot(steps, losses, label=run["label"])
        for ax, metric in zip(axes[1:], METRICS):
            points = [(s["step"], s[metric]) for s in run["snapshots"]]
            if points:
                ax.plot(*zip(*points), marker="o", label=run["label"])
    for ax, (metric, title) in zip(axes[1:], METRICS.items()):
        for name, value in result["references"][metric].items():
            label, colour = REFERENCE_STYLE[name]
            ax.axhline(value, color=colour, linestyle="--", linewidth=1, label=label)
        ax.set_title(f"{title}, {result['homes']} development homes")
    for point in result["checkpoints"]:
        for ax, metric in zip(axes[1:], METRICS):
            ax.plot(point["step"], point[metric], marker="*", markersize=12, linestyle="", label=point["label"])
    axes[0].set_title("validation loss (flow matching)")
    for ax in axes:
        ax.set_xlabel("training step")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"FlowMaps learning curves, habit {result['habit']}")
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None) -> int:
    parser = benchmark_parser(__doc__, data=True)
    add_habit_option(parser, default=2)
    parser.add_argument("--runs", type=Path, nargs="+", required=True, help="training folders (OUT/habit<h>/<config>)")
    parser.add_argument(
        "--labels", nargs="+", metavar="NAME", help="the runs' names in the figure (default each folder's name)"
    )
    parser.add_argument("--homes", type=int, default=15, help="the first N homes of val100.json (default 15)")
    parser.add_argument("--every", type=int, default=1, help="score every K-th snapshot (default every one)")
    parser.add_argument(
        "--checkpoint",
        type=Path,
        nargs="*",
        default=None,
        help="finished models drawn at their step (default: the habit's shipped checkpoints/habit<h>/cpu)",
    )
    parser.add_argument("--cache", type=Path, default=Path("outputs/flowmaps_val"), help="per-query rows")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument(
        "--out", type=Path, default=None, help="result file (default results/flowmaps_curves_habit<h>.json)"
    )
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    seeds = json.loads(HOMES_FILE.read_text())["seeds"][: args.homes]
    missing = [s for s in seeds if not home_path(args.data, args.habit, "val", s).is_file()]
    bad = [r for r in args.runs if not (r / "flow").is_dir()]
    if missing or bad:
        what = f"{bad[0]} is not a training folder (no flow/)" if bad else f"development home {missing[0]} missing"
        print(f"error: {what}", file=sys.stderr)
        return 2
    if args.labels is not None and len(args.labels) != len(args.runs):
        print(f"error: --labels names {len(args.labels)} runs, --runs gives {len(args.runs)}", file=sys.stderr)
        return 2
    labels = args.labels or [run.name for run in args.runs]
    references = {
        name: rows_of(name, build_method(name, args.habit, args.data), args.habit, seeds, args.data, args.cache, 0)
        for name in BASELINES
    }
    runs = []
    for run, label in zip(args.runs, labels):
        scored = []
        for step, folder in snapshots(run, args.every):
            rows = rows_of(str(folder), FlowMaps(folder), args.habit, seeds, args.data, args.cache, 0)
            table = summarise({str(folder): rows, **references}, [str(folder)])["protocol"]
            scored.append({"step": step, **{m: table[m][str(folder)] for m in METRICS}})
        runs.append(
            {"label": label, "folder": str(run), "validation_loss": validation_losses(run), "snapshots": scored}
        )
    checkpoints = []
    for folder in (
        args.checkpoint if args.checkpoint is not None else [Path("checkpoints") / f"habit{args.habit}" / "cpu"]
    ):
        rows = rows_of(str(folder), FlowMaps(folder), args.habit, seeds, args.data, args.cache, 0)
        table = summarise({str(folder): rows, **references}, [str(folder)])["protocol"]
        step = json.loads((folder / "checkpoint.json").read_text())["step"]
        checkpoints.append({"label": str(folder), "step": step, **{m: table[m][str(folder)] for m in METRICS}})
    table = summarise(references, [])["protocol"]
    result = {
        "habit": args.habit,
        "homes": len(seeds),
        "homes_file": HOMES_FILE.name,
        "queries": "flowmaps_val's protocol queries",
        "references": {m: {name: table[m][name] for name in BASELINES} for m in METRICS},
        "runs": runs,
        "checkpoints": checkpoints,
    }
    out = args.out or RESULTS / f"flowmaps_curves_habit{args.habit}.json"
    write_result(out, result)
    plot(result, out.with_suffix(".png"))
    for run in runs:
        for s in run["snapshots"]:
            print(
                f"{run['label']:16s} step {s['step']:6d}  "
                + "  ".join(f"{m.split(' ')[0]} {s[m]:.4f}" for m in METRICS)
            )
    for point in checkpoints:
        print(
            f"{point['label']}  step {point['step']:6d}  "
            + "  ".join(f"{m.split(' ')[0]} {point[m]:.4f}" for m in METRICS)
        )
    print(f"wrote {out} and {out.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
