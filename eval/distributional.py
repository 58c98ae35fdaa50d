"""Distributional evaluation: the FlowMaps appendix protocol on the 25 minival homes (or the 100 test homes).

    python eval/distributional.py --habit 1 --methods flowmaps,freqprior,empirical_mean,mean_flowmaps,oracle_posterior
    python eval/distributional.py --habit all            # averaged over the three habits
    python -m eval.distributional --habit 1              # the same as a module; or flowmaps-distributional
    python eval/distributional.py --habit all --split test   # on the test split (the reported tables only)

Per (home, object): N_TAU evenly spaced tau in [0, T-2], up to 10 evenly spaced tau_f in (tau, T-1],
at most 30 pairs; K = 50 samples per pair. minFDE@50 and Rec@1 are averaged over pairs; density,
coverage, TV and JS once per (home, object) on the pooled clouds (all pairs' samples vs all pairs'
ground truth), left blank for point predictors. Each mean has its 95 % interval by the bootstrap over homes
(eval.core.bootstrap: a home's objects resampled together). Writes <out>/rows.jsonl, summary.json, table.md
(default outputs/distributional/<date-time>[_test]/).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from sim.dataset import HABIT_IDS, ensure_split, home_path, load_home
from sim.parallel import parallel_map

import numpy as np
from tqdm import tqdm

from eval.cli import (
    CommandParser,
    FlowMapsOptions,
    add_checkpoint_options,
    add_data_option,
    add_homes_options,
    add_llm_options,
    add_workers_option,
    bounded_int,
    llm_settings,
    output_error,
    output_is_input,
)
from eval.core import bootstrap, metrics, run_config
from eval.core.protocol import K_SAMPLES, Belief, query_at, query_pairs
from eval.core.provenance import checkpoint_record, describe, provenance, shipped_inputs
from eval.core.records import split_entry
from eval.core.run_folder import claim, homes_label
from eval.core.tables import BELIEF_COLUMNS, DISTRIBUTIONAL_COLUMNS, belief_cells, distributional_cells, markdown_table
from eval.env.belief_search import floored
from eval.llm.client import LLMError, LLMSettings
from eval.llm.prompts import merge_repair_summaries, repair_summary, repair_warning
from eval.methods import CHECKPOINT_ROOTS, build_method, method_options
from eval.methods.registry import PluginError, describe_methods, entry, method_names

BELIEF_K = (1, 5, 10)  # minFDE@K beside the protocol's 50
# The default run: the distributional table's methods that need no server.
DEFAULT_METHODS = tuple(name for name in method_names(tag="distributional") if name not in method_names(tag="llm"))


def plot_query(path: Path, method_name: str, record, query, samples: np.ndarray) -> None:
    """Top-down figure of one query: the home plan, the K samples, the truth at tau (dashed) and tau_f (solid)."""
    import matplotlib

    matplotlib.use("Agg")
    from sim.plot import draw_plan

    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    fig, ax = plt.subplots(figsize=(8, 8))
    draw_plan(ax, record.home, labels=True)
    ax.scatter(
        samples[:, 0], samples[:, 1], s=10, color="#1f77b4", alpha=0.7, zorder=6, label=f"{len(samples)} samples"
    )
    for tau, style, label in ((query.tau, "--", "truth at tau"), (query.tau_f, "-", "truth at tau_f")):
        cx, cy, _, sx, sy, _ = record.boxes[tau, query.target]
        ax.add_patch(
            Rectangle(
                (cx - sx / 2 - 0.1, cy - sy / 2 - 0.1),
                sx + 0.2,
                sy + 0.2,
                fill=False,
                ls=style,
                lw=1.6,
                color="#d62728",
                zorder=7,
                label=label,
            )
        )
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title(
        f"{method_name}: {query.target_class}, home {record.seed}, tau {query.tau} -> tau_f {query.tau_f}", fontsize=9
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def evaluate_home(method, record, habit: int, seed: int, plot_dir: Path | None = None, plots: int = 0) -> list[dict]:
    """Rows for every object of one home: per-pair point metrics plus the pooled shape metrics;
    with `plots`, a top-down figure of each of the home's first `plots` queries into `plot_dir`."""
    home = record.home
    T = record.assignment.shape[0]
    pairs = query_pairs(T)
    queries = [
        query_at(home, habit, record.assignment, record.boxes, target, tau, tau_f)
        for target in range(len(home.objects))
        for tau, tau_f in pairs
    ]
    asked = len(getattr(method, "replies", ()))  # an LLM method's exchanges so far, one per query
    samples = method.sample_many(queries, K_SAMPLES, np.random.default_rng([seed, habit, home.seed]))
    exchanges = list(getattr(method, "replies", ()))[asked:]
    for query, cloud in list(zip(queries, samples))[:plots]:
        plot_dir.mkdir(parents=True, exist_ok=True)
        name = f"{method.name}_habit{habit}_home{home.seed}_{query.target_class}_{query.tau}_{query.tau_f}.png"
        plot_query(plot_dir / name, method.name, record, query, cloud)
    rows = []
    for target, obj in enumerate(home.objects):
        mine = samples[target * len(pairs) : (target + 1) * len(pairs)]
        truths = np.array([record.boxes[tau_f, target, :3] for _, tau_f in pairs], dtype=float)
        fde = [metrics.min_fde(s, g) for s, g in zip(mine, truths)]
        rec = [metrics.recall_at_1(s, g) for s, g in zip(mine, truths)]
        row = {
            "habit": habit,
            "home": home.seed,
            "object": obj.cls,
            "pairs": len(pairs),
            "minFDE": float(np.mean(fde)),
            "Rec@1": float(np.mean(rec)),
        }
        for k in BELIEF_K:
            row[f"minFDE@{k}"] = float(np.mean([metrics.min_fde(s[:k], g) for s, g in zip(mine, truths)]))
        row.update(belief_scores(method, record, queries[target * len(pairs) : (target + 1) * len(pairs)], mine))
        if not method.is_point:
            pooled = np.concatenate(mine)
            row["Density"], row["Coverage"] = metrics.density_coverage(truths, pooled)
            p, q = metrics.floor_histograms(truths, pooled)
            row["TV"], row["JS"] = metrics.total_variation(p, q), metrics.jensen_shannon(p, q)
        if exchanges:  # the prompts and replies themselves are in the LLM cache
            row["llm"] = repair_summary(exchanges[target * len(pairs) : (target + 1) * len(pairs)])
        rows.append(row)
    return rows


def belief_scores(method, record, queries, samples) -> dict:
    """Mean log-loss and Brier score of the method's belief on the true receptacle at tau_f, over the
    object's queries where it rests on one. The belief: exact probabilities where the method has them, else
    its samples on the tops they rest on; both with the belief search's floor on the compatible rest, so
    that a receptacle no sample reached does not cost an infinite log-loss."""
    pairs = []
    for query, cloud in zip(queries, samples):
        truth = int(record.assignment[query.tau_f, query.target])
        if truth >= 0:
            belief = method.belief(query, None) if method.exact_belief else Belief.of_points(query.home, cloud)
            pairs.append((floored(query.home, belief, query.target_size), truth))
    return metrics.belief_scores(pairs)


def summarise(rows: list[dict]) -> dict:
    """Means over (home, object) rows of each column present."""
    return {
        c: float(np.mean([r[c] for r in rows]))
        for c in DISTRIBUTIONAL_COLUMNS + BELIEF_COLUMNS
        if rows and all(c in r for r in rows)
    }


def intervals(rows: list[dict]) -> dict:
    """The bootstrap intervals over homes of `summarise`'s means (eval.core.bootstrap): the (home, object) rows
    resampled with their home, within each habit."""
    columns = {c: [r[c] for r in rows] for c in summarise(rows)}
    return bootstrap.interval_record(columns, [(r["habit"], r["home"]) for r in rows], [r["habit"] for r in rows])


def distributional_table(summary: dict[str, dict], title: str) -> str:
    """The two tables, each mean with its interval where the summary holds them."""

    def bounds(values: dict) -> dict | None:
        return (values.get("intervals") or {}).get("bounds")

    rows = ([name, *distributional_cells(values, bounds(values))] for name, values in summary.items())
    beliefs = ([name, *belief_cells(values, bounds(values))] for name, values in summary.items())
    return (
        f"### {title}\n\n"
        + markdown_table(["method", *DISTRIBUTIONAL_COLUMNS], rows)
        + "\n\n"
        + f"### {title}: fewer samples, and the belief on the true receptacle\n\n"
        + markdown_table(["method", *BELIEF_COLUMNS], beliefs)
        + "\n"
    )


@dataclass
class DistributionalConfig(FlowMapsOptions):
    """One run of the distributional protocol, as `python eval/distributional.py` runs it: written to
    summary.json (`to_json`) and loadable from it (`from_json`). `methods`: registered names, installed
    plug-ins' names or `package.module:factory`."""

    habits: tuple[int, ...] = (1,)
    methods: tuple[str, ...] = DEFAULT_METHODS
    seed: int = 0
    split: str = "minival"  # or "test" (sim.dataset.EVALUATION_SPLITS)
    seeds: tuple[int, ...] | None = None  # homes of the split to run on instead of its own list
    homes: int | None = None  # the first N homes; None: all
    plots: int = 0  # top-down figures of the first N queries of the first home, per method
    llm: LLMSettings | None = None
    data: Path = Path("data")
    checkpoints: tuple[Path, ...] = CHECKPOINT_ROOTS
    out: Path | None = None
    workers: int = 1
    backend: str = "local"
    ray_address: str | None = None
    overwrite: bool = False  # replace a run already in `out`

    def to_json(self) -> dict:
        return run_config.to_json(self)

    @classmethod
    def from_json(cls, values: dict) -> DistributionalConfig:
        return run_config.from_json(cls, values)


@dataclass
class DistributionalResult:
    """What a run returns: per method its means (and per habit), the table and where they were written."""

    summary: dict[str, dict]
    table: str
    out: Path
    loaded: list[Path]
    seconds: float


def _setup_worker(config: DistributionalConfig, name: str, habit: int, data: Path, checkpoints, plot_home) -> dict:
    options = method_options(llm_settings=config.llm, **FlowMapsOptions.fields_of(config))
    return dict(
        method=build_method(name, habit, data, checkpoints, options, "distributional"),
        habit=habit,
        data=data,
        split=config.split,
        seed=config.seed,
        plot_dir=config.out / "plots",
        plots=config.plots,
        plot_home=plot_home,
    )


def _evaluate_seed(w: dict, home_seed: int) -> list[dict]:
    plots = w["plots"] if home_seed == w["plot_home"] else 0  # figures of the first home's queries
    return evaluate_home(
        w["method"],
        load_home(home_path(w["data"], w["habit"], w["split"], home_seed)),
        w["habit"],
        w["seed"],
        w["plot_dir"],
        plots,
    )


def run(config: DistributionalConfig, loaded: list[Path] | None = None, homes: dict | None = None) -> dict:
    """Every method on every habit's homes of the split; results do not depend on the workers (per-home
    seeds). The checkpoints and tables the methods load are appended to `loaded`; each habit's home seeds
    go into `homes`."""
    options, out = method_options(llm_settings=config.llm, **FlowMapsOptions.fields_of(config)), config.out
    data, checkpoints, habits = config.data, config.checkpoints, list(config.habits)
    seeds_of = {
        habit: ensure_split(data, habit, config.split, config.workers, config.seeds, config.homes) for habit in habits
    }
    if homes is not None:
        homes.update(seeds_of)
    out.mkdir(parents=True, exist_ok=True)
    summary: dict[str, dict] = {}
    with open(out / "rows.jsonl", "w") as rows_file:
        for name in config.methods:
            per_habit, method_rows = {}, []
            for habit in habits:
                method = build_method(name, habit, data, checkpoints, options, "distributional")
                for path in method.checkpoints:  # as every command does: what the numbers come from
                    print(f"{name} loads {describe(checkpoint_record(path))}")
                if loaded is not None:
                    loaded.extend(method.checkpoints)
                seeds = seeds_of[habit]
                inputs = (
                    (data, checkpoints)
                    if config.backend != "ray"
                    else shipped_inputs(data, habit, config.split, seeds, checkpoints, method.checkpoints)
                )  # with the settings, once
                per_home = list(
                    tqdm(
                        parallel_map(
                            _evaluate_seed,
                            seeds,
                            config.workers,
                            _setup_worker,
                            (config, name, habit, *inputs, seeds[0]),
                            backend=config.backend,
                            address=config.ray_address,
                        ),
                        total=len(seeds),
                        desc=f"{name} habit {habit}" + ("" if config.split == "minival" else f" {config.split}"),
                        unit="home",
                    )
                )
                rows = [row for home_rows in per_home for row in home_rows]
                for row in rows:
                    rows_file.write(json.dumps({"method": name, **split_entry(config.split), **row}) + "\n")
                per_habit[habit] = {**summarise(rows), "intervals": intervals(rows)}
                method_rows += rows
            means = {c: float(np.mean([v[c] for v in per_habit.values()])) for c in summarise(method_rows)}
            summary[name] = {**means, "intervals": intervals(method_rows)}
            summary[name]["per_habit"] = {str(h): v for h, v in per_habit.items()}
            llm_rows = [row["llm"] for row in method_rows if "llm" in row]
            if llm_rows:
                summary[name]["llm"] = merge_repair_summaries(llm_rows)
                if warning := repair_warning(summary[name]["llm"]):
                    print(warning, file=sys.stderr)
    return summary


def distributional(config: DistributionalConfig, recorded: argparse.Namespace | None = None) -> DistributionalResult:
    """Run the distributional protocol as `config` says (the CLI's code path): rows.jsonl, summary.json and
    table.md in `config.out`. `recorded`: the options the provenance records (default the configuration's).
    Errors: FileNotFoundError / ValueError / LLMError naming what is wrong, OSError from writing."""
    name = time.strftime("%Y%m%d-%H%M%S") + homes_label(config.split, config.seeds)
    config.out = config.out or Path("outputs") / "distributional" / name
    claim(config.out, {}, resume=False, overwrite=config.overwrite, rows_name="rows.jsonl")  # or a ValueError
    started, loaded, homes = time.perf_counter(), [], {}
    summary = run(config, loaded, homes)
    seconds = time.perf_counter() - started
    everything = tuple(config.habits) == tuple(HABIT_IDS) and len(config.habits) > 1
    title = "habit " + ("all (mean over habits 1-3)" if everything else ", ".join(map(str, config.habits)))
    title += "" if config.split == "minival" else f", {config.split} split"
    table = distributional_table(summary, title)
    record = {
        "habits": list(config.habits),
        "seed": config.seed,
        "seconds": round(seconds, 1),
        "workers": config.workers,
        **FlowMapsOptions.fields_of(config),
        "split": config.split,
        "homes": len(homes[config.habits[0]]),
        "home_seeds": {str(habit): seeds for habit, seeds in homes.items()},
        "methods": summary,
        "config": config.to_json(),
        "provenance": provenance(recorded or argparse.Namespace(**config.to_json()), list(dict.fromkeys(loaded))),
    }
    (config.out / "summary.json").write_text(json.dumps(record, indent=1) + "\n")
    (config.out / "table.md").write_text(table)
    return DistributionalResult(summary, table, config.out, loaded, seconds)


def main(argv=None) -> int:
    parser = CommandParser(description=__doc__.split("\n")[0])
    parser.add_argument("--habit", default="1", help="1, 2, 3 or all (default 1; all averages the three)")
    parser.add_argument(
        "--methods",
        default=",".join(DEFAULT_METHODS),
        help=f"comma-separated, from {describe_methods('distributional')}, or your own as package.module:factory "
        f"(default: the table's methods that need no server, {','.join(DEFAULT_METHODS)})",
    )
    add_data_option(parser)
    add_checkpoint_options(parser)
    add_llm_options(parser)
    parser.add_argument("--out", type=Path, help="output folder (default outputs/distributional/<date-time>)")
    parser.add_argument("--overwrite", action="store_true", help="replace the run in --out (its rows and records)")
    parser.add_argument(
        "--seed",
        type=bounded_int("--seed", 0),
        default=0,
        help="seed of the methods' sampling (default 0, the shipped results)",
    )
    add_homes_options(parser)
    parser.add_argument(
        "--plot",
        type=bounded_int("--plot", 0),
        default=0,
        metavar="N",
        help="top-down figures of the first N queries (of the first home) per method",
    )
    add_workers_option(parser)
    args = parser.parse_or_exit_code(argv)
    if isinstance(args, int):
        return args
    habits = list(HABIT_IDS) if args.habit == "all" else None
    if habits is None:
        if args.habit not in {str(h) for h in HABIT_IDS}:
            print(f"error: unknown habit {args.habit!r}; use 1, 2, 3 or all", file=sys.stderr)
            return 2
        habits = [int(args.habit)]
    methods = [m for m in args.methods.split(",") if m]
    error = output_is_input(args) or (
        not methods and f"--methods names no method; choose from {', '.join(method_names())}"
    )
    if error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    try:
        for name in methods:
            found = entry(name)
            if found.kinds and not found.answers("distributional"):  # a plug-in's kinds are known once built
                raise PluginError(f"{name!r} cannot run the distributional protocol: it answers no samples")
    except PluginError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    args.checkpoints = args.checkpoints or list(CHECKPOINT_ROOTS)  # the options record the roots used
    config = DistributionalConfig(
        habits=tuple(habits),
        methods=tuple(methods),
        seed=args.seed,
        split=args.split,
        seeds=args.seeds,
        homes=args.homes,
        plots=max(0, args.plot),
        **FlowMapsOptions.fields_of(args),
        llm=llm_settings(args),
        data=args.data,
        checkpoints=tuple(args.checkpoints),
        out=args.out,
        workers=max(1, args.workers),
        backend=args.backend,
        ray_address=args.ray_address,
        overwrite=args.overwrite,
    )
    try:
        result = distributional(config, recorded=args)
    except (FileNotFoundError, ValueError, LLMError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # read-only, not a folder, disk full
        print(output_error(config.out, exc), file=sys.stderr)
        return 2
    print(result.table)
    print(f"rows, summary and table in {result.out} ({result.seconds:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
