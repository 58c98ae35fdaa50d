"""Export a trained habit for shipping: the EMA network and the VAE in float16, the latent
statistics, and provenance (data set, training steps, code version, validation losses).

    python -m flowmaps.export --habit 1 [--config cpu] [--runs runs] [--data data] [--out checkpoints] [--as NAME]

Writes <out>/habit<h>/<config>/ (a checkpoint `FlowMapsPredictor.from_checkpoint` loads) and
<out>/habit<h>/freq_prior.json (the FreqPrior table of the same train split). `--as NAME` ships a run of a
trial configuration under the name of the configuration it now equals, value for value (`--config
cpu_query_token --as cpu` once `cpu` is that recipe), or of one of the recipes shipped under that name
(`flowmaps.configs.SHIPPED_RECIPES`: `--config cpu_long --as cpu`): written to <out>/habit<h>/<NAME>/, the
name the trial was trained as kept in the provenance.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

from sim.dataset import HABIT_IDS, split_files

import torch

from flowmaps.checkpoints import load_checkpoint, read_checkpoint_config, save_checkpoint
from flowmaps.configs import CONFIGS, SHIPPED_RECIPES, recipe_of
from flowmaps.network import FlowMapsNetwork
from flowmaps.train import CHECKPOINT_DIR
from flowmaps.vae import VAE


def _last_validation(metrics_file: Path) -> dict:
    """The last logged validation loss of each model in a run's metrics.jsonl."""
    last = {}
    for line in metrics_file.read_text().splitlines():
        record = json.loads(line)
        if "validation_loss" in record:
            last[record["model"]] = {"step": record["step"], "validation_loss": record["validation_loss"]}
    return last


def export(habit: int, config_name: str, runs: Path, data: Path, out: Path, name: str | None = None) -> Path:
    run = Path(runs) / f"habit{habit}" / config_name
    source = run / "flow" / CHECKPOINT_DIR
    config = read_checkpoint_config(source)
    trained_as = config.name
    if name is not None and name != trained_as:
        if name not in CONFIGS:
            raise ValueError(f"--as {name}: no such configuration; choose from {', '.join(sorted(CONFIGS))}")
        renamed = dataclasses.replace(config, name=name)
        differing = sorted(k for k, v in renamed.to_dict().items() if CONFIGS[name]().to_dict()[k] != v)
        if differing and trained_as not in SHIPPED_RECIPES.get(name, ()):
            shipped = ", ".join(SHIPPED_RECIPES.get(name, ()))
            raise ValueError(
                f"--as {name}: the run's {trained_as} recipe is not the {name} recipe (they differ in "
                f"{', '.join(differing)})" + (f" nor one shipped under its name ({shipped})" if shipped else "")
            )
        config = renamed
        recipe_of(config)  # a recipe shipped under the name is its own, value for value
    network, vae = FlowMapsNetwork(config.network, config.latent_dim), VAE(config.vae, config.latent_dim)
    checkpoint = load_checkpoint(source, {"ema": network, "vae": vae})
    vae_checkpoint = load_checkpoint(run / "vae" / CHECKPOINT_DIR, {"vae": VAE(config.vae, config.latent_dim)})
    vae_steps = vae_checkpoint.step
    # A VAE adopted from a shipped checkpoint (`python -m flowmaps.train --vae-from`) was validated there: its
    # record comes from that checkpoint (read before this export may write over it), the adoption beside it.
    adopted = vae_checkpoint.info.get("adopted_from")
    if adopted is not None:
        adopted_info = json.loads((Path(adopted) / "checkpoint.json").read_text()).get("info", {})
        vae_validation = {k: v for k, v in adopted_info.get("validation", {}).items() if k == "vae"}
    else:
        vae_validation = _last_validation(run / "vae" / "metrics.jsonl")
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip() or "unknown"
    info = {
        "habit": habit,
        "exported": time.strftime("%Y-%m-%d"),
        "code_version": commit,
        "dataset": {
            "train_homes": len(split_files(data, habit, "train")),
            "val_homes": len(split_files(data, habit, "val")),
            "train_seeds": "0..n-1",
            "val_seeds": "1000000 + 0..m-1",
            "trajectory_seed": "(habit, home seed)",
        },
        "training_steps": {"vae": vae_steps, "flow": checkpoint.step},
        "training_seed": 0,
        "trained_as": trained_as,
        **({"vae_adopted_from": vae_checkpoint.info} if adopted is not None else {}),
        "validation": {
            **vae_validation,
            **_last_validation(run / "flow" / "metrics.jsonl"),
        },
    }
    target = Path(out) / f"habit{habit}" / config.name
    save_checkpoint(
        target,
        config,
        {"ema": network, "vae": vae},
        checkpoint.step,
        checkpoint.latent_statistics,
        dtype=torch.float16,
        info=info,
    )
    shutil.copyfile(Path(data) / f"habit{habit}" / "freq_prior.json", Path(out) / f"habit{habit}" / "freq_prior.json")
    return target


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m flowmaps.export", description=" ".join(__doc__.split("\n\n")[0].split())
    )
    parser.add_argument("--habit", type=int, required=True, choices=HABIT_IDS, help="the habit of the trained run")
    parser.add_argument("--config", default="cpu", help="the trained configuration (default cpu)")
    parser.add_argument(
        "--runs",
        type=Path,
        default=Path("runs"),
        help="training runs root, where <runs>/habit<h>/<config> is read (default runs/)",
    )
    parser.add_argument(
        "--data",
        type=Path,
        default=Path("data"),
        help="data set root, for the FreqPrior table and provenance (default data/)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("checkpoints"),
        help="checkpoint root written as <out>/habit<h>/<config> (default checkpoints/)",
    )
    parser.add_argument(
        "--as",
        dest="name",
        metavar="NAME",
        help="ship under this configuration's name: the run's recipe must equal it value for value",
    )
    args = parser.parse_args(argv)
    try:
        target = export(args.habit, args.config, args.runs, args.data, args.out, args.name)
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    size = sum(f.stat().st_size for f in target.iterdir()) / 1e6
    print(f"exported {target} ({size:.1f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
