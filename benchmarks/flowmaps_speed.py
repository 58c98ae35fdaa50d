"""FlowMaps speed on this machine: training samples/s (VAE and flow step: forward + backward + AdamW,
OT coupling and frozen-VAE encode included) for the `cpu` and `paper` configurations on real data
batches, and inference latency (one query x 25 samples; all objects of a scene x 25 samples).

    python benchmarks/flowmaps_speed.py [--data data] [--threads 2] [--latency-only] [--configs cpu,paper]
    python benchmarks/flowmaps_speed.py --models CHECKPOINT[@SOLVER:NFE] ... [--habit 2] [--rounds 8]

Writes benchmarks/results/flowmaps_speed.json (`--latency-only` re-measures only the latencies and
keeps the file's training figures). Timings are the fastest of several steps (the machine may be
shared; the minimum is the cost).

`--models` times trained models side by side instead, each sampled by its solver (euler at NFE 20 where
none is given): one query x 25 samples on one thread, `benchmarks/speed.py`'s query (the habit's first
minival home at hour 100, its first object, 30 hours ahead), the fastest of 30 calls, the models taken
in turns for --rounds rounds (the fastest round counts). Writes benchmarks/results/flowmaps_speed_models.json
(`--out`); the samples' quality at each solver is `benchmarks/flowmaps_solvers.py`'s.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from sim.dataset import ensure_split, home_path, load_home, stream_samples

import numpy as np
import torch
from harness import RESULTS, add_habit_option, write_result
from harness import parser as benchmark_parser
from tqdm import tqdm

from flowmaps.configs import CONFIGS
from flowmaps.data import batches, scene_from_arrays, scene_of
from flowmaps.network import FlowMapsNetwork
from flowmaps.predict import FlowMapsPredictor
from flowmaps.train import flow_matching_loss, make_optimizer
from flowmaps.vae import VAE, LatentStatistics, vae_loss


def fastest(step, repeats: int) -> float:
    step()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        step()
        times.append(time.perf_counter() - start)
    return min(times)


def model_setting(text: str) -> tuple[Path, str, int]:
    """CHECKPOINT[@SOLVER:NFE] -> (checkpoint, solver, nfe)."""
    path, _, sampling = text.partition("@")
    solver, _, nfe = (sampling or "euler:20").partition(":")
    if not nfe.isdigit():
        raise argparse.ArgumentTypeError(f"{text!r}: give the sampling as @SOLVER:NFE, e.g. @midpoint:8")
    return Path(path), solver, int(nfe)


def model_latencies(args) -> dict:
    """One query x 25 samples of each --models setting, on one thread, the settings in turns."""
    torch.set_num_threads(1)
    record = load_home(home_path(args.data, args.habit, "val", ensure_split(args.data, args.habit)[0]))
    tau, target = 100, 0
    scene = scene_from_arrays(
        record.receptacle_boxes, record.receptacle_classes, record.boxes[tau], record.object_classes, tau
    )
    classes = torch.tensor([int(record.object_classes[target])])
    tau_f = torch.full((1,), tau + 30)
    objects = torch.tensor([target])
    predictors = []
    for path, solver, nfe in args.models:
        try:
            predictors.append(FlowMapsPredictor.from_checkpoint(path, solver=solver, nfe=nfe))
        except (OSError, ValueError) as error:
            raise SystemExit(f"error: {path}@{solver}:{nfe}: {error}") from None

    def query(predictor):
        predictor.sample_boxes(scene, classes, tau_f, 25, torch.Generator().manual_seed(0), query_objects=objects)

    best = [float("inf")] * len(predictors)
    for _ in tqdm(range(args.rounds), desc="rounds", unit="round"):
        for i, predictor in enumerate(predictors):
            best[i] = min(best[i], fastest(lambda p=predictor: query(p), 30))
    rows = []
    for (path, solver, nfe), seconds in zip(args.models, best):
        rows.append({"checkpoint": str(path), "solver": solver, "nfe": nfe, "ms": round(1000 * seconds, 2)})
        print(f"{str(path):60s} {solver:>8s} NFE {nfe:2d}  {1000 * seconds:6.2f} ms", flush=True)
    return {
        "command": "python benchmarks/flowmaps_speed.py --models "
        + " ".join(f"{p}@{s}:{n}" for p, s, n in args.models),
        "date": time.strftime("%Y-%m-%d"),
        "habit": args.habit,
        "query": {
            "home": "first minival validation home",
            "tau": tau,
            "tau_f": tau + 30,
            "object": target,
            "samples": 25,
            "threads": 1,
            "calls": 30,
            "rounds": args.rounds,
        },
        "models": rows,
    }


def main() -> None:
    parser = benchmark_parser(__doc__, out="flowmaps_speed.json", data=True)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--latency-only", action="store_true", help="skip the training steps; keep their figures")
    parser.add_argument("--configs", default="cpu,paper", help=f"comma-separated, of {', '.join(sorted(CONFIGS))}")
    parser.add_argument(
        "--models",
        nargs="+",
        type=model_setting,
        metavar="CHECKPOINT[@SOLVER:NFE]",
        help="time these trained models side by side (one query x 25 samples, one thread)",
    )
    add_habit_option(parser, default=2)
    parser.add_argument("--rounds", type=int, default=8, help="--models: rounds of the models in turns (default 8)")
    args = parser.parse_args()
    if args.models:
        out = args.out if args.out != RESULTS / "flowmaps_speed.json" else RESULTS / "flowmaps_speed_models.json"
        write_result(out, model_latencies(args))
        print(f"wrote {out}")
        return
    torch.set_num_threads(args.threads)
    generator = torch.Generator().manual_seed(0)
    results = {
        "command": "python benchmarks/flowmaps_speed.py",
        "date": time.strftime("%Y-%m-%d"),
        "threads": args.threads,
        "configs": {},
    }
    if args.latency_only:
        if not args.out.is_file():
            parser.error(f"--latency-only keeps the training figures of {args.out}, which does not exist")
        results = json.loads(args.out.read_text())
        results["latency_date"] = time.strftime("%Y-%m-%d")
    sample = next(stream_samples(args.data, 1, "val", np.random.default_rng(0)))
    scene = scene_of(sample)
    n_objects = len(sample.object_classes)
    names = [name for name in args.configs.split(",") if name]
    unknown = sorted(set(names) - set(CONFIGS))
    if unknown or not names:
        parser.error(
            f"unknown configuration {unknown[0] if unknown else '(none)'!r}; choose from {', '.join(sorted(CONFIGS))}"
        )
    for name in names:
        config = CONFIGS[name]()
        vae = VAE(config.vae, config.latent_dim)
        network = FlowMapsNetwork(config.network, config.latent_dim)
        statistics = LatentStatistics(torch.zeros(config.latent_dim), torch.ones(config.latent_dim))
        entry = results["configs"].get(name, {}) if args.latency_only else {}
        for label, size, model, loss_of, schedule in (
            ()
            if args.latency_only
            else (
                (
                    "vae",
                    config.vae_training.batch_size,
                    vae,
                    lambda b: vae_loss(vae, b.target_boxes, b.query_class, 0, generator).total,
                    config.vae_training,
                ),
                (
                    "flow",
                    config.flow_training.batch_size,
                    network,
                    lambda b: flow_matching_loss(network, vae.eval(), statistics, b, generator),
                    config.flow_training,
                ),
            )
        ):
            batch = next(batches(args.data, 1, "train", size, np.random.default_rng(1), schedule.queries_per_scene))
            optimizer = make_optimizer(model, schedule)
            model.train()

            def step():
                loss = loss_of(batch)
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()

            seconds = fastest(step, 3 if name == "paper" else 6)
            entry[f"{label}_train"] = {
                "batch": size,
                "queries_per_scene": schedule.queries_per_scene,
                "s_per_step": round(seconds, 3),
                "samples_per_s": round(size / seconds),
            }
        predictor = FlowMapsPredictor(network.eval(), vae.eval(), statistics)
        for queries in (1, n_objects):
            classes = torch.tensor(sample.object_classes[:queries].astype(np.int64))
            tau_f = torch.full((queries,), sample.tau_f)
            # the queried objects themselves, for a network conditioned on them (ignored otherwise)
            objects = torch.arange(queries)
            seconds = fastest(lambda: predictor.sample_boxes(scene, classes, tau_f, 25, generator, objects), 10)
            entry[f"latency_{'one_query' if queries == 1 else 'all_objects'}"] = {
                "queries": queries,
                "samples": 25,
                "ms": round(1000 * seconds, 1),
            }
        entry["parameters_M"] = round(sum(p.numel() for p in network.parameters()) / 1e6, 2)
        results["configs"][name] = entry
        print(name, json.dumps(entry), flush=True)
    write_result(args.out, results)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
