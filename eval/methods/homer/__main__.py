"""HOMER command line: train a habit's model (receptacle accuracy: `python -m eval.receptacle_accuracy --method homer`).

    python -m eval.methods.homer train --habit 1 [--data data] [--out runs] [--steps 6000] [--batch 64]
                                       [--seed 0] [--save-every 500] [--homes N] [--fresh] [--no-room-features]

Writes <out>/habit<h>/homer/ and resumes from it when the configuration matches.
"""

from __future__ import annotations

import argparse
import sys
import time

from eval.cli import add_train_options
from eval.methods.homer.config import DEFAULT_BATCH, DEFAULT_STEPS


def main(argv=None) -> int:
    from flowmaps.checkpoints import CheckpointError

    parser = argparse.ArgumentParser(prog="python -m eval.methods.homer", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    tr = sub.add_parser("train", help="train a cross-home HOMER model on a habit's train split")
    add_train_options(tr, "homer", DEFAULT_STEPS, DEFAULT_BATCH, "scenes")
    tr.add_argument("--save-every", type=int, default=500, help="write the checkpoint every N steps (default 500)")
    tr.add_argument("--homes", type=int, default=None, help="use only the first N train homes")
    tr.add_argument("--fresh", action="store_true", help="ignore an existing checkpoint and start over")
    tr.add_argument(
        "--no-room-features", action="store_true", help="leave the receptacles' room types out of the node features"
    )
    args = parser.parse_args(argv)
    if args.steps < 1 or args.batch < 1 or args.save_every < 1:
        print("error: --steps, --batch and --save-every must be positive", file=sys.stderr)
        return 2
    from eval.methods.homer.train import train

    try:
        began = time.perf_counter()
        directory = train(
            args.data,
            args.habit,
            args.out,
            args.steps,
            args.batch,
            args.seed,
            args.fresh,
            args.save_every,
            args.homes,
            room_features=not args.no_room_features,
        )
    except (FileNotFoundError, CheckpointError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"HOMER habit {args.habit}: {directory} ({time.perf_counter() - began:.0f} s this run)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
