"""Training of the VAE and of the flow from an iterator of `TrainingBatch`es.

    python -m flowmaps.train --habit 1 --config cpu [--data data] [--out runs]   (after train_vae)

A command-line entry point only has to build the batch iterators from the data set and call
`train_vae` then `train_flow`. Each run writes into its output directory:
    last/          checkpoint (see flowmaps.checkpoints), rewritten every `checkpoint_every` steps
    snapshots/     with `snapshot_every`, the weights at every multiple of it (stepNNNNNN/, no optimiser):
                   the points of a learning curve, each loadable like last/
    metrics.jsonl  one JSON object per logged training step and per validation
Calling again with the same output directory resumes from last/ (the batch iterator restarts; the
model, optimiser, EMA, step and generator continue). Dropout draws from torch's global generator:
seed it (torch.manual_seed) in the entry point for bit-exact reruns.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import shutil
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import torch
from torch import Tensor, nn
from tqdm import tqdm

from flowmaps.checkpoints import (
    METADATA_FILE,
    MODEL_FILE,
    Checkpoint,
    CheckpointError,
    load_checkpoint,
    read_checkpoint_config,
    save_checkpoint,
)
from flowmaps.configs import COUPLINGS, FlowMapsConfig, OptimiserConfig
from flowmaps.data import TrainingBatch
from flowmaps.distributed import SINGLE, Ranks, average_gradients, barrier
from flowmaps.ema import ema_decay, update_ema
from flowmaps.flow import condot_path, ot_coupling, sample_logit_normal
from flowmaps.network import FlowMapsNetwork
from flowmaps.vae import VAE, LatentStatistics, compute_latent_statistics, vae_loss

CHECKPOINT_DIR = "last"
SNAPSHOT_DIR = "snapshots"
METRICS_FILE = "metrics.jsonl"


def learning_rate(step: int, config: OptimiserConfig) -> float:
    """Linear warm-up to lr over warmup_steps, then cosine decay to 0 at `iterations`."""
    if step < config.warmup_steps:
        return config.lr * (step + 1) / config.warmup_steps
    progress = (step - config.warmup_steps) / max(1, config.iterations - config.warmup_steps)
    return config.lr * 0.5 * (1 + math.cos(math.pi * min(1.0, progress)))


def make_optimizer(model: nn.Module, config: OptimiserConfig) -> torch.optim.AdamW:
    return torch.optim.AdamW(
        model.parameters(), lr=config.lr, betas=config.betas, eps=config.eps, weight_decay=config.weight_decay
    )


def flow_matching_loss(
    network: FlowMapsNetwork,
    vae: VAE,
    statistics: LatentStatistics,
    batch: TrainingBatch,
    generator: torch.Generator,
    coupling: str = "ot",
) -> Tensor:
    """E ||v(z_t, t) - (z1 - z0)||^2 with z1 the standardised VAE latent, z0 ~ N(0, I), t logit-normal.

    `coupling` "ot" pairs z0 with z1 by exact mini-batch OT over the whole batch (the paper);
    "independent" keeps the draw unpaired (`FlowMapsConfig.coupling`).
    """
    with torch.no_grad():
        mu, logvar = vae.encode(batch.target_boxes, batch.query_class)
        z1 = statistics.standardise(VAE.sample_latent(mu, logvar, generator))
    z0 = torch.randn(z1.shape, generator=generator, device=z1.device)
    if coupling == "ot":
        z0 = z0[ot_coupling(z0, z1)]
    elif coupling != "independent":
        raise ValueError(f"coupling must be one of {list(COUPLINGS)}; got {coupling!r}")
    path = condot_path(z0, z1, sample_logit_normal(z1.shape[0], generator, z1.device))
    context = network.encode_scene(batch.scene)
    rows_per_scene = 1
    if batch.scene_index is not None:
        rows_per_scene = max(1, batch.scene_index.shape[0] // context.tokens.shape[0])
        runs = torch.arange(batch.scene_index.shape[0], device=batch.scene_index.device) // rows_per_scene
        if runs.shape != batch.scene_index.shape or not torch.equal(batch.scene_index, runs):
            # Not runs of equal length (collate makes those): one context row per sample.
            context, rows_per_scene = context.index(batch.scene_index), 1
    predicted = network.velocity(
        path.z_t[:, None],
        path.t,
        batch.tau_f,
        batch.query_class,
        context,
        rows_per_scene=rows_per_scene,
        query_box=batch.query_boxes if network.config.query_box else None,
        query_token=batch.query_tokens if network.config.query_token else None,
    )[:, 0]
    return (predicted - path.target_velocity).square().mean()


def train_vae(
    vae: VAE,
    config: FlowMapsConfig,
    train_batches: Iterator[TrainingBatch],
    output_dir: str | Path,
    generator: torch.Generator,
    validation_batches: Callable[[], Iterable[TrainingBatch]] | None = None,
    statistics_batches: Callable[[], Iterable[TrainingBatch]] | None = None,
    resume: bool = True,
    progress: bool = True,
    ranks: Ranks = SINGLE,
) -> LatentStatistics:
    """Train the VAE, then compute the latent statistics over `statistics_batches` (default: validation).
    `ranks`: data-parallel training (flowmaps.distributed); rank 0 writes."""
    statistics_source = statistics_batches or validation_batches
    if statistics_source is None:
        raise ValueError(
            "train_vae needs statistics_batches (the train split) or validation_batches "
            "to compute the latent statistics"
        )

    def loss(model: nn.Module, batch: TrainingBatch, step: int, noise: torch.Generator) -> dict[str, Tensor]:
        terms = vae_loss(model, batch.target_boxes, batch.query_class, step, noise)
        return {
            "loss": terms.total,
            "ciou": terms.ciou,
            "centre_l1": terms.centre_l1,
            "size_l1": terms.size_l1,
            "class_ce": terms.class_ce,
            "kl": terms.kl,
        }

    checkpoint = _fit(
        vae,
        "vae",
        loss,
        config,
        config.vae_training,
        train_batches,
        Path(output_dir),
        generator,
        validation_batches,
        resume,
        progress,
        ranks=ranks,
    )
    if checkpoint is not None and checkpoint.latent_statistics is not None:
        return checkpoint.latent_statistics
    statistics = compute_latent_statistics(
        vae, ((batch.target_boxes, batch.query_class) for batch in statistics_source()), generator
    )
    if ranks.main:
        save_checkpoint(
            Path(output_dir) / CHECKPOINT_DIR,
            config,
            {"vae": vae},
            config.vae_training.iterations,
            statistics,
            generator=generator,
            info=_batch_info(config.vae_training, ranks),
        )
    barrier(ranks)
    return statistics


def train_flow(
    network: FlowMapsNetwork,
    vae: VAE,
    statistics: LatentStatistics,
    config: FlowMapsConfig,
    train_batches: Iterator[TrainingBatch],
    output_dir: str | Path,
    generator: torch.Generator,
    validation_batches: Callable[[], Iterable[TrainingBatch]] | None = None,
    resume: bool = True,
    progress: bool = True,
    ranks: Ranks = SINGLE,
    snapshot_every: int | None = None,
) -> FlowMapsNetwork:
    """Train the flow on a frozen VAE; returns the EMA network (the one to sample from). With
    `snapshot_every`, the weights are also kept at every multiple of it under snapshots/."""
    vae.eval().requires_grad_(False)

    def loss(model: nn.Module, batch: TrainingBatch, step: int, noise: torch.Generator) -> dict[str, Tensor]:
        return {"loss": flow_matching_loss(model, vae, statistics, batch, noise, config.coupling)}

    ema_network = FlowMapsNetwork(config.network, config.latent_dim).to(_device(network))
    ema_network.load_state_dict(network.state_dict())
    ema_network.eval().requires_grad_(False)
    _fit(
        network,
        "network",
        loss,
        config,
        config.flow_training,
        train_batches,
        Path(output_dir),
        generator,
        validation_batches,
        resume,
        progress,
        ema_model=ema_network,
        frozen={"vae": vae},
        statistics=statistics,
        ranks=ranks,
        snapshot_every=snapshot_every,
    )
    return ema_network


def _fit(
    model: nn.Module,
    name: str,
    loss_fn: Callable[..., dict[str, Tensor]],
    config: FlowMapsConfig,
    schedule: OptimiserConfig,
    train_batches: Iterator[TrainingBatch],
    output_dir: Path,
    generator: torch.Generator,
    validation_batches: Callable[[], Iterable[TrainingBatch]] | None,
    resume: bool,
    progress: bool,
    ema_model: nn.Module | None = None,
    frozen: dict[str, nn.Module] | None = None,
    statistics: LatentStatistics | None = None,
    ranks: Ranks = SINGLE,
    snapshot_every: int | None = None,
) -> Checkpoint | None:
    """The loop both trainings share: AdamW + cosine, optional EMA, validation, checkpoints, metrics log.
    With several `ranks`, the gradients are averaged over them before every step (each rank feeds its own
    batches) and rank 0 alone logs, validates and saves; the checkpoint records the effective batch.

    Returns the checkpoint resumed from, or None for a fresh run.
    """
    optimizer = make_optimizer(model, schedule)
    modules = {name: model, **({"ema": ema_model} if ema_model is not None else {}), **(frozen or {})}
    checkpoint_dir = output_dir / CHECKPOINT_DIR
    checkpoint = None
    if resume and (checkpoint_dir / METADATA_FILE).is_file():
        # A finished run (the VAE's last save adds the latent statistics and drops the optimiser) loads its
        # weights only: there is nothing left to train, so calling again returns at once.
        finished = load_checkpoint(checkpoint_dir, {}).step >= schedule.iterations
        checkpoint = load_checkpoint(
            checkpoint_dir,
            modules,
            expected_config=config,
            optimizer=None if finished else optimizer,
            generator=generator,
        )
        if ranks.rank:  # rank 0's saved stream, folded with the rank: each rank keeps a stream of its own
            generator.manual_seed(int(torch.randint(2**62, (1,), generator=generator)) + ranks.rank)
    step = checkpoint.step if checkpoint is not None else 0
    output_dir.mkdir(parents=True, exist_ok=True)
    device = _device(model)
    evaluated = ema_model if ema_model is not None else model
    with (
        open(output_dir / METRICS_FILE, "a") if ranks.main else open(os.devnull, "w") as log,
        tqdm(
            total=schedule.iterations, initial=step, desc=f"train {name}", disable=not progress or not ranks.main
        ) as bar,
    ):
        started, samples = time.perf_counter(), 0
        while step < schedule.iterations:
            batch = next(train_batches).to(device)
            model.train()
            for group in optimizer.param_groups:
                group["lr"] = learning_rate(step, schedule)
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=device.type == "cuda"):  # bf16 on GPUs
                terms = loss_fn(model, batch, step, generator)
            optimizer.zero_grad(set_to_none=True)
            terms["loss"].backward()
            average_gradients(model, ranks)
            optimizer.step()
            if ema_model is not None:
                update_ema(ema_model, model, ema_decay(step, config.ema))
            step += 1
            samples += batch.size
            bar.update(1)
            if step % schedule.log_every == 0 or step == schedule.iterations:
                elapsed = time.perf_counter() - started
                record = {
                    "model": name,
                    "step": step,
                    "lr": optimizer.param_groups[0]["lr"],
                    "samples_per_s": samples / max(elapsed, 1e-9),
                    **{key: float(value.detach()) for key, value in terms.items()},
                }
                log.write(json.dumps(record) + "\n")
                log.flush()
                bar.set_postfix(loss=f"{record['loss']:.4f}")
                started, samples = time.perf_counter(), 0
            if (
                ranks.main
                and validation_batches is not None
                and (step % schedule.validation_every == 0 or step == schedule.iterations)
            ):
                value = _validation_loss(evaluated, loss_fn, validation_batches(), step, device)
                log.write(json.dumps({"model": name, "step": step, "validation_loss": value}) + "\n")
                log.flush()
            if (step % schedule.checkpoint_every == 0 or step == schedule.iterations) and ranks.main:
                save_checkpoint(
                    checkpoint_dir,
                    config,
                    modules,
                    step,
                    statistics,
                    optimizer,
                    generator,
                    info=_batch_info(schedule, ranks),
                )
            if snapshot_every and step % snapshot_every == 0 and ranks.main:
                save_checkpoint(
                    output_dir / SNAPSHOT_DIR / f"step{step:06d}",
                    config,
                    modules,
                    step,
                    statistics,
                    info=_batch_info(schedule, ranks),
                )
    barrier(ranks)
    return checkpoint


def _batch_info(schedule: OptimiserConfig, ranks: Ranks) -> dict:
    return {
        "ranks": ranks.world,
        "batch_per_rank": schedule.batch_size,
        "effective_batch": schedule.batch_size * ranks.world,
    }


@torch.no_grad()
def _validation_loss(
    model: nn.Module,
    loss_fn: Callable[..., dict[str, Tensor]],
    batches: Iterable[TrainingBatch],
    step: int,
    device: torch.device,
) -> float:
    """Sample-weighted mean loss in eval mode, with a fixed noise seed so values compare across steps."""
    was_training = model.training
    model.eval()
    noise = torch.Generator(device=device).manual_seed(0)
    total, count = 0.0, 0
    for batch in batches:
        batch = batch.to(device)
        total += float(loss_fn(model, batch, step, noise)["loss"]) * batch.size
        count += batch.size
    model.train(was_training)
    if count == 0:
        raise ValueError("validation_batches() yielded no batches")
    return total / count


def _usable_vae_config(config: FlowMapsConfig, stored: FlowMapsConfig) -> FlowMapsConfig:
    """What a VAE checkpoint's config `stored` must equal for `config` to train on it: `stored` with
    config's latent size, VAE and VAE schedule, the only fields the VAE's training reads (the network,
    the flow's schedule, coupling and EMA, and the name, do not touch it)."""
    return dataclasses.replace(stored, latent_dim=config.latent_dim, vae=config.vae, vae_training=config.vae_training)


def _vae_with_same_settings(out: Path, habit: int, config: FlowMapsConfig) -> Path | None:
    """The run folder of another configuration of this habit whose trained VAE this one can use."""
    for other in sorted(Path(out, f"habit{habit}").glob("*")):
        checkpoint = other / "vae" / CHECKPOINT_DIR
        if other.name != config.name and (checkpoint / METADATA_FILE).is_file():
            try:
                stored = read_checkpoint_config(checkpoint)
                if stored == _usable_vae_config(config, stored):
                    return other
            except (CheckpointError, ValueError):
                continue
    return None


def adopt_vae(source: Path, run: Path, config: FlowMapsConfig) -> Path:
    """Write the VAE (and latent statistics) of the checkpoint `source`, e.g. a shipped one under
    checkpoints/, as the VAE checkpoint of the run folder `run`, so that its flow trains on it; the
    source must have been trained with `config`'s VAE settings. The copy's provenance names the source
    and its checksum. Returns the written checkpoint folder."""
    source = Path(source)
    stored = read_checkpoint_config(source)
    vae = VAE(config.vae, config.latent_dim)
    # the check every VAE load makes: the source's config must equal it with this config's VAE settings
    loaded = load_checkpoint(source, {"vae": vae}, expected_config=_usable_vae_config(config, stored))
    if loaded.latent_statistics is None:
        raise CheckpointError(f"{source}: holds no latent statistics")
    return save_checkpoint(
        run / "vae" / CHECKPOINT_DIR,
        stored,
        {"vae": vae},
        stored.vae_training.iterations,
        loaded.latent_statistics,
        info={
            "adopted_from": str(source),
            "adopted_model_sha256": hashlib.sha256((source / MODEL_FILE).read_bytes()).hexdigest(),
        },
    )


def _device(model: nn.Module) -> torch.device:
    return next(model.parameters()).device


def main(argv=None) -> int:
    """Train the flow of one habit on the frozen VAE of `python -m flowmaps.train_vae`."""
    import sys

    from flowmaps.data import VALIDATION_BATCH_SIZE, VALIDATION_BATCHES, batches, fixed_batches, parser, run_dir, setup

    cli = parser("python -m flowmaps.train", "Train the FlowMaps flow (map encoder + CDiT) of one habit.")
    cli.add_argument(
        "--vae-from",
        type=Path,
        metavar="CHECKPOINT",
        help="when the run has no VAE yet, adopt this checkpoint's (e.g. the shipped checkpoints/habit1/cpu; "
        "it must have the configuration's VAE settings) instead of one trained by train_vae",
    )
    cli.add_argument(
        "--snapshots",
        type=int,
        default=0,
        metavar="N",
        help="also keep the weights at N evenly spaced steps (flow/snapshots/, for learning curves; default none)",
    )
    args = cli.parse_args(argv)
    config, generator = setup(args)
    run = run_dir(args.out, args.habit, config)
    vae = VAE(config.vae, config.latent_dim).to(args.device)
    try:
        # The VAE must match everything but the name and the flow's schedule (retuning the flow keeps the
        # VAE; a configuration with the same VAE settings, e.g. an ablation after cpu, adopts a copy of it).
        vae_dir = run / "vae" / CHECKPOINT_DIR
        if not (vae_dir / METADATA_FILE).is_file() and args.vae_from is not None:
            adopt_vae(args.vae_from, run, config)
            print(f"adopted the VAE of {args.vae_from}")
        if not (vae_dir / METADATA_FILE).is_file():
            donor = _vae_with_same_settings(args.out, args.habit, config)
            if donor is not None:
                shutil.copytree(donor / "vae", run / "vae")  # its checkpoint keeps the donor's name: provenance
                print(f"reusing the VAE of {donor} (the same VAE settings as {config.name})")
        vae_expected = _usable_vae_config(config, read_checkpoint_config(vae_dir))
        statistics = load_checkpoint(vae_dir, {"vae": vae}, expected_config=vae_expected).latent_statistics
        size = config.flow_training.batch_size
        # One scene per sample and a fixed size, so validation losses compare across configurations.
        validation = fixed_batches(args.data, args.habit, "val", VALIDATION_BATCH_SIZE, VALIDATION_BATCHES, seed=1)
        train = batches(
            args.data,
            args.habit,
            "train",
            size,
            args.ranks.rng(args.seed + 1),
            config.flow_training.queries_per_scene,
            shard=args.ranks.shard,
        )
    except (CheckpointError, FileNotFoundError) as exc:
        print(
            f"error: {exc}; train the VAE first: python -m flowmaps.train_vae --habit {args.habit} "
            f"--config {args.config}",
            file=sys.stderr,
        )
        return 2
    if statistics is None:
        print(f"error: {run / 'vae'} holds no latent statistics; rerun python -m flowmaps.train_vae", file=sys.stderr)
        return 2
    network = FlowMapsNetwork(config.network, config.latent_dim).to(args.device)
    train_flow(
        network,
        vae,
        statistics,
        config,
        train,
        run / "flow",
        generator,
        validation_batches=lambda: validation,
        resume=not args.no_resume,
        ranks=args.ranks,
        snapshot_every=config.flow_training.iterations // args.snapshots if args.snapshots > 0 else None,
    )
    if args.ranks.main:
        print(f"flow checkpoint: {run / 'flow' / CHECKPOINT_DIR}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
