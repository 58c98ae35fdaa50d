"""SGM command line: train a habit's model, or measure receptacle accuracy on the minival homes.

    python -m eval.methods.sgm train --habit 1 [--data data] [--out checkpoints] [--steps N] [--seed 0]
    python -m eval.methods.sgm accuracy --habit 1 [--data data] [--checkpoint DIR] [--results benchmarks/results]

`accuracy` asks every object of the 25 minival homes at the distributional protocol's (tau, tau_f)
pairs (`eval.distributional.query_pairs`) where it is at tau_f, and counts a hit at K when the true
receptacle is among a method's K most probable (ties broken by receptacle index, as
`receptacle_goals` does). Methods: sgm, freqprior, oracle_posterior, and last_seen (LastSeen's
ranking: where the object was at tau, then earlier places by recency, then FreqPrior).
Writes <results>/receptacle_accuracy_habit<h>_sgm.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

TOP_K = (1, 5)


def _ranked(receptacles, p) -> list[int]:
    order = sorted(range(len(receptacles)), key=lambda k: (-p[k], receptacles[k]))
    return [int(receptacles[k]) for k in order]


def accuracy(data: Path, habit: int, checkpoint: Path, homes: int | None = None, progress: bool = True) -> dict:
    from eval.protocol import query_pairs
    from eval.protocol import query_at
    from eval.methods.baselines import LastSeen
    from eval.methods.priors import FreqPrior
    from eval.methods.sgm import SGM, load_network
    from sim.dataset import home_path, load_home, load_minival
    from sim.habits import posterior

    network, metadata = load_network(checkpoint)
    sgm = SGM(network)
    prior = FreqPrior(data, habit)
    last_seen = LastSeen(prior)
    names = ("sgm", "freqprior", "oracle_posterior", "last_seen")
    hits = {name: {k: 0 for k in TOP_K} for name in names}
    seconds = {name: 0.0 for name in names}
    n = 0
    seeds = load_minival(data, habit)[:homes]
    for seed in tqdm(seeds, desc=f"accuracy habit {habit}", unit="home", disable=not progress):
        record = load_home(home_path(data, habit, "val", seed))
        home = record.home
        pairs = query_pairs(record.assignment.shape[0])
        queries = [query_at(home, habit, record.assignment, record.boxes, target, tau, tau_f)
                   for target in range(len(home.objects)) for tau, tau_f in pairs]
        started = time.perf_counter()
        rankings = {"sgm": [_ranked(*rp) for rp in sgm.probabilities_many(queries)]}
        seconds["sgm"] += time.perf_counter() - started
        for name in names[1:]:
            started = time.perf_counter()
            ranks = []
            for q in queries:
                if name == "freqprior":
                    ranks.append(_ranked(*prior.receptacle_probabilities(q)))
                elif name == "oracle_posterior":
                    ranks.append(_ranked(*posterior(home, habit, q.target_class, q.assignment, q.tau, q.tau_f)))
                else:
                    goals = last_seen.goals(q, np.zeros(2), np.random.default_rng(0)).goals
                    ranks.append([g.receptacle for g in goals])
            rankings[name] = ranks
            seconds[name] += time.perf_counter() - started
        for k_query, q in enumerate(queries):
            truth = int(record.assignment[q.tau_f, q.target])
            for name in names:
                for k in TOP_K:
                    hits[name][k] += truth in rankings[name][k_query][:k]
        n += len(queries)
    return {"habit": habit, "homes": len(seeds), "queries": n, "checkpoint": str(checkpoint),
            "protocol": "every object of each minival home at eval.distributional.query_pairs(T); hit@K when the "
                        "receptacle at tau_f is among the K most probable (ties by receptacle index)",
            "training": metadata.get("info", {}), "config": metadata.get("config", {}),
            "methods": {name: {f"top{k}": hits[name][k] / max(n, 1) for k in TOP_K} | {"seconds": round(seconds[name], 1)}
                        for name in names}}


def _table(result: dict) -> str:
    lines = [f"### receptacle accuracy at tau_f, habit {result['habit']} ({result['queries']} queries, "
             f"{result['homes']} minival homes)", "", "| method | top-1 | top-5 |", "|---|---|---|"]
    for name, values in result["methods"].items():
        lines.append(f"| {name} | {values['top1']:.3f} | {values['top5']:.3f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    from eval.methods.sgm.model import SGMConfig
    from eval.methods.sgm.train import checkpoint_dir, train
    from flowmaps.checkpoints import CheckpointError

    parser = argparse.ArgumentParser(prog="python -m eval.methods.sgm", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p_train = sub.add_parser("train", help="train the cross-home SGM model of one habit")
    p_acc = sub.add_parser("accuracy", help="top-1 / top-5 receptacle accuracy on the minival homes")
    for p in (p_train, p_acc):
        p.add_argument("--habit", type=int, required=True, choices=(1, 2, 3))
        p.add_argument("--data", type=Path, default=Path("data"))
    p_train.add_argument("--out", type=Path, default=Path("checkpoints"),
                         help="checkpoint root (default checkpoints/); writes <out>/habit<h>/sgm/")
    p_train.add_argument("--steps", type=int, default=SGMConfig.steps, help=f"batches (default {SGMConfig.steps})")
    p_train.add_argument("--seed", type=int, default=0)
    p_acc.add_argument("--checkpoint", type=Path, help="SGM checkpoint (default checkpoints/habit<h>/sgm)")
    p_acc.add_argument("--results", type=Path, default=Path("benchmarks/results"))
    p_acc.add_argument("--homes", type=int, help="only the first N minival homes (a quick look)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    try:
        if args.command == "train":
            if args.steps < 1:
                print("error: --steps must be positive", file=sys.stderr)
                return 2
            config = dataclasses.replace(SGMConfig(), habit=args.habit, steps=args.steps, seed=args.seed)
            out = checkpoint_dir(args.out, args.habit)
            _, stats = train(args.data, args.habit, config, out)
            print(f"habit {args.habit}: {stats['steps']} steps in {stats['seconds']:.0f} s, final loss "
                  f"{stats['final_loss']:.4f}; checkpoint in {out}")
            return 0
        checkpoint = args.checkpoint or checkpoint_dir(Path("checkpoints"), args.habit)
        result = accuracy(args.data, args.habit, checkpoint, args.homes)
        args.results.mkdir(parents=True, exist_ok=True)
        path = args.results / f"receptacle_accuracy_habit{args.habit}_sgm.json"
        path.write_text(json.dumps(result, indent=1) + "\n")
        print(_table(result))
        print(f"written to {path}")
        return 0
    except (CheckpointError, FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
