"""Where FlowMaps' samples land, against FreqPrior's: split by whether the object stayed put.

    python benchmarks/flowmaps_diagnosis.py --habit 1 [--homes 6] [--pairs 10] [--flowmaps-config cpu]

For the first `--homes` minival homes, every object and the first `--pairs` protocol pairs
(`eval.distributional.query_pairs`), 50 samples per query. Reports minFDE@50 (mean, median; for
objects that stayed at their tau box and for those that moved), the floor-plane part of minFDE, the
share of samples within 0.3 m of the truth and on the true receptacle's top (its footprint grown by
5 cm), and the median distance of a sample from the nearest receptacle top (where a placed object's
centre would be). By horizon tau_f - tau: the share of samples on the receptacle the object lay on at
tau, against how often the object really is on it at tau_f (a model that reads the horizon follows
it). Writes benchmarks/results/flowmaps_diagnosis_habit<h>[_<config>].json.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import sim  # noqa: F401  (MUJOCO_GL before anything imports mujoco)
from sim.dataset import ensure_split, home_path, load_home

import numpy as np
import torch
from harness import RESULTS, add_habit_option, add_out_option, write_result
from harness import parser as benchmark_parser

from eval.core.protocol import query_at, query_pairs
from eval.methods.flowmaps_method import FlowMaps, find_checkpoint
from eval.methods.priors import FreqPrior

K = 50
HORIZON_BINS = ((1, 2), (2, 100), (100, 300), (300, 672))  # hours, [low, high)


def on_top(samples: np.ndarray, surface: np.ndarray) -> np.ndarray:
    """Whether each sample [N, 3] lies over a receptacle top's footprint grown by 5 cm."""
    x0, y0, x1, y1, _ = surface
    return (
        (samples[:, 0] > x0 - 0.05)
        & (samples[:, 0] < x1 + 0.05)
        & (samples[:, 1] > y0 - 0.05)
        & (samples[:, 1] < y1 + 0.05)
    )


def off_surface(points: np.ndarray, surfaces: np.ndarray, height: float) -> np.ndarray:
    """Distance of each point [N, 3] from the nearest receptacle top's resting centre plane."""
    dx = np.maximum(0, np.maximum(surfaces[None, :, 0] - points[:, None, 0], points[:, None, 0] - surfaces[None, :, 2]))
    dy = np.maximum(0, np.maximum(surfaces[None, :, 1] - points[:, None, 1], points[:, None, 1] - surfaces[None, :, 3]))
    dz = np.abs(points[:, None, 2] - (surfaces[None, :, 4] + height / 2))
    return np.sqrt(dx**2 + dy**2 + dz**2).min(axis=1)


def main() -> None:
    parser = benchmark_parser(__doc__, data=True)
    add_habit_option(parser, default=1)
    parser.add_argument("--homes", type=int, default=6)
    parser.add_argument("--pairs", type=int, default=10)
    parser.add_argument("--checkpoints", type=Path, default=Path("checkpoints"))
    parser.add_argument("--flowmaps-config", default="cpu")
    add_out_option(
        parser,
        None,
        "the result file (default benchmarks/results/flowmaps_diagnosis_habit<h>.json, "
        "_<config> appended for a --flowmaps-config other than cpu)",
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    started = time.perf_counter()
    methods = {
        "flowmaps": FlowMaps(find_checkpoint([args.checkpoints], args.habit, args.flowmaps_config)),
        "freqprior": FreqPrior(args.data, args.habit),
    }
    rows = {name: [] for name in methods}
    rng = np.random.default_rng(0)
    for seed in ensure_split(args.data, args.habit, homes=args.homes):
        record = load_home(home_path(args.data, args.habit, "val", seed))
        surfaces = np.array([r.surface for r in record.home.receptacles])
        pairs = query_pairs(record.assignment.shape[0])[: args.pairs]
        queries = [
            query_at(record.home, args.habit, record.assignment, record.boxes, target, tau, tau_f)
            for target in range(len(record.home.objects))
            for tau, tau_f in pairs
        ]
        for name, method in methods.items():
            for query, samples in zip(queries, method.sample_many(queries, K, rng)):
                truth = record.boxes[query.tau_f, query.target, :3]
                stayed = bool(np.allclose(truth, record.boxes[query.tau, query.target, :3]))
                distance = np.linalg.norm(samples - truth, axis=1)
                before, after = record.assignment[query.tau, query.target], record.assignment[query.tau_f, query.target]
                rows[name].append(
                    (
                        stayed,
                        distance.min(),
                        (distance < 0.3).mean(),
                        float(np.median(off_surface(samples, surfaces, query.target_size[2]))),
                        np.linalg.norm(samples[:, :2] - truth[:2], axis=1).min(),
                        on_top(samples, surfaces[after]).mean(),
                        query.tau_f - query.tau,
                        float(before == after),
                        on_top(samples, surfaces[before]).mean(),
                    )
                )
    result = {
        "command": f"python benchmarks/flowmaps_diagnosis.py --habit {args.habit} --homes {args.homes} "
        f"--pairs {args.pairs}",
        "date": time.strftime("%Y-%m-%d"),
        "samples": K,
    }
    for name, values in rows.items():
        v = np.array(values, dtype=float)
        stayed = v[:, 0] > 0
        result[name] = {
            "queries": len(v),
            "stayed_share": round(float(stayed.mean()), 3),
            "minFDE_mean": round(float(v[:, 1].mean()), 3),
            "minFDE_median": round(float(np.median(v[:, 1])), 3),
            "minFDE_stayed": round(float(v[stayed, 1].mean()), 3),
            "minFDE_moved": round(float(v[~stayed, 1].mean()), 3),
            "share_within_0.3m_stayed": round(float(v[stayed, 2].mean()), 3),
            "share_within_0.3m_moved": round(float(v[~stayed, 2].mean()), 3),
            "median_off_surface_m": round(float(np.median(v[:, 3])), 3),
            "minFDE_floor_plane": round(float(v[:, 4].mean()), 3),
            "share_on_true_receptacle": round(float(v[:, 5].mean()), 3),
            "by_horizon": [
                {
                    "hours": [low, high],
                    "queries": int(m.sum()),
                    "truth_on_tau_receptacle": round(float(v[m, 7].mean()), 3),
                    "samples_on_tau_receptacle": round(float(v[m, 8].mean()), 3),
                    "minFDE": round(float(v[m, 1].mean()), 3),
                }
                for low, high in HORIZON_BINS
                for m in [(v[:, 6] >= low) & (v[:, 6] < high)]
                if m.any()
            ],
        }
    result["seconds"] = round(time.perf_counter() - started, 1)
    suffix = "" if args.flowmaps_config == "cpu" else f"_{args.flowmaps_config}"
    write_result(args.out or RESULTS / f"flowmaps_diagnosis_habit{args.habit}{suffix}.json", result)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
