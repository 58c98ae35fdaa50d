"""Train the ablation study: per habit, the shared `ablation` recipe and each of its five ablations,
two runs at a time with one thread each (the fastest use of two cores). Every run resumes from its
last checkpoint, so the study spans as many invocations as it needs; finished runs return at once.

    python -m flowmaps.ablations --habits 1 2 3            # or one habit: --habits 1
    python -m flowmaps.ablations --habits 1 --dry-run      # the commands, one per line
    python -m flowmaps.ablations --habits 2 --rows no_type_emb no_scene_encoder   # some rows only
    python -m flowmaps.ablations --habits 3 --rows base no_query_class --shipped-vae  # the shipped VAE

Per habit, two VAEs train first (the base's, which the four network ablations share, and the one
of `linear_bbox_emb`, which changes the VAE's box embedding), then the six flows. With --shipped-vae
the base's VAE is not trained: the five rows on it adopt the VAE of the shipped `cpu` checkpoint
(the recipe's VAE settings), so rows trained in separate invocations, on other machines, share one
VAE. Writes <out>/habit<h>/ablation[+<name>]/ with a train.log per step.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from sim.dataset import HABIT_IDS

from flowmaps.configs import ABLATIONS

RECIPE = "ablation"
OWN_VAE = ("linear_bbox_emb",)  # the ablations that change the VAE and so train their own
SHIPPED_VAE = "cpu"  # with --shipped-vae: the shipped configuration whose VAE the base VAE's rows adopt


@dataclass
class Job:
    name: str
    command: list[str]
    log: Path
    after: list[str] = field(default_factory=list)


def run_name(ablation: str | None) -> str:
    return RECIPE if ablation is None else f"{RECIPE}+{ablation}"


ROW_NAMES = ("base", *ABLATIONS)  # --rows: the full model and the ablations


def ablation_of(row: str) -> str | None:
    """The ablation a --rows name stands for: None for the full model (`base`)."""
    return None if row == "base" else row


def jobs(
    habits: list[int], data: Path, out: Path, rows: list[str] | None = None, shipped_vae: Path | None = None
) -> list[Job]:
    """Every training step of the study (of `rows` only, with the VAEs they need: names from
    ROW_NAMES, default all), with the steps each waits for. With `shipped_vae` (a checkpoints root),
    the rows on the base VAE adopt the shipped `cpu` checkpoint's VAE (`SHIPPED_VAE`: the same VAE
    settings) instead of training one, so rows trained in separate invocations share one VAE."""
    wanted = [ablation_of(name) for name in (rows or ROW_NAMES)]
    vaes = {a if a in OWN_VAE else None for a in wanted} - ({None} if shipped_vae else set())
    listed = []
    for habit in habits:

        def command(module: str, ablation: str | None) -> list[str]:
            return [
                sys.executable,
                "-m",
                module,
                "--habit",
                str(habit),
                "--config",
                RECIPE,
                "--threads",
                "1",
                "--data",
                str(data),
                "--out",
                str(out),
            ] + (["--ablation", ablation] if ablation else [])

        for ablation in (a for a in (None, *OWN_VAE) if a in vaes):
            listed.append(
                Job(
                    f"habit{habit}/{run_name(ablation)}/vae",
                    command("flowmaps.train_vae", ablation),
                    out / f"habit{habit}" / run_name(ablation) / "train_vae.log",
                )
            )
        for ablation in (a for a in (None, *ABLATIONS) if a in wanted):
            own = ablation if ablation in OWN_VAE else None
            adopt = shipped_vae is not None and own is None
            vae = f"habit{habit}/{run_name(own)}/vae"
            listed.append(
                Job(
                    f"habit{habit}/{run_name(ablation)}/flow",
                    command("flowmaps.train", ablation)
                    + (["--vae-from", str(shipped_vae / f"habit{habit}" / SHIPPED_VAE)] if adopt else []),
                    out / f"habit{habit}" / run_name(ablation) / "train.log",
                    after=[] if adopt else [vae],
                )
            )
    return listed


def run(listed: list[Job], parallel: int) -> int:
    """Run the jobs, `parallel` at a time, each once the jobs it waits for have succeeded; 0 when all did.
    A failed job's dependants are not started."""
    waiting, running, done, failed = list(listed), {}, set(), []
    while waiting or running:
        for job in [j for j in waiting if set(j.after) & set(failed)]:
            waiting.remove(job)
            failed.append(job.name)
        for job in [j for j in waiting if set(j.after) <= done][: parallel - len(running)]:
            waiting.remove(job)
            job.log.parent.mkdir(parents=True, exist_ok=True)
            with open(job.log, "a") as log:
                running[job.name] = subprocess.Popen(job.command, stdout=log, stderr=subprocess.STDOUT)
            print(f"started {job.name} (log: {job.log})", flush=True)
        for name, process in list(running.items()):
            if process.poll() is None:
                continue
            del running[name]
            if process.returncode == 0:
                done.add(name)
                print(f"finished {name}", flush=True)
            else:
                failed.append(name)
                print(f"FAILED {name} (exit {process.returncode})", flush=True)
        time.sleep(2)
    if failed:
        print(f"error: {len(failed)} step(s) did not finish: {', '.join(failed)}; see their logs", file=sys.stderr)
        return 1
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m flowmaps.ablations", description=__doc__.split("\n\n")[0])
    parser.add_argument("--habits", type=int, nargs="+", default=list(HABIT_IDS), choices=HABIT_IDS)
    parser.add_argument("--parallel", type=int, default=2, help="runs at a time, one thread each (default 2)")
    parser.add_argument("--data", type=Path, default=Path("data"), help="data set root (default data/)")
    parser.add_argument("--out", type=Path, default=Path("runs"), help="runs root (default runs/)")
    parser.add_argument(
        "--rows",
        nargs="+",
        choices=ROW_NAMES,
        metavar="ROW",
        help=f"train only these rows and the VAEs they need ({', '.join(ROW_NAMES)}; default all)",
    )
    parser.add_argument(
        "--shipped-vae",
        type=Path,
        nargs="?",
        const=Path("checkpoints"),
        metavar="ROOT",
        help=f"the rows on the base VAE adopt the VAE of the shipped `{SHIPPED_VAE}` checkpoint under ROOT "
        "(default checkpoints/; the same VAE settings) instead of training one: one VAE for "
        "rows trained in separate invocations",
    )
    parser.add_argument("--dry-run", action="store_true", help="print the commands instead of running them")
    args = parser.parse_args(argv)
    if args.shipped_vae is not None:
        missing = [
            h for h in args.habits if not (args.shipped_vae / f"habit{h}" / SHIPPED_VAE / "checkpoint.json").is_file()
        ]
        if missing:
            print(
                f"error: no shipped {SHIPPED_VAE} checkpoint for habit(s) {missing} under {args.shipped_vae}",
                file=sys.stderr,
            )
            return 2
    listed = jobs(args.habits, args.data, args.out, args.rows, args.shipped_vae)
    if args.dry_run:
        print("\n".join(" ".join(job.command[1:]).replace("-m ", "python -m ", 1) for job in listed))
        return 0
    return run(listed, max(1, args.parallel))


if __name__ == "__main__":
    sys.exit(main())
