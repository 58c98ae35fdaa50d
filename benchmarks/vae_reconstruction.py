"""VAE reconstruction of held-out boxes (the validation split): mean centre and size errors (m) and
class accuracy, from the posterior mean (mu) and from a reparameterised sample (what the flow targets).

    python benchmarks/vae_reconstruction.py --habit 1 [--run CHECKPOINT] [--data data]

Writes benchmarks/results/vae_habit<h>.json.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import torch
from harness import RESULTS, add_data_option, add_habit_option, add_out_option, write_result
from harness import parser as benchmark_parser

from flowmaps.checkpoints import load_checkpoint, read_checkpoint_config
from flowmaps.data import fixed_batches
from flowmaps.tokens import denormalise_boxes
from flowmaps.vae import VAE


def main() -> None:
    parser = benchmark_parser(__doc__)
    add_habit_option(parser, default=1)
    parser.add_argument(
        "--run", type=Path, help="a checkpoint holding a VAE (default: the shipped checkpoints/habit<h>/cpu)"
    )
    add_data_option(parser)
    parser.add_argument("--batches", type=int, default=20)
    add_out_option(parser, None, "the result file (default benchmarks/results/vae_habit<h>.json)")
    args = parser.parse_args()
    run = args.run or Path("checkpoints") / f"habit{args.habit}" / "cpu"
    config = read_checkpoint_config(run)
    vae = VAE(config.vae, config.latent_dim)
    load_checkpoint(run, {"vae": vae})
    vae.eval()
    generator = torch.Generator().manual_seed(0)
    centre, size, correct, n = [], [], 0, 0
    centre_z, correct_z = [], 0
    with torch.no_grad():
        for batch in fixed_batches(args.data, args.habit, "val", 256, args.batches, seed=7):
            truth = denormalise_boxes(batch.target_boxes.double())
            mu, logvar = vae.encode(batch.target_boxes, batch.query_class)
            for latent, centres, hits in (
                (mu, centre, "mu"),
                (vae.sample_latent(mu, logvar, generator), centre_z, "z"),
            ):
                boxes, logits = vae.decode(latent)
                boxes = denormalise_boxes(boxes.double())
                centres.extend((boxes[:, :3] - truth[:, :3]).norm(dim=1).tolist())
                right = int((logits.argmax(-1) == batch.query_class).sum())
                if hits == "mu":
                    size.extend((boxes[:, 3:] - truth[:, 3:]).abs().mean(dim=1).tolist())
                    correct += right
                else:
                    correct_z += right
            n += len(truth)
    result = {
        "command": f"python benchmarks/vae_reconstruction.py --habit {args.habit}",
        "date": time.strftime("%Y-%m-%d"),
        "checkpoint": str(run),
        "config": config.name,
        "held_out_boxes": n,
        "from_mu": {
            "centre_error_m_mean": round(float(np.mean(centre)), 4),
            "centre_error_m_median": round(float(np.median(centre)), 4),
            "size_error_m_mean": round(float(np.mean(size)), 4),
            "class_accuracy": round(correct / n, 4),
        },
        "from_sample": {
            "centre_error_m_mean": round(float(np.mean(centre_z)), 4),
            "class_accuracy": round(correct_z / n, 4),
        },
    }
    write_result(args.out or RESULTS / f"vae_habit{args.habit}.json", result)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
