"""Training the cross-home SGM model of a habit, and its checkpoints (flowmaps.checkpoints format).

A training graph is one train home's scene graph at tau asked about tau_f, with tau uniform in
[0, T - 2] and tau_f uniform in (tau, T - 1] (the data set's stream, `sim.dataset.samples_at_one_tau`);
every object of the home is a query (its candidate receptacles, the label being the receptacle at
tau_f). A batch holds `graphs_per_batch` = 16 graphs (about 180 queries; the reference uses batch 200).
Homes come from a pool of loaded train homes, one swapped for a random other file every step.
Everything random comes from one numpy Generator seeded by (seed, habit) and, for the initial
weights and dropout, torch's generator seeded with `seed` inside `torch.random.fork_rng` (the
caller's torch stream is left as it was): the same seed gives the same weights.

Length: the reference trains 25 epochs of its data set (batch 200); here the default is
`SGMConfig.steps` = 4000 batches of about 180 queries (about 0.7M (history, tau_f) query examples
drawn from the 2706 train homes), about 8 minutes of one core: habit 1 took 481 CPU-seconds at one
thread (about 9 steps/s when the core is free). `stats` reports wall and CPU seconds.
"""

from __future__ import annotations

import time
from pathlib import Path

from sim.dataset import load_freq_prior, load_home, split_files

import numpy as np
import torch
from tqdm import tqdm

from eval.methods.sgm.graph import HomeLayout, SceneGraph, build_graph, home_layout
from eval.methods.sgm.model import SGMConfig, SGMNetwork, collate, weighted_bce
from flowmaps.checkpoints import (
    METADATA_FILE,
    CheckpointError,
    checkpoint_tensors,
    load_checkpoint,
    read_checkpoint_config,
    save_checkpoint,
)
from flowmaps.distributed import average_gradients, barrier, init_ranks

POOL_SIZE = 256


def checkpoint_dir(root: Path, habit: int) -> Path:
    return Path(root) / f"habit{habit}" / "sgm"


def find_checkpoint(roots, habit: int) -> Path:
    """<root>/habit<h>/sgm under the first root (a path or a list of them) that has one."""
    from eval.methods.base import find_method_checkpoint

    return find_method_checkpoint(roots, habit, "sgm", METADATA_FILE)


class HomePool:
    """`size` loaded train homes (layout + assignment); `refresh` swaps one for a random file."""

    def __init__(self, files: list[Path], prior_table: np.ndarray, rng: np.random.Generator, size: int = POOL_SIZE):
        self.files, self.table, self.rng = files, prior_table, rng
        picks = rng.choice(len(files), size=min(size, len(files)), replace=False)
        self.entries = [self._load(files[int(k)]) for k in picks]

    def _load(self, path: Path) -> tuple[HomeLayout, np.ndarray]:
        record = load_home(path)
        return home_layout(record.home, self.table), record.assignment.astype(np.int64)

    def refresh(self) -> None:
        self.entries[int(self.rng.integers(len(self.entries)))] = self._load(
            self.files[int(self.rng.integers(len(self.files)))]
        )

    def draw(self) -> tuple[HomeLayout, np.ndarray]:
        return self.entries[int(self.rng.integers(len(self.entries)))]


def sample_batch(pool: HomePool, rng: np.random.Generator, n_graphs: int):
    """(graphs, queries (graph, object), targets): every object of n_graphs random (home, tau, tau_f)."""
    graphs: list[SceneGraph] = []
    queries, targets = [], []
    for g in range(n_graphs):
        layout, assignment = pool.draw()
        T = len(assignment)
        tau = int(rng.integers(0, T - 1))
        tau_f = int(rng.integers(tau + 1, T))
        graphs.append(build_graph(layout, assignment[: tau + 1], tau_f))
        queries += [(g, o) for o in range(layout.n_objects)]
        targets += [int(r) for r in assignment[tau_f]]
    return graphs, queries, targets


def train(
    data: Path,
    habit: int,
    config: SGMConfig,
    out: Path | None = None,
    progress: bool = True,
    pool_size: int = POOL_SIZE,
) -> tuple[SGMNetwork, dict]:
    """Train on the habit's train split; with `out`, write the checkpoint there. Returns (network, stats).
    Under torchrun, data-parallel (flowmaps.distributed): each rank its shard of the homes, gradients
    averaged, rank 0 saves."""
    torch.set_num_threads(1)
    ranks = init_ranks(torch.device("cpu"))
    table = load_freq_prior(data, habit)
    files = split_files(data, habit, "train")[ranks.rank :: ranks.world]
    rng = ranks.rng([config.seed, habit])
    started, cpu_started = time.perf_counter(), time.process_time()
    losses = []
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(config.seed)
        network = SGMNetwork(config, table)
        network.train()
        optimizer = torch.optim.Adam(network.parameters(), lr=config.lr)
        pool = HomePool(files, table, rng, pool_size)
        bar = tqdm(range(config.steps), desc=f"sgm habit {habit}", unit="step", disable=not progress or not ranks.main)
        for step in bar:
            graphs, queries, targets = sample_batch(pool, rng, config.graphs_per_batch)
            batch = collate(graphs, queries, targets)
            loss = weighted_bce(network(batch), batch.labels, batch.mask)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            average_gradients(network, ranks)
            optimizer.step()
            losses.append(loss.item())
            pool.refresh()
            if step % 50 == 0:
                bar.set_postfix(loss=f"{np.mean(losses[-50:]):.4f}")
    network.eval()
    stats = {
        "steps": config.steps,
        "seconds": round(time.perf_counter() - started, 1),
        "cpu_seconds": round(time.process_time() - cpu_started, 1),
        "final_loss": float(np.mean(losses[-100:])) if losses else None,
        "train_homes": len(files) * ranks.world,
        **(
            {
                "ranks": ranks.world,
                "batch_per_rank": config.graphs_per_batch,
                "effective_batch": config.graphs_per_batch * ranks.world,
            }
            if ranks.world > 1
            else {}
        ),
    }
    if out is not None and ranks.main:
        save_checkpoint(
            out,
            config,
            {"network": network},
            config.steps,
            optimizer=optimizer,
            info={"method": "sgm", "habit": habit, "data": str(data), **stats},
        )
    barrier(ranks)
    return network, stats


def load_network(directory: str | Path) -> tuple[SGMNetwork, dict]:
    """The network of an SGM checkpoint and its checkpoint.json; errors name the path."""
    directory = Path(directory)
    if not directory.is_dir():
        raise CheckpointError(
            f"{directory}: no such SGM checkpoint directory; train one with "
            f"`python -m eval.methods.sgm train --habit <h>`"
        )
    network = SGMNetwork(read_checkpoint_config(directory, SGMConfig), np.zeros((0, 0)))
    tensors = checkpoint_tensors(directory)
    if "network.prior_table" in tensors:  # the table's shape comes from the checkpoint
        network.prior_table = torch.zeros_like(tensors["network.prior_table"])
    checkpoint = load_checkpoint(directory, {"network": network}, config_cls=SGMConfig)
    network.eval()
    return network, {"config": checkpoint.config.to_dict(), "step": checkpoint.step, "info": checkpoint.info}
