"""Training noise of the ablation study: the base row retrained with another seed, evaluated as the
study's rows are and paired against the recorded base, so that an ablation's difference can be read
against what retraining alone moves.

    python -m flowmaps.train --habit 3 --config ablation --threads 1 --seed 1 --data data \
        --out runs/seed1 --vae-from checkpoints/habit3/cpu          # the base, seed 1 (same VAE)
    python benchmarks/ablation_seed_noise.py --habit 3 --seed 1 --runs runs/seed1 [--workers 2]

The recorded base is the habit's `ablation` row in benchmarks/results/ablations/habit<h>.json (trained
with seed 0). Both protocols run as `python -m eval.ablations` runs them (the distributional protocol on
the 25 minival homes, 625 ObjNav episodes); the paired differences are per object for minFDE@50 and per
episode for SR@1 and SR@10. Writes benchmarks/results/ablation_seed_noise_habit<h>.json: the seed's
row, its differences to the base, and each ablation's difference beside them.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from types import SimpleNamespace

from harness import RESULTS, add_data_option, add_habit_option, write_result
from harness import parser as benchmark_parser

from eval.ablations import PER_HABIT, ROWS, checkpoints_of, paired, record, run_row
from eval.cli import add_workers_option
from flowmaps.ablations import RECIPE


def main(argv=None) -> int:
    parser = benchmark_parser(__doc__)
    add_habit_option(parser)
    parser.add_argument(
        "--seed", type=int, required=True, help="the training seed of the retrained base (the study's is 0)"
    )
    parser.add_argument(
        "--runs", type=Path, required=True, help="runs root holding <runs>/habit<h>/ablation of that seed"
    )
    add_data_option(parser)
    add_workers_option(parser)
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("outputs") / "ablation_seed_noise",
        help="where the two protocols' runs go (default outputs/ablation_seed_noise/)",
    )
    args = parser.parse_args(argv)
    recorded = PER_HABIT / f"habit{args.habit}.json"
    rows = json.loads(recorded.read_text()) if recorded.is_file() else {}
    if RECIPE not in rows:
        print(
            f"error: {recorded} holds no base row; run python -m eval.ablations --habits {args.habit} --rows base "
            "--results first",
            file=sys.stderr,
        )
        return 2
    flow = args.runs / f"habit{args.habit}" / RECIPE / "flow" / "last" / "checkpoint.json"
    if not flow.is_file():
        print(
            f"error: no trained base under {args.runs} ({flow} is missing); train it with python -m flowmaps.train "
            f"--habit {args.habit} --config {RECIPE} --seed {args.seed} --out {args.runs}",
            file=sys.stderr,
        )
        return 2
    step = json.loads(flow.read_text())["step"]
    options = SimpleNamespace(data=args.data, workers=args.workers, checkpoints=[args.runs], homes=None, episodes=None)
    out = args.out / f"seed{args.seed}"
    try:
        seeded = record(*run_row(RECIPE, args.habit, options, out), checkpoints_of(RECIPE, args.habit, out))
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    h = str(args.habit)
    noise = paired({h: seeded}, {h: rows[RECIPE]})
    ablations = {ROWS[row]: paired({h: rec}, {h: rows[RECIPE]}) for row, rec in rows.items() if row != RECIPE and rec}
    result = {
        "habit": args.habit,
        "seed": args.seed,
        "flow_step": step,
        "base": {k: rows[RECIPE][k] for k in ("distributional", "objnav", "checkpoints") if k in rows[RECIPE]},
        "seeded": {k: seeded[k] for k in ("distributional", "objnav", "checkpoints") if k in seeded},
        "seed_minus_base": noise,
        "ablation_minus_base": ablations,
    }
    path = write_result(RESULTS / f"ablation_seed_noise_habit{args.habit}.json", result)
    for name, d in {f"seed {args.seed}": noise, **ablations}.items():
        cells = ", ".join(
            f"{k} {100 * v['mean'] if k != 'minFDE' else v['mean']:+.3f} ± "
            f"{100 * v['standard_error'] if k != 'minFDE' else v['standard_error']:.3f}"
            for k, v in d.items()
        )
        print(f"{name:>18} - base: {cells}")
    print(f"written {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
