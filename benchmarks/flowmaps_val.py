"""FlowMaps on the development homes (benchmarks/val100.json), paired per object with FreqPrior, HOMER and
the oracle posterior: minFDE@50, the receptacle log-loss and top-1 of the belief, by horizon and by class.

    python benchmarks/flowmaps_val.py --habit 2 [--flowmaps PATH [PATH ...]] [--homes 100] [--large 25]
    python benchmarks/flowmaps_val.py --figure PNG --results RESULT [RESULT ...]

Two sets of queries per home, every object of it:
  protocol  every third of the distributional protocol's (tau, tau_f) pairs (`eval.core.protocol.query_pairs`):
            10 an object, spanning the protocol's taus and horizons
  horizons  at the first and third of the protocol's taus, one tau_f drawn from each horizon bin (1 h, 2-24 h,
            25-168 h, 169 h and more; seeded by habit, home and tau), 8 an object
Each method answers K = 50 samples per query (minFDE@50 and the belief the distributional protocol
scores: the samples on the tops they rest on, with the belief search's floor); FreqPrior, HOMER and the
oracle also give their exact beliefs. FlowMaps' belief is also scored from 100, 500 and 2000 samples on
the horizon queries at tau = 0 of the first `--large` homes, so a belief's sampling noise is not charged
to the model. `--flowmaps` takes checkpoint folders (a shipped one, a run's flow/last or one of its snapshots);
each is labelled by its path. Per-query rows (with the receptacle each sample rests on, counted, so
that another belief rule can be scored from them) are kept under `--cache`, a file a method and the content of
what it loaded (rows are reused when the file is complete; a checkpoint replaced in place is scored
afresh); the summary goes to benchmarks/results/flowmaps_val_habit<h>.json (`--out`).

`--figure` draws result files (one a habit; of each, its last --flowmaps model) by horizon, beside the references:
the receptacle log-loss and minFDE@50, FlowMaps' bars the 95 % interval of its paired difference to HOMER
(log-loss) and to FreqPrior (minFDE@50).

Pairing: every figure is a mean over objects of the object's mean over its queries; a difference
between two methods is taken object by object, with its standard error over objects (each model against
the references, and every further --flowmaps model against the first). The gap closed is
(FreqPrior - FlowMaps) / (FreqPrior - oracle).
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from collections import defaultdict
from pathlib import Path

import sim  # noqa: F401  (MUJOCO_GL before anything imports mujoco)
from sim.dataset import home_path, load_home

import numpy as np
import torch
from harness import RESULTS, add_habit_option, write_result
from harness import parser as benchmark_parser
from tqdm import tqdm

from eval.core import metrics
from eval.core.protocol import K_SAMPLES, N_TAU, Belief, query_at, query_pairs
from eval.core.provenance import content_hash
from eval.env.belief_search import floored
from eval.methods import build_method
from eval.methods.flowmaps_method import FlowMaps

HOMES_FILE = Path(__file__).resolve().parent / "val100.json"
BASELINES = ("freqprior", "homer", "oracle_posterior")
HORIZON_BINS = {"1 h": (1, 1), "2-24 h": (2, 24), "1-7 days": (25, 168), "beyond": (169, 10_000)}
LARGE_COUNTS = (50, 100, 500, 2000)
PROTOCOL_STRIDE = 3  # every third of the protocol's 30 pairs an object: 10, spanning its taus and horizons
HORIZON_TAU_STRIDE = 2  # the first and third of the protocol's taus: 8 horizon queries an object


def horizon_bin(hours: int) -> str:
    return next(name for name, (low, high) in HORIZON_BINS.items() if low <= hours <= high)


def horizon_pairs(T: int, habit: int, seed: int) -> list[tuple[int, int]]:
    """At the protocol's taus, one tau_f from each horizon bin that fits before T."""
    rng = np.random.default_rng([habit, seed, 17])
    pairs = []
    for tau in np.linspace(0, T - 2, N_TAU).round().astype(int)[::HORIZON_TAU_STRIDE]:
        for low, high in HORIZON_BINS.values():
            high = min(high, T - 1 - int(tau))
            if low <= high:
                pairs.append((int(tau), int(tau) + int(rng.integers(low, high + 1))))
    return pairs


def home_queries(record, habit: int) -> list[tuple[str, object]]:
    T = record.assignment.shape[0]
    out = []
    protocol = query_pairs(T)[::PROTOCOL_STRIDE]
    for name, pairs in (("protocol", protocol), ("horizons", horizon_pairs(T, habit, record.home.seed))):
        for target in range(len(record.home.objects)):
            for tau, tau_f in pairs:
                out.append((name, query_at(record.home, habit, record.assignment, record.boxes, target, tau, tau_f)))
    return out


def belief_row(home, query, belief: Belief, truth: int) -> tuple[float, float]:
    masses = floored(home, belief, query.target_size)
    best = max(masses, key=masses.get)
    return metrics.receptacle_log_loss(masses, truth), float(best == truth)


def score_home(method, record, habit: int, large: bool) -> list[dict]:
    """One row per query of the home: minFDE@50, the belief's log-loss and top-1 (where the object rests on
    a receptacle at tau_f), from the K samples, the exact belief and, with `large`, from more samples."""
    home = record.home
    asked = home_queries(record, habit)
    queries = [q for _, q in asked]
    rng = np.random.default_rng([habit, home.seed, 5])
    samples = method.sample_many(queries, K_SAMPLES, rng)
    extra = {}
    if large:
        horizon = [i for i, (name, query) in enumerate(asked) if name == "horizons" and query.tau == 0]
        drawn = method.sample_many([queries[i] for i in horizon], LARGE_COUNTS[-1], rng)
        extra = dict(zip(horizon, drawn))
    rows = []
    for i, ((name, query), cloud) in enumerate(zip(asked, samples)):
        truth_box = record.boxes[query.tau_f, query.target, :3]
        truth = int(record.assignment[query.tau_f, query.target])
        row = {
            "set": name,
            "home": home.seed,
            "object": query.target,
            "class": query.target_class,
            "tau": query.tau,
            "tau_f": query.tau_f,
            "bin": horizon_bin(query.tau_f - query.tau),
            "moved": bool(truth != int(record.assignment[query.tau, query.target])),
            "minFDE": metrics.min_fde(cloud, truth_box),
        }
        if truth >= 0:
            row["receptacle"] = truth
            belief = Belief.of_points(home, cloud)
            row["counts"] = {int(r): int(round(m * len(cloud))) for r, m in zip(belief.receptacles, belief.mass)}
            row["logloss"], row["top1"] = belief_row(home, query, belief, truth)
            if method.exact_belief:
                row["logloss_exact"], row["top1_exact"] = belief_row(home, query, method.belief(query, None), truth)
            if i in extra:
                for n in LARGE_COUNTS:
                    belief = Belief.of_points(home, extra[i][:n])
                    row[f"logloss@{n}"], row[f"top1@{n}"] = belief_row(home, query, belief, truth)
                row["counts@2000"] = {int(r): int(round(m * n)) for r, m in zip(belief.receptacles, belief.mass)}
        rows.append(row)
    return rows


def cache_file(cache: Path, habit: int, label: str, method) -> Path:
    """Where the method's rows are kept: named by its label and by what it loaded (the checkpoints' content
    hash), so that a checkpoint replaced at the same path is scored afresh."""
    name = label.replace("/", "_").strip("_")
    if method.checkpoints:
        digest = hashlib.sha256("".join(content_hash(p) for p in method.checkpoints).encode()).hexdigest()
        name += f"@{digest[:12]}"
    return cache / f"habit{habit}" / f"{name}.jsonl"


def rows_of(label: str, method, habit: int, seeds: list[int], data: Path, cache: Path, large: int) -> list[dict]:
    """The method's rows on the homes, from the cache when it holds them all."""
    path = cache_file(cache, habit, label, method)
    if path.is_file():
        rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
        if {r["home"] for r in rows} >= set(seeds):
            return [r for r in rows if r["home"] in set(seeds)]
    path.parent.mkdir(parents=True, exist_ok=True)
    done = {}
    if path.is_file():  # an interrupted run: keep its homes
        for line in path.read_text().splitlines():
            if line.strip():
                row = json.loads(line)
                done.setdefault(row["home"], []).append(row)
    rows = []
    with open(path, "a") as out:
        for k, seed in enumerate(tqdm(seeds, desc=f"{label} habit {habit}", unit="home")):
            if seed in done:
                rows += done[seed]
                continue
            record = load_home(home_path(data, habit, "val", seed))
            home_rows = score_home(method, record, habit, large=k < large and not method.exact_belief)
            out.write("".join(json.dumps(r) + "\n" for r in home_rows))
            out.flush()
            rows += home_rows
    return rows


def per_object(rows: list[dict], column: str, where=lambda r: True) -> dict[tuple, float]:
    groups = defaultdict(list)
    for r in rows:
        if column in r and where(r):
            groups[(r["home"], r["object"])].append(r[column])
    return {key: float(np.mean(v)) for key, v in groups.items()}


def paired(a: dict, b: dict) -> dict:
    keys = sorted(set(a) & set(b))
    d = np.array([a[k] - b[k] for k in keys])
    return {"mean": float(d.mean()), "se": float(d.std(ddof=1) / np.sqrt(len(d))), "objects": len(keys)}


def mean_of(values: dict) -> float | None:
    return float(np.mean(list(values.values()))) if values else None


def summarise(runs: dict[str, list[dict]], models: list[str]) -> dict:
    """Means, paired differences and gaps closed; FreqPrior, HOMER and the oracle are the references."""
    columns = {
        "minFDE@50": ("minFDE", "minFDE"),
        "logloss@50": ("logloss", "logloss"),
        "top1@50": ("top1", "top1"),
        "logloss (exact where the method has it)": ("logloss", "logloss_exact"),
        "top1 (exact where the method has it)": ("top1", "top1_exact"),
    }
    out: dict = {"protocol": {}, "horizons": {}, "large_samples": {}, "classes": {}}
    for part, where in (("protocol", lambda r: r["set"] == "protocol"), ("horizons", lambda r: r["set"] == "horizons")):
        for bin_name in [None, *HORIZON_BINS] if part == "horizons" else [None]:
            scope = lambda r, w=where, b=bin_name: w(r) and (b is None or r["bin"] == b)
            table = {}
            for name, (model_column, exact_column) in columns.items():
                values = {}
                for label, rows in runs.items():
                    column = exact_column if any(exact_column in r for r in rows) else model_column
                    values[label] = per_object(rows, column, scope)
                entry = {label: mean_of(v) for label, v in values.items()}
                for model in models:
                    for ref in BASELINES:
                        if ref in values and values[model] and values[ref]:
                            entry[f"{model} - {ref}"] = paired(values[model], values[ref])
                    if model != models[0] and values[model] and values[models[0]]:  # each model against the first
                        entry[f"{model} - {models[0]}"] = paired(values[model], values[models[0]])
                    if name.startswith(("minFDE", "logloss")) and {"freqprior", "oracle_posterior"} <= set(values):
                        fp, oracle = entry["freqprior"], entry["oracle_posterior"]
                        entry[f"{model} gap closed"] = (fp - entry[model]) / (fp - oracle) if fp != oracle else None
                        if "homer" in values:
                            entry["homer gap closed"] = (fp - entry["homer"]) / (fp - oracle) if fp != oracle else None
                table[name] = entry
            out[part if bin_name is None else f"horizons {bin_name}"] = table
    for model in models:
        rows = [r for r in runs[model] if "logloss@50" in r]
        if rows:
            out["large_samples"][model] = {
                f"{kind}@{n}": mean_of(per_object(rows, f"{kind}@{n}"))
                for kind in ("logloss", "top1")
                for n in LARGE_COUNTS
            }
            out["large_samples"][model]["objects"] = len(per_object(rows, "logloss@50"))
    counts = defaultdict(int)
    for r in next(iter(runs.values())):
        if r["set"] == "protocol":
            counts[r["class"]] += 1
    for cls in sorted(counts, key=counts.get, reverse=True):
        scope = lambda r, c=cls: r["set"] == "protocol" and r["class"] == c
        out["classes"][cls] = {
            label: {
                "minFDE@50": mean_of(per_object(rows, "minFDE", scope)),
                "logloss": mean_of(
                    per_object(rows, "logloss_exact" if any("logloss_exact" in r for r in rows) else "logloss", scope)
                ),
            }
            for label, rows in runs.items()
        }
        out["classes"][cls]["queries"] = counts[cls]
    return out


def print_summary(summary: dict, models: list[str]) -> None:
    labels = [*models, *[b for b in BASELINES if b in summary["protocol"]["minFDE@50"]]]
    for part in ("protocol", "horizons", *[f"horizons {b}" for b in HORIZON_BINS]):
        print(f"\n{part}:")
        for name, entry in summary[part].items():
            cells = "  ".join(f"{label} {entry[label]:.4f}" for label in labels if entry.get(label) is not None)
            print(f"  {name:42s} {cells}")
            for model in models:
                pairs = [
                    f"-{ref} {entry[k]['mean']:+.4f} ({entry[k]['se']:.4f})"
                    for ref in BASELINES
                    if (k := f"{model} - {ref}") in entry
                ]
                gap = entry.get(f"{model} gap closed")
                print(
                    f"  {'':42s} {model}: {'  '.join(pairs)}" + (f"  gap closed {gap:.0%}" if gap is not None else "")
                )
    for model, values in summary["large_samples"].items():
        print(
            f"\n{model}, belief from n samples ({values['objects']} objects): "
            + "  ".join(f"{k} {v:.4f}" for k, v in values.items() if k != "objects")
        )


FIGURE_PANELS = (
    ("logloss@50", "receptacle log-loss (nats)", "homer"),
    ("minFDE@50", "minFDE@50 (m)", "freqprior"),
)
FIGURE_STYLE = {
    "freqprior": ("FreqPrior", "tab:gray", "-"),
    "homer": ("HOMER", "tab:green", "-"),
    "oracle_posterior": ("oracle", "k", "--"),
}


def horizon_figure(results: list[dict], out: Path) -> Path:
    """One column a habit: each row's metric by horizon for the result's last FlowMaps model and the references,
    FlowMaps' bars the 95 % interval (1.96 SE over objects) of its paired difference to the row's reference."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    bins = list(HORIZON_BINS)
    x = np.arange(len(bins))
    fig, axes = plt.subplots(
        len(FIGURE_PANELS), len(results), figsize=(4.2 * len(results), 6.4), squeeze=False, sharex=True
    )
    for column, result in enumerate(results):
        model = result["models"][-1]
        for row, (metric, label, reference) in enumerate(FIGURE_PANELS):
            ax = axes[row][column]
            parts = [result[f"horizons {b}"][metric] for b in bins]
            for name, (shown, colour, style) in FIGURE_STYLE.items():
                ax.plot(x, [part[name] for part in parts], style, color=colour, marker="o", ms=4, label=shown)
            half = [1.96 * part[f"{model} - {reference}"]["se"] for part in parts]
            ax.errorbar(
                x,
                [part[model] for part in parts],
                yerr=half,
                color="tab:blue",
                marker="o",
                ms=5,
                capsize=3,
                lw=2,
                label="FlowMaps",
            )
            ax.grid(alpha=0.3)
            if column == 0:
                ax.set_ylabel(label)
            if row == 0:
                ax.set_title(f"habit {result['habit']} ({result['homes']} development homes)")
            if row == len(FIGURE_PANELS) - 1:
                ax.set_xticks(x, bins)
                ax.set_xlabel("horizon tau_f - tau")
    axes[0][0].legend(loc="lower right", fontsize=8)
    fig.suptitle(
        "FlowMaps by horizon; bars: 95 % interval of the paired difference to HOMER (log-loss) or FreqPrior (minFDE)",
        fontsize=10,
    )
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv=None) -> int:
    parser = benchmark_parser(__doc__, data=True)
    add_habit_option(parser, default=2)
    parser.add_argument(
        "--flowmaps",
        type=Path,
        nargs="*",
        default=None,
        help="FlowMaps checkpoint folders (default: the shipped cpu model of the habit)",
    )
    parser.add_argument("--homes", type=int, default=100, help="the first N homes of val100.json (default 100)")
    parser.add_argument(
        "--large",
        type=int,
        default=10,
        help="homes whose FlowMaps beliefs are also scored from 100-2000 samples (default 10)",
    )
    parser.add_argument(
        "--no-baselines", action="store_true", help="FlowMaps only (the references still load from the cache)"
    )
    parser.add_argument(
        "--reference",
        action="append",
        default=[],
        metavar="METHOD=ROOT",
        help="also a registered method loaded from another checkpoints root (e.g. homer=runs/homer_norooms), "
        "labelled METHOD@ROOT",
    )
    parser.add_argument("--cache", type=Path, default=Path("outputs/flowmaps_val"), help="per-query rows")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument(
        "--out", type=Path, default=None, help="summary file (default results/flowmaps_val_habit<h>.json)"
    )
    parser.add_argument("--figure", type=Path, help="draw --results files by horizon into this PNG (no measuring)")
    parser.add_argument("--results", type=Path, nargs="+", default=[], help="--figure: result files, one a habit")
    args = parser.parse_args(argv)
    if args.figure:
        if not args.results:
            print("error: --figure draws result files: give them with --results", file=sys.stderr)
            return 2
        unreadable = [str(p) for p in args.results if not p.is_file()]
        if unreadable:
            print(f"error: no result file {unreadable[0]}", file=sys.stderr)
            return 2
        print(f"wrote {horizon_figure([json.loads(p.read_text()) for p in args.results], args.figure)}")
        return 0
    torch.set_num_threads(args.threads)
    seeds = json.loads(HOMES_FILE.read_text())["seeds"][: args.homes]
    missing = [s for s in seeds if not home_path(args.data, args.habit, "val", s).is_file()]
    if missing:
        print(
            f"error: {len(missing)} development homes missing under {args.data} (first {missing[0]}); "
            f"generate the validation split: python -m sim.dataset --habit {args.habit}",
            file=sys.stderr,
        )
        return 2
    paths = args.flowmaps or [Path("checkpoints") / f"habit{args.habit}" / "cpu"]
    started = time.perf_counter()
    runs: dict[str, list[dict]] = {}
    for path in paths:
        runs[str(path)] = rows_of(str(path), FlowMaps(path), args.habit, seeds, args.data, args.cache, args.large)
    for name in BASELINES:
        cached = args.cache / f"habit{args.habit}" / f"{name}.jsonl"
        if args.no_baselines and not cached.is_file():
            continue
        method = build_method(name, args.habit, args.data)
        runs[name] = rows_of(name, method, args.habit, seeds, args.data, args.cache, 0)
    for reference in args.reference:
        name, _, root = reference.partition("=")
        method = build_method(name, args.habit, args.data, checkpoints=[Path(root)])
        runs[f"{name}@{root}"] = rows_of(f"{name}@{root}", method, args.habit, seeds, args.data, args.cache, 0)
    models = [str(p) for p in paths] + [f"{r.partition('=')[0]}@{r.partition('=')[2]}" for r in args.reference]
    summary = summarise(runs, models)
    print_summary(summary, models)
    result = {
        "habit": args.habit,
        "homes": len(seeds),
        "homes_file": HOMES_FILE.name,
        "large_homes": args.large,
        "seconds": round(time.perf_counter() - started, 1),
        "models": models,
        **summary,
    }
    write_result(args.out or RESULTS / f"flowmaps_val_habit{args.habit}.json", result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
