"""Receptacle accuracy at tau_f of a receptacle-ranking method, beside FreqPrior, LastSeen and the oracle.

    python -m eval.receptacle_accuracy --habit 1 --method homer      # or: flowmaps-accuracy --habit 1 --method sgm
        [--data data] [--checkpoints DIR ...] [--split minival|test] [--seeds FILE] [--homes N] [--out FILE]
        [--workers 2] [--backend local|ray]

Queries: the distributional protocol's, every object of each of the 25 minival homes (or the 100 test homes
of --split test) at the (tau, tau_f) pairs of `eval.core.protocol.query_pairs(T)` (8970 queries a habit on
minival); the method sees what a Query shows (the
scene at tau and the history up to tau), the answer is the receptacle that holds the object at tau_f.

Methods: those the registry tags `receptacle` (`RECEPTACLE_METHODS`: homer, sgm, freqprior, oracle_posterior,
last_seen), or your own as package.module:factory. The table and the JSON list the chosen method, then the
untrained ones (`REFERENCES`: freqprior, oracle_posterior, last_seen) measured on the same queries.

Beside the ranks, each method's belief (`Method.belief`, floored as the belief search floors it) is scored
on the true receptacle at tau_f: mean log-loss (nats) and Brier score over the queries whose object rests
on a receptacle then, as `eval/distributional.py` scores FlowMaps' (the same queries, the same floor).

Ranking and ties (one rule for every method, the order of ObjNav's receptacle goals,
`eval.methods.base.receptacle_goals`): a `ReceptacleMethod` (homer, sgm, freqprior) ranks its receptacles
by probability, highest first, equal probabilities by the lower receptacle index, and never ranks a
receptacle it gives probability 0; any other method is taken in the order of its goals' receptacles
(last_seen: where the object was at tau, then earlier places by recency, then FreqPrior;
oracle_posterior: its posterior by the same rule). Top-K: the true receptacle is among the first K.

Writes --out (default benchmarks/results/receptacle_accuracy_habit<h>_<method>[_test].json): habit,
method, split, homes, home_seeds, queries, checkpoint (the trained method's directory, else null),
checkpoint_step, training (the checkpoint's training record), config, protocol, methods {name: {top1, top5,
LogLoss, Brier, intervals, seconds}} (intervals: the 95 % bootstrap intervals over homes of the four,
eval.core.bootstrap) and by_horizon {"<=24h" | "1-7d" | ">7d": {queries, name: {top1, top5}}}. Homes
missing from --data are generated (as eval/objnav.py does); FreqPrior falls back to the table shipped
beside the checkpoints.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from sim.dataset import HABIT_IDS, ensure_split, home_path, load_home
from sim.parallel import parallel_map

import numpy as np
from tqdm import tqdm

from eval.cli import CommandParser, add_checkpoint_options, add_data_option, add_homes_options, add_workers_option
from eval.core import bootstrap, metrics, run_config
from eval.core.protocol import Belief, Query, query_at, query_pairs
from eval.core.provenance import checkpoint_record, code_version, machine, options, shipped_inputs
from eval.core.run_folder import homes_label
from eval.core.tables import markdown_table, with_interval
from eval.env.belief_search import floored
from eval.methods import CHECKPOINT_ROOTS, build_method
from eval.methods.base import Method, ReceptacleMethod, find_method_checkpoint, receptacle_goals
from eval.methods.registry import PluginError, describe_methods, entry, method_names

RECEPTACLE_METHODS = method_names(tag="receptacle", plugins=False)
# The trained ones have a checkpoint <root>/habit<h>/<method>; the others are the references every run measures.
TRAINED = tuple(name for name in RECEPTACLE_METHODS if name in method_names(tag="trained"))
REFERENCES = tuple(name for name in RECEPTACLE_METHODS if name not in TRAINED)
TOP_K = (1, 5)
HORIZON_BUCKETS = (("<=24h", 1, 24), ("1-7d", 25, 168), (">7d", 169, 672))
PROTOCOL = (
    "eval.core.protocol.query_pairs(T) queries: the split's homes x every object x (tau, tau_f); top-K when the "
    "receptacle at tau_f is among the K first of the method's ranking (by probability, ties by receptacle "
    "index, probability 0 never ranked; methods without probabilities in their goal order)"
)


def receptacle_method(method: str) -> None:
    """Check that `method` ranks receptacles: a shipped method tagged so, or a plug-in (checked when built);
    else a PluginError (a ValueError) in one line."""
    if entry(method).source == "eval" and method not in RECEPTACLE_METHODS:
        raise PluginError(
            f"{method} does not rank receptacles; choose from {', '.join(RECEPTACLE_METHODS)} "
            "or your own as package.module:factory"
        )


def receptacle_answers(method: Method, queries: list[Query]) -> list[tuple[np.ndarray, np.ndarray]] | None:
    """A ReceptacleMethod's (receptacles, probabilities) of each query, computed once for both its ranking
    and its belief (`probabilities_many`, SGM's, answers the queries in one batch); None for other methods."""
    if not isinstance(method, ReceptacleMethod):
        return None
    many = getattr(method, "probabilities_many", None)
    return many(queries) if many is not None else [method.receptacle_probabilities(q) for q in queries]


def ranked_receptacles(
    method: Method, queries: list[Query], rng: np.random.Generator, answers: list | None = None
) -> list[list[int]]:
    """Each query's receptacles, best first, as far as top-K needs (the tie rule of the module docstring);
    a ReceptacleMethod ranks its `answers` (`receptacle_answers`, computed here when not given)."""
    depth = max(TOP_K)
    answers = receptacle_answers(method, queries) if answers is None else answers
    if answers is not None:
        return [
            [g.receptacle for g in receptacle_goals(q.home, r, p, q.target_size, limit=depth)]
            for q, (r, p) in zip(queries, answers)
        ]
    rankings = []
    for q in queries:
        receptacles = [g.receptacle for g in method.goals(q, np.zeros(2), rng).goals]
        if any(r is None for r in receptacles):
            raise ValueError(f"{method.name} does not rank receptacles (its goals are not receptacles)")
        rankings.append(receptacles[:depth])
    return rankings


def rank_of(ranking: list[int], truth: int) -> float:
    """0-based position of the true receptacle in a ranking; inf when it is not ranked."""
    return float(ranking.index(truth)) if truth in ranking else math.inf


def _checkpoint_record(method: str, habit: int, checkpoints) -> dict:
    if method not in TRAINED:
        return {"checkpoint": None, "checkpoint_step": None, "training": None, "config": None}
    path = find_method_checkpoint(checkpoints, habit, method)
    metadata = json.loads((path / "checkpoint.json").read_text())
    training = {k: v for k, v in metadata.get("info", {}).items() if k != "rng_state"}
    return {
        "checkpoint": str(path),
        "checkpoint_step": metadata.get("step"),
        "training": training,
        "config": metadata.get("config"),
    }


def _setup_worker(names: tuple[str, ...], habit: int, split: str, data: Path, checkpoints) -> dict:
    return dict(
        methods={name: build_method(name, habit, data, checkpoints, protocol="receptacle") for name in names},
        habit=habit,
        split=split,
        data=data,
    )


def belief_pairs(
    method: Method, queries: list[Query], truths: list[int], rng: np.random.Generator, answers: list | None = None
) -> list[tuple[dict[int, float], int]]:
    """(the method's belief with the belief search's floor, the true receptacle) of each query whose object
    rests on a receptacle at tau_f: what the log-loss and Brier score are taken over. A ReceptacleMethod's
    belief is its `answers` when given (`ReceptacleMethod.belief` of the same probabilities)."""
    beliefs = (
        [Belief.of_probabilities(*a) for a in answers]
        if answers is not None
        else [method.belief(q, rng) if t >= 0 else None for q, t in zip(queries, truths)]
    )
    return [(floored(q.home, b, q.target_size), t) for q, t, b in zip(queries, truths, beliefs) if t >= 0]


def _home_ranks(w: dict, seed: int) -> tuple[dict, dict, list[int], dict]:
    """One home: the true receptacle's rank under each method, the seconds each spent, the horizons, and
    each method's (belief, truth) pairs."""
    habit, data = w["habit"], w["data"]
    home_record = load_home(home_path(data, habit, w["split"], seed))
    home, assignment = home_record.home, home_record.assignment  # `.home` parses the JSON: once, shared
    queries = [
        query_at(home, habit, assignment, home_record.boxes, target, tau, tau_f)
        for target in range(len(home.objects))
        for tau, tau_f in query_pairs(len(assignment))
    ]
    truths = [int(assignment[q.tau_f, q.target]) for q in queries]
    rng = np.random.default_rng([0, seed])  # the methods ranked here draw nothing; a home's own stream anyway
    ranks, seconds, beliefs = {}, {}, {}
    for name, method in w["methods"].items():
        started = time.perf_counter()
        answers = receptacle_answers(method, queries)
        rankings = ranked_receptacles(method, queries, rng, answers)
        seconds[name] = time.perf_counter() - started
        ranks[name] = [rank_of(ranking, truth) for ranking, truth in zip(rankings, truths)]
        beliefs[name] = belief_pairs(method, queries, truths, rng, answers)
    return ranks, seconds, [q.tau_f - q.tau for q in queries], beliefs


def accuracy(
    method: str,
    habit: int,
    data: Path,
    checkpoints,
    homes: int | None = None,
    progress: bool = True,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    split: str = "minival",
    seeds=None,
) -> dict:
    """Top-K receptacle accuracy of `method` and of the references on the queries of the split's homes (or
    of `seeds`, homes of the split; the first `homes` of them) (the result file's layout: see the module
    docstring), home by home over `workers` (sim.parallel). Errors: FileNotFoundError / ValueError naming
    what is missing."""
    receptacle_method(method)
    checkpoints = [checkpoints] if isinstance(checkpoints, (str, Path)) else list(checkpoints)
    names = (method,) + tuple(name for name in REFERENCES if name != method)
    # here first: a bad checkpoint is one line
    methods = _setup_worker(names, habit, split, data, checkpoints)["methods"]
    record = _checkpoint_record(method, habit, checkpoints)  # after loading, which names a bad checkpoint
    record["loaded"] = [
        checkpoint_record(path)
        for path in dict.fromkeys(path for built in methods.values() for path in built.checkpoints)
    ]
    seeds = ensure_split(data, habit, split, workers, seeds, homes)
    ranks: dict[str, list[float]] = {name: [] for name in names}
    seconds = dict.fromkeys(names, 0.0)
    horizons: list[int] = []
    beliefs: dict[str, list] = {name: [] for name in names}
    query_homes: list[int] = []  # each query's home, and each belief pair's: what the bootstrap resamples
    belief_homes: dict[str, list[int]] = {name: [] for name in names}
    inputs = (
        (data, checkpoints)
        if backend != "ray"
        else shipped_inputs(
            data, habit, split, seeds, checkpoints, [path for built in methods.values() for path in built.checkpoints]
        )
    )
    per_home = parallel_map(
        _home_ranks, seeds, workers, _setup_worker, (names, habit, split, *inputs), backend=backend, address=address
    )
    for seed, (home_ranks, home_seconds, home_horizons, home_beliefs) in zip(
        seeds,
        tqdm(per_home, total=len(seeds), desc=f"{method} habit {habit} {split}", unit="home", disable=not progress),
    ):
        for name in names:
            ranks[name] += home_ranks[name]
            seconds[name] += home_seconds[name]
            beliefs[name] += home_beliefs[name]
            belief_homes[name] += [seed] * len(home_beliefs[name])
        horizons += home_horizons
        query_homes += [seed] * len(home_horizons)
    horizon = np.array(horizons)

    def scores(mask: np.ndarray) -> dict:
        return {name: {f"top{k}": float(np.mean(np.array(ranks[name])[mask] < k)) for k in TOP_K} for name in names}

    def intervals(name: str) -> dict:
        """The bootstrap intervals over homes of the method's top-K accuracies and belief scores."""
        record = bootstrap.interval_record({f"top{k}": np.array(ranks[name]) < k for k in TOP_K}, query_homes)
        if beliefs[name] and record["bounds"] is not None:
            pairs = beliefs[name]
            scored = {
                "LogLoss": [metrics.receptacle_log_loss(m, t) for m, t in pairs],
                "Brier": [metrics.receptacle_brier(m, t) for m, t in pairs],
            }
            record["bounds"] |= bootstrap.interval_record(scored, belief_homes[name])["bounds"]
        return record

    overall = scores(np.ones(len(horizon), dtype=bool))
    return {
        "habit": habit,
        "method": method,
        "split": split,
        "homes": len(seeds),
        "home_seeds": seeds,
        "queries": len(horizon),
        **record,
        "protocol": PROTOCOL,
        "methods": {
            name: overall[name]
            | metrics.belief_scores(beliefs[name])
            | {"intervals": intervals(name), "seconds": round(seconds[name], 1)}
            for name in names
        },
        "by_horizon": {
            label: {
                "queries": int(((horizon >= lo) & (horizon <= hi)).sum()),
                **scores((horizon >= lo) & (horizon <= hi)),
            }
            for label, lo, hi in HORIZON_BUCKETS
        },
    }


@dataclass
class AccuracyConfig:
    """One receptacle-accuracy run, as `python -m eval.receptacle_accuracy` runs it: written into the result
    (`to_json`) and loadable from it (`from_json`)."""

    habit: int
    method: str  # a registered name, an installed plug-in's name or package.module:factory
    data: Path = Path("data")
    checkpoints: tuple[Path, ...] = CHECKPOINT_ROOTS
    homes: int | None = None  # the first N homes; None: all
    workers: int = 1
    backend: str = "local"
    ray_address: str | None = None
    split: str = "minival"  # or "test" (sim.dataset.EVALUATION_SPLITS)
    seeds: tuple[int, ...] | None = None  # homes of the split to run on instead of its own list

    def to_json(self) -> dict:
        return run_config.to_json(self)

    @classmethod
    def from_json(cls, values: dict) -> AccuracyConfig:
        return run_config.from_json(cls, values)


def evaluate(config: AccuracyConfig, progress: bool = True) -> dict:
    """`accuracy` of the run `config` describes (the CLI's code path), with the configuration in the result."""
    result = accuracy(
        config.method,
        config.habit,
        config.data,
        list(config.checkpoints),
        config.homes,
        progress,
        config.workers,
        config.backend,
        config.ray_address,
        config.split,
        config.seeds,
    )
    return {**result, "run_config": config.to_json()}


def accuracy_table(result: dict) -> str:
    """The result as a markdown table: top-1 / top-5 in %, top-1 per horizon bucket, seconds spent ranking; the
    overall columns with their intervals over homes where the result holds them."""
    header = (
        ["method", "top-1", "top-5"]
        + [f"top-1 {label}" for label, _, _ in HORIZON_BUCKETS]
        + ["log-loss", "Brier", "seconds"]
    )

    def bounds(s: dict) -> dict:
        return (s.get("intervals") or {}).get("bounds") or {}

    rows = (
        [name, *(with_interval(s[c], bounds(s).get(c), 100, 1) for c in ("top1", "top5"))]
        + [f"{100 * result['by_horizon'][label][name]['top1']:.1f}" for label, _, _ in HORIZON_BUCKETS]
        + [with_interval(s[c], bounds(s).get(c)) if c in s else "" for c in ("LogLoss", "Brier")]
        + [f"{s['seconds']:.1f}"]
        for name, s in result["methods"].items()
    )
    return (
        f"### Receptacle accuracy at tau_f, habit {result['habit']} ({result['queries']} queries, "
        f"{result['homes']} {result.get('split', 'minival')} homes)\n\n" + markdown_table(header, rows) + "\n"
    )


def main(argv=None) -> int:
    parser = CommandParser(description=__doc__.split("\n")[0])
    parser.add_argument("--habit", type=int, required=True, help="1, 2 or 3")
    parser.add_argument(
        "--method",
        required=True,
        help=f"one of {describe_methods('receptacle')}, or your own as package.module:factory",
    )
    add_data_option(parser)
    add_checkpoint_options(parser, flowmaps=False)
    add_homes_options(parser)
    add_workers_option(parser)
    parser.add_argument(
        "--out",
        type=Path,
        help="result JSON (default benchmarks/results/receptacle_accuracy_habit<h>_<method>[_test].json)",
    )
    args = parser.parse_or_exit_code(argv)
    if isinstance(args, int):
        return args
    if args.habit not in HABIT_IDS:
        print(f"error: unknown habit {args.habit}; use 1, 2 or 3", file=sys.stderr)
        return 2
    try:
        receptacle_method(args.method)
    except PluginError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    import torch

    torch.set_num_threads(1)  # the shipped results were measured on one thread
    try:
        config = AccuracyConfig(
            args.habit,
            args.method,
            args.data,
            tuple(args.checkpoints or CHECKPOINT_ROOTS),
            args.homes,
            args.workers,
            args.backend,
            args.ray_address,
            args.split,
            args.seeds,
        )
        result = evaluate(config)
    except (FileNotFoundError, ValueError) as exc:  # CheckpointError and DataError are ValueErrors
        print(f"error: {exc}", file=sys.stderr)
        return 2
    name = args.method.rpartition(":")[2]
    name += homes_label(args.split, args.seeds)
    out = args.out or Path("benchmarks/results") / f"receptacle_accuracy_habit{args.habit}_{name}.json"
    result["code"], result["options"], result["machine"] = code_version(), options(args), machine()
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result, indent=1) + "\n")
    except OSError as exc:  # read-only, not a folder, disk full
        print(f"error: cannot write {out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    print(accuracy_table(result))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
