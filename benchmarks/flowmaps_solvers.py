"""FlowMaps' ODE solvers at a given number of velocity evaluations (NFE): sample quality on the development
homes, and each sample's distance to the same noise integrated finely, paired on the same noise.

    python benchmarks/flowmaps_solvers.py --habit 2 [--homes 5] [--samples 50] [--checkpoint DIR]
                                          [--settings SOLVER:NFE ...]

The habit's shipped model (checkpoints/habit<h>/cpu, or --checkpoint) on the first --homes homes of
benchmarks/val100.json (the validation split), the distributional protocol's queries
(`eval.core.protocol.query_pairs`, every object of a home), K = 50 samples a query. For each solver
(`flowmaps.flow.SOLVERS`) at NFE 2, 4, 6, 8, 10, 12, 16 and 20, where it takes that NFE in whole steps (or
the --settings given, euler at 20 always among them):
  minFDE@50   of the samples as the protocols get them (resting on the tops, as the `flowmaps` method
              gives them; `eval.core.metrics.min_fde`)
  log-loss    of the belief made from them (`Belief.of_points`, floored as the protocols floor it,
              `eval.env.belief_search.floored`), on the queries whose object rests on a receptacle at tau_f
  latent      mean distance of a sample's standardised latent to the same noise integrated by RK4 at NFE 80
  centre      the same between decoded box centres (m, before resting on the tops)
Every solver starts from the same noise (one generator per home and tau, for all of its queries), so
differences are paired; each figure is a mean over objects of the object's mean over its queries, and
minFDE@50 and the log-loss also as the difference from euler at NFE 20 (the default) with its standard
error over objects. Writes benchmarks/results/flowmaps_solvers_habit<h>.json (`--out`) and the figure
flowmaps_solvers_habit<h>.png beside it. Speed: `benchmarks/flowmaps_speed.py --models`.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from collections import defaultdict
from pathlib import Path

import sim  # noqa: F401  (MUJOCO_GL before anything imports mujoco)
from sim.dataset import home_path, load_home
from sim.placement import rest_on_nearest_surface

import numpy as np
import torch
from harness import RESULTS, add_habit_option, add_out_option, write_result
from harness import parser as benchmark_parser
from tqdm import tqdm

from eval.core import metrics
from eval.core.protocol import K_SAMPLES, Belief, query_at, query_pairs
from eval.core.provenance import checkpoint_record, options
from eval.env.belief_search import floored
from eval.methods import SHIPPED_ROOT
from eval.methods.flowmaps_method import FlowMaps, find_checkpoint
from flowmaps.flow import DEFAULT_NFE, DEFAULT_SOLVER, SOLVERS, solver_steps

HOMES_FILE = Path(__file__).resolve().parent / "val100.json"
NFES = (2, 4, 6, 8, 10, 12, 16, 20)
REFERENCE = ("rk4", 80)
DEFAULT = (DEFAULT_SOLVER, DEFAULT_NFE)
COLUMNS = ("minFDE@50", "log_loss", "latent_distance", "centre_distance_m")


def takes(solver: str, nfe: int) -> bool:
    try:
        solver_steps(solver, nfe)
    except ValueError:
        return False
    return True


SETTINGS = [(solver, nfe) for solver in SOLVERS for nfe in NFES if takes(solver, nfe)]


def queries_by_tau(record, habit: int) -> dict[int, list]:
    """The protocol's queries of a home (every object, every (tau, tau_f) pair), grouped by tau: one scene."""
    groups = defaultdict(list)
    for target in range(len(record.home.objects)):
        for tau, tau_f in query_pairs(record.assignment.shape[0]):
            groups[tau].append(query_at(record.home, habit, record.assignment, record.boxes, target, tau, tau_f))
    return dict(groups)


def sample(method: FlowMaps, setting: tuple[str, int], queries: list, samples: int, seed: list[int]):
    """Latents [Q, K, d_z] and decoded centres [Q, K, 3] of one scene's queries, integrated by `setting`
    (solver, nfe) from the noise of `seed` (the same for every setting)."""
    solver, nfe = setting
    predictor = dataclasses.replace(method.predictor, solver=solver, nfe=nfe)
    generator = torch.Generator().manual_seed(int(np.random.default_rng(seed).integers(2**62)))
    z1 = predictor.sample_latents(
        method.scene(queries[0]), num_samples=samples, generator=generator, **method.conditioning(queries)
    )
    return z1, predictor.decode_boxes(z1)[..., :3].double()


def scores(method: FlowMaps, record, queries: list, centres: np.ndarray) -> tuple[list[float], list[float]]:
    """minFDE@K of each query's samples resting on the tops, and the log-loss of their belief where the
    object rests on a receptacle at tau_f."""
    fde, losses, home = [], [], record.home
    surfaces = [r.surface for r in home.receptacles]
    for query, cloud in zip(queries, centres):
        if method.rest_on_surfaces:
            cloud = rest_on_nearest_surface(cloud, query.target_size, surfaces)
        fde.append(metrics.min_fde(cloud, record.boxes[query.tau_f, query.target, :3]))
        truth = int(record.assignment[query.tau_f, query.target])
        if truth >= 0:
            masses = floored(home, Belief.of_points(home, cloud), query.target_size)
            losses.append(metrics.receptacle_log_loss(masses, truth))
    return fde, losses


def evaluate(
    method: FlowMaps, data: Path, habit: int, seeds: list[int], samples: int, settings: list[tuple[str, int]] = SETTINGS
) -> tuple[dict, int]:
    """Per setting (and the reference), per column: object -> the object's mean over its queries; and the
    number of queries."""
    per_object = {s: {c: defaultdict(list) for c in COLUMNS} for s in [*settings, REFERENCE]}
    count = 0
    progress = tqdm(total=len(seeds) * (len(settings) + 1), desc=f"habit {habit}", unit="setting")
    for seed in seeds:
        record = load_home(home_path(data, habit, "val", seed))
        for tau, queries in queries_by_tau(record, habit).items():
            noise, count = [habit, seed, tau], count + len(queries)
            reference_z, reference_centres = sample(method, REFERENCE, queries, samples, noise)
            for setting in [*settings, REFERENCE]:
                z1, centres = (reference_z, reference_centres)
                if setting != REFERENCE:
                    z1, centres = sample(method, setting, queries, samples, noise)
                fde, losses = scores(method, record, queries, centres.numpy())
                latent = (z1 - reference_z).norm(dim=-1).mean(dim=-1).tolist()
                centre = (centres - reference_centres).norm(dim=-1).mean(dim=-1).tolist()
                columns = per_object[setting]
                for i, query in enumerate(queries):
                    key = f"{seed}/{query.target}"
                    columns["minFDE@50"][key].append(fde[i])
                    columns["latent_distance"][key].append(latent[i])
                    columns["centre_distance_m"][key].append(centre[i])
                truths = [q for q in queries if record.assignment[q.tau_f, q.target] >= 0]
                for query, loss in zip(truths, losses):
                    columns["log_loss"][f"{seed}/{query.target}"].append(loss)
        progress.update(len(settings) + 1)
    progress.close()
    means = {
        s: {c: {k: float(np.mean(v)) for k, v in t.items()} for c, t in cols.items()} for s, cols in per_object.items()
    }
    return means, count


def summary_rows(per_object: dict) -> list[dict]:
    rows = []
    for setting in per_object:
        columns = per_object[setting]
        row = {"solver": setting[0], "nfe": setting[1], "reference": setting == REFERENCE}
        row.update({c: round(float(np.mean(list(columns[c].values()))), 4) for c in COLUMNS})
        for column in ("minFDE@50", "log_loss"):
            if setting != DEFAULT:
                _, mean, se = metrics.paired_difference(columns[column], per_object[DEFAULT][column])
                row[f"{column}_minus_euler20"] = {"mean": round(mean, 4), "se": round(se, 4)}
        rows.append(row)
    return rows


def table(rows: list[dict]) -> str:
    head = (
        "| solver | NFE | minFDE@50 (m) | minus euler 20 (SE) | log-loss | minus euler 20 (SE) | latent | centre (m) |"
    )
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        diffs = [r.get(f"{c}_minus_euler20") for c in ("minFDE@50", "log_loss")]
        cells = ["" if d is None else f"{d['mean']:+.4f} ({d['se']:.4f})" for d in diffs]
        lines.append(
            f"| {r['solver']}{' (reference)' if r['reference'] else ''} | {r['nfe']} | {r['minFDE@50']:.4f} | "
            f"{cells[0]} | {r['log_loss']:.4f} | {cells[1]} | {r['latent_distance']:.4f} | "
            f"{r['centre_distance_m']:.4f} |"
        )
    return "\n".join(lines) + "\n"


def plot(rows: list[dict], path: Path, title: str) -> None:
    """Quality against NFE, a line a solver; the reference (rk4 at 80) dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = (
        ("minFDE@50", "minFDE@50 (m)"),
        ("log_loss", "receptacle log-loss (nats)"),
        ("centre_distance_m", "box-centre distance to rk4 at NFE 80 (m)"),
    )
    reference = next(r for r in rows if r["reference"])
    with plt.rc_context({"font.size": 10}):
        fig, axes = plt.subplots(1, 3, figsize=(14, 4.4))
        for ax, (column, label) in zip(axes, panels):
            for solver, marker in zip(SOLVERS, "osD^"):
                mine = [r for r in rows if r["solver"] == solver and not r["reference"]]
                ax.plot([r["nfe"] for r in mine], [r[column] for r in mine], marker=marker, label=solver)
            if column != "centre_distance_m":
                ax.axhline(reference[column], color="grey", ls="--", lw=1, label="rk4 at NFE 80")
            ax.set_xlabel("velocity evaluations a sample (NFE)")
            ax.set_ylabel(label)
            ax.set_xticks(NFES)
            ax.grid(alpha=0.3)
        axes[2].set_yscale("log")
        axes[0].legend()
        fig.suptitle(title)
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)


def main(argv=None) -> int:
    parser = benchmark_parser(__doc__, data=True)
    add_habit_option(parser, default=2)
    parser.add_argument("--homes", type=int, default=5, help="the first N homes of benchmarks/val100.json (default 5)")
    parser.add_argument("--samples", type=int, default=K_SAMPLES, help=f"samples a query (default {K_SAMPLES})")
    parser.add_argument(
        "--checkpoint", type=Path, help="the FlowMaps checkpoint (default the habit's shipped cpu model)"
    )
    parser.add_argument(
        "--settings",
        nargs="+",
        metavar="SOLVER:NFE",
        help="only these solvers at these NFEs (default every solver at 2-20; euler at 20 is always measured)",
    )
    add_out_option(parser, None, "the result file (default benchmarks/results/flowmaps_solvers_habit<h>.json)")
    args = parser.parse_args(argv)
    settings = SETTINGS
    if args.settings:
        settings = [DEFAULT]
        for text in args.settings:
            solver, _, nfe = text.partition(":")
            if not nfe.isdigit() or not takes(solver, int(nfe)):
                print(
                    f"error: --settings {text}: give SOLVER:NFE, a solver of {', '.join(SOLVERS)} at an NFE it "
                    "takes in whole steps",
                    file=sys.stderr,
                )
                return 2
            if (solver, int(nfe)) not in settings:
                settings.append((solver, int(nfe)))
    if not 1 <= args.homes <= 100 or args.samples < 1:
        print("error: --homes must be in 1..100 and --samples positive", file=sys.stderr)
        return 2
    seeds = json.loads(HOMES_FILE.read_text())["seeds"][: args.homes]
    missing = [s for s in seeds if not home_path(args.data, args.habit, "val", s).is_file()]
    if missing:
        print(
            f"error: no home {missing[0]} under {args.data}/habit{args.habit}/val; generate the validation split "
            f"with python -m sim.dataset --habit {args.habit}",
            file=sys.stderr,
        )
        return 2
    checkpoint = args.checkpoint or find_checkpoint(SHIPPED_ROOT, args.habit, "cpu")
    method = FlowMaps(checkpoint)
    per_object, queries = evaluate(method, args.data, args.habit, seeds, args.samples, settings)
    rows = summary_rows(per_object)
    out = args.out or RESULTS / f"flowmaps_solvers_habit{args.habit}.json"
    result = {
        "habit": args.habit,
        "checkpoint": checkpoint_record(checkpoint),
        "homes": seeds,
        "objects": len(per_object[DEFAULT]["minFDE@50"]),
        "queries": queries,
        "samples": args.samples,
        "reference": {"solver": REFERENCE[0], "nfe": REFERENCE[1]},
        "rest_on_surfaces": method.rest_on_surfaces,
        "rows": rows,
        "options": options(args),
    }
    write_result(out, result)
    plot(
        rows,
        out.with_suffix(".png"),
        f"FlowMaps ODE solvers, habit {args.habit}: {len(seeds)} development home{'s' * (len(seeds) > 1)}, "
        f"K = {args.samples} samples a query",
    )
    print(table(rows))
    print(f"wrote {out} and {out.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
