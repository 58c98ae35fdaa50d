"""Training one cross-home HOMER model per habit, and its checkpoints (flowmaps.checkpoints' safetensors +
JSON layout, no pickle) in <root>/habit<h>/homer/.

Training resumes from that directory when its configuration matches (the optimiser moments and the
numpy generator state are saved with it); `fresh=True` (`--fresh`) starts over.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch

from eval.methods.base import find_method_checkpoint
from eval.methods.homer.config import DEFAULT_BATCH, DEFAULT_STEPS, HomerConfig
from eval.methods.homer.graph import GraphBatch, HomeTable, home_graph
from eval.methods.homer.model import GraphTranslator, build_model, location_loss
from flowmaps.distributed import SINGLE, Ranks, average_gradients, barrier, init_ranks


def checkpoint_dir(root: Path, habit: int) -> Path:
    return Path(root) / f"habit{habit}" / "homer"


def find_homer_checkpoint(roots, habit: int) -> Path:
    """<root>/habit<h>/homer under the first root that holds a checkpoint."""
    return find_method_checkpoint(roots, habit, "homer")


def save_homer(
    directory: Path,
    model: GraphTranslator,
    config: HomerConfig,
    step: int,
    optimizer: torch.optim.Optimizer | None = None,
    info: dict | None = None,
) -> Path:
    from flowmaps.checkpoints import save_checkpoint

    return save_checkpoint(directory, config, {"network": model}, step, optimizer=optimizer, info=info)


def load_homer(directory: str | Path, optimizer: torch.optim.Optimizer | None = None):
    """(model, checkpoint) from a checkpoint directory, the optimiser too when one is given (to resume);
    FileNotFoundError / CheckpointError name the path."""
    from flowmaps.checkpoints import METADATA_FILE, load_checkpoint, read_checkpoint_config

    directory = Path(directory)
    if not (directory / METADATA_FILE).is_file():
        raise FileNotFoundError(
            f"{directory}: no HOMER checkpoint there (no {METADATA_FILE}); train one with "
            f"`python -m eval.methods.homer train --habit <h>`"
        )
    model = build_model(read_checkpoint_config(directory, HomerConfig))
    checkpoint = load_checkpoint(directory, {"network": model}, config_cls=HomerConfig, optimizer=optimizer)
    return model.eval(), checkpoint


def load_table(
    data: Path,
    habit: int,
    split: str,
    config: HomerConfig,
    limit: int | None = None,
    seeds: list[int] | None = None,
    progress: bool = True,
    shard: tuple[int, int] = (0, 1),
) -> HomeTable:
    """The split's homes (the first `limit`; with `shard` = (k, n), every n-th of them from the k-th)."""
    from sim.dataset import home_path, load_home, split_files

    from tqdm import tqdm

    files = [home_path(data, habit, split, s) for s in seeds] if seeds is not None else split_files(data, habit, split)
    files = (files[:limit] if limit else files)[shard[0] :: shard[1]]
    graphs, assignments = [], []
    for path in tqdm(files, desc=f"habit {habit} {split} homes", unit="home", disable=not progress):
        record = load_home(path)
        graph = home_graph(record.home, config)
        if not graph.movable[graph.object_rows[None], record.assignment.astype(np.int64)].all():
            raise ValueError(f"{path}: an object stands on a receptacle the compatibility mask excludes")
        graphs.append(graph)
        assignments.append(record.assignment)
    return HomeTable(graphs, assignments)


def draw_batch(table: HomeTable, rng: np.random.Generator, size: int, config: HomerConfig) -> GraphBatch:
    """`size` scenes: a uniform home, tau uniform in [0, T-2], tau_f uniform in (tau, T-1] (the data set's stream)."""
    homes = rng.integers(len(table), size=size)
    tau = rng.integers(0, table.steps - 1, size=size)
    tau_f = rng.integers(tau + 1, table.steps)
    return table.batch(homes, tau, tau_f, config)


def train_step(
    model: GraphTranslator, optimizer: torch.optim.Optimizer, batch: GraphBatch, ranks: Ranks = SINGLE
) -> float:
    model.train()
    loss = location_loss(model.run(batch), batch.targets)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    average_gradients(model, ranks)
    optimizer.step()
    return float(loss.detach())


def train(
    data: Path,
    habit: int,
    out: Path,
    steps: int = DEFAULT_STEPS,
    batch_homes: int = DEFAULT_BATCH,
    seed: int = 0,
    fresh: bool = False,
    save_every: int = 500,
    limit_homes: int | None = None,
    progress: bool = True,
    room_features: bool = True,
) -> Path:
    """Train one cross-home model on a habit's train split; deterministic given `seed`; resumes from `out`.
    Under torchrun, data-parallel (flowmaps.distributed): each rank its shard of the homes, gradients
    averaged, rank 0 saves. `room_features=False` leaves the receptacles' room types out of the node
    features (a diagnosis: what the room tells the model)."""
    from tqdm import tqdm

    torch.set_num_threads(1)
    ranks = init_ranks(torch.device("cpu"))
    config = HomerConfig(habit=habit, steps=steps, batch_homes=batch_homes, seed=seed, room_features=room_features)
    directory = checkpoint_dir(out, habit)
    model = build_model(config)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    rng = ranks.rng([seed, habit])
    start, seconds, cpu_seconds = 0, 0.0, 0.0
    if not fresh and (directory / "checkpoint.json").is_file():
        start, seconds, cpu_seconds = _resume(directory, config, model, optimizer, rng)
        if ranks.rank:  # rank 0's saved stream, folded with the rank and the step
            rng = np.random.default_rng([seed, habit, ranks.rank, start])
        if start >= steps:
            print(f"{directory}: already trained for {start} steps; pass --fresh to retrain")
            return directory
    table = load_table(
        data, habit, "train", config, limit=limit_homes, progress=progress and ranks.main, shard=ranks.shard
    )
    began, began_cpu = time.perf_counter(), time.process_time()
    running = None

    def info(loss: float) -> dict:
        return {
            "rng_state": rng.bit_generator.state,
            "train_homes": len(table) * ranks.world,
            "loss": loss,
            "ranks": ranks.world,
            "batch_per_rank": batch_homes,
            "effective_batch": batch_homes * ranks.world,
            "train_seconds": round(seconds + time.perf_counter() - began, 1),
            "train_cpu_seconds": round(cpu_seconds + time.process_time() - began_cpu, 1),
            "data": str(data),
        }

    with tqdm(
        total=steps, initial=start, desc=f"homer habit {habit}", unit="step", disable=not progress or not ranks.main
    ) as bar:
        for step in range(start, steps):
            loss = train_step(model, optimizer, draw_batch(table, rng, batch_homes, config), ranks)
            running = loss if running is None else 0.98 * running + 0.02 * loss
            bar.update()
            bar.set_postfix(loss=f"{running:.3f}")
            if ((step + 1) % save_every == 0 or step + 1 == steps) and ranks.main:
                save_homer(directory, model, config, step + 1, optimizer, info(running))
    barrier(ranks)
    return directory


def _resume(directory: Path, config: HomerConfig, model, optimizer, rng) -> tuple[int, float, float]:
    from flowmaps.checkpoints import CheckpointError, read_checkpoint_config

    saved_config = read_checkpoint_config(directory, HomerConfig)
    same = {k: v for k, v in saved_config.to_dict().items() if k != "steps"} == {
        k: v for k, v in config.to_dict().items() if k != "steps"
    }
    if not same:
        raise CheckpointError(
            f"{directory}: holds a HOMER run with another configuration "
            f"({saved_config.to_dict()}); pass --fresh to overwrite it or choose another --out"
        )
    saved, checkpoint = load_homer(directory, optimizer)
    model.load_state_dict(saved.state_dict())
    info = checkpoint.info
    rng.bit_generator.state = info["rng_state"]
    return checkpoint.step, float(info.get("train_seconds", 0.0)), float(info.get("train_cpu_seconds", 0.0))
