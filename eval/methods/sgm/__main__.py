"""SGM command line: train a habit's model (receptacle accuracy: `python -m eval.receptacle_accuracy --method sgm`).

    python -m eval.methods.sgm train --habit 1 [--data data] [--out runs] [--steps 4000] [--batch 16] [--seed 0]

Writes <out>/habit<h>/sgm/ (a new run each time: SGM training does not resume).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys


def main(argv=None) -> int:
    from eval.cli import add_train_options
    from eval.methods.sgm.model import SGMConfig
    from flowmaps.checkpoints import CheckpointError

    parser = argparse.ArgumentParser(prog="python -m eval.methods.sgm", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    tr = sub.add_parser("train", help="train the cross-home SGM model of one habit")
    add_train_options(tr, "sgm", SGMConfig.steps, SGMConfig.graphs_per_batch, "scenes (scene graphs)")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.batch < 1:
        print("error: --steps and --batch must be positive", file=sys.stderr)
        return 2
    from eval.methods.sgm.train import checkpoint_dir, train

    config = dataclasses.replace(
        SGMConfig(), habit=args.habit, steps=args.steps, graphs_per_batch=args.batch, seed=args.seed
    )
    out = checkpoint_dir(args.out, args.habit)
    try:
        _, stats = train(args.data, args.habit, config, out)
    except (FileNotFoundError, CheckpointError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(
        f"SGM habit {args.habit}: {stats['steps']} steps in {stats['seconds']:.0f} s, final loss "
        f"{stats['final_loss']:.4f}; checkpoint in {out}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
