"""FlowMaps speed on this machine: training samples/s (VAE and flow step: forward + backward + AdamW,
OT coupling and frozen-VAE encode included) for the `cpu` and `paper` configurations on real data
batches, and inference latency (one query x 25 samples; all objects of a scene x 25 samples).

    python benchmarks/flowmaps_speed.py [--data data] [--threads 2] [--latency-only] [--configs cpu,paper]

Writes benchmarks/results/flowmaps_speed.json (`--latency-only` re-measures only the latencies and
keeps the file's training figures). Timings are the fastest of several steps (the machine may be
shared; the minimum is the cost).
"""

from __future__ import annotations

import json
import time

from sim.dataset import stream_samples

import numpy as np
import torch
from harness import parser as benchmark_parser
from harness import write_result

from flowmaps.configs import CONFIGS
from flowmaps.data import batches, scene_of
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


def main() -> None:
    parser = benchmark_parser(__doc__, out="flowmaps_speed.json", data=True)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--latency-only", action="store_true", help="skip the training steps; keep their figures")
    parser.add_argument("--configs", default="cpu,paper", help=f"comma-separated, of {', '.join(sorted(CONFIGS))}")
    args = parser.parse_args()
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
            seconds = fastest(lambda: predictor.sample_boxes(scene, classes, tau_f, 25, generator), 10)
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
