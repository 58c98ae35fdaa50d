"""Train the FlowMaps VAE on one habit's data set.

    python -m flowmaps.train_vae --habit 1 --config cpu [--data data] [--out runs]

Writes <out>/habit<h>/<config>/vae/ (checkpoint with latent statistics, metrics.jsonl); resumes.
"""

from __future__ import annotations

import sys

from flowmaps.data import VALIDATION_BATCHES, batches, fixed_batches, parser, run_dir, setup
from flowmaps.train import train_vae
from flowmaps.vae import VAE


def main(argv=None) -> int:
    args = parser("python -m flowmaps.train_vae", __doc__.split("\n")[0]).parse_args(argv)
    config, generator = setup(args)
    size = config.vae_training.batch_size
    try:
        validation = fixed_batches(args.data, args.habit, "val", size, VALIDATION_BATCHES, seed=1)
        train = batches(args.data, args.habit, "train", size, args.ranks.rng(args.seed), shard=args.ranks.shard)
    except FileNotFoundError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = run_dir(args.out, args.habit, config) / "vae"
    vae = VAE(config.vae, config.latent_dim).to(args.device)
    statistics_source = fixed_batches(args.data, args.habit, "train", size, 16, seed=2)
    train_vae(
        vae,
        config,
        train,
        out,
        generator,
        validation_batches=lambda: validation,
        statistics_batches=lambda: statistics_source,
        resume=not args.no_resume,
        ranks=args.ranks,
    )
    if args.ranks.main:
        print(f"VAE checkpoint: {out / 'last'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
