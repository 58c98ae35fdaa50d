"""HOMER (Patel & Chernova, CoRL 2022): the Graph Translator Network as a learned receptacle-level baseline.

    python -m eval.methods.homer train --habit 1 [--data data] [--out checkpoints] [--steps N]
    python -m eval.methods.homer accuracy --habit 1 [--data data] [--checkpoints checkpoints]

The network (as in the public code). Nodes are the home's receptacles, then its dynamic objects,
padded to `MAX_TOKENS` = 32; node features are one-hot catalog classes (17 receptacle + 41 object
classes, so one model serves every home) plus, for receptacles, a one-hot room type (see deviations).
The dense adjacency E [N, N] holds e_ij = 1 when node i stands on node j in the scene at tau (every
object on its receptacle; a Plate/Pot/Box on its furniture). Then
    x_ij   = MLP_inf([n_i, n_j, e_ij])                         Linear(2n+1, 20)-ReLU-Linear(20, 20)
    M(w)_ij = [sum_k w_ik x_ik, sum_k w_ki x_ki, sum_k w_kj x_kj, sum_k w_jk x_jk, x_ij, c]
              (from-from, from-to, to-to, to-from messages, the edge's own influence, the context c)
    a_ij   = MLP_imp(M(E)_ij)                                   edge importance, Linear(->20)-ReLU-Linear(20, 1)
    l_ij   = MLP_edge(M(a)_ij)                                  edge logits, same shape
Immovable edges get -inf: every row of a receptacle (receptacle -> anything), object -> object,
object -> a receptacle it is not compatible with (`sim.homespec.is_compatible`: catalog compatibility,
room type, and the footprint fitting on the surface), and padding. A softmax over each object's row
gives p(parent); the loss is the cross-entropy against the true parent, averaged over every object
of the scene (HOMER's loss over all dynamic nodes), Adam lr 1e-3.

Horizon handling: conditioned, not rolled out. The benchmark asks for the receptacle at tau_f given
the scene at tau, with horizons from 1 h to four weeks. Rolling HOMER's one-step (1 h) model forward
up to 671 times would need the whole graph distribution (the objects' places are coupled through the
shared activity), or a sampled / argmax roll-out whose errors compound, and each step is trained on a
distribution (consecutive hours, mostly "nothing moved") very unlike long horizons. Instead the
time context c holds sine features of both clock times and of the horizon, and the network is trained
directly on (scene at tau, parents at tau_f) pairs drawn like the data set's stream (tau uniform in
[0, T-2], tau_f uniform in (tau, T-1]), which is also how the evaluation draws its pairs. One forward
pass answers any horizon, so the cost is that of HOMER's one step.

Time context (34 values): HOMER's "sine_informed" sin/cos at periods [10, 30, 60, 180, 360, 720, 1440]
minutes (14 values) of the clock at tau, plus sin/cos at one week (10080 min: the habits differ on
weekends), the same 16 for tau_f, and log(h) / log(T), h / T for the horizon h = tau_f - tau hours.
(At whole hours the 10/30/60-minute features are constant; they are kept as published.)

Deviations from the paper, all stated: (1) horizon conditioning as above (the paper predicts one step
ahead with the clock of the current step only); (2) the week period and the room-type features are
extra (a cross-home model needs something to tell apart two side tables beyond the edges, and the
published one-hot *node ids* only make sense for one fixed household); (3) batches of
`batch_homes` scenes per step for `steps` steps (default 64 x 6000 = 384k scenes drawn from the 2706
train homes, about 4.6M object targets, sized to train in <= 10 minutes on one core) instead of batch 1
for 50 epochs;
(4) no node update / class head (HOMER's node-feature branch is unused for location prediction).
The importance a_ij is used raw (no sigmoid), as in the public code; the importance of pairs involving
padding is zeroed so padding never sends messages.

Checkpoints (flowmaps.checkpoints' safetensors + JSON layout, no pickle): <out>/habit<h>/homer/.
Training resumes from that directory when its configuration matches (the optimiser moments and the
numpy generator state are saved with it); `--fresh` starts over.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor, nn

from eval.methods.base import ReceptacleMethod, find_method_checkpoint
from eval.protocol import Query
from sim import catalog
from sim.homespec import MAX_OBJECTS, MAX_TOKENS, HomeSpec, is_compatible

PERIODS_MINUTES = (10, 30, 60, 180, 360, 720, 1440)  # HOMER's "sine_informed" context
WEEK_MINUTES = 7 * 1440
HORIZON_HOURS = 672  # sim.habits.T: four weeks of hourly steps
N_REC_CLASSES = len(catalog.RECEPTACLE_CLASSES)
N_OBJ_CLASSES = len(catalog.OBJECT_CLASSES)
N_ROOM_TYPES = len(catalog.ROOM_TYPES)
DEFAULT_STEPS = 6000
DEFAULT_BATCH = 64


# ----------------------------------------------------------------------------------------------------------------
# Configuration
# ----------------------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class HomerConfig:
    """Everything that fixes a HOMER model and its training run (stored in checkpoint.json)."""

    habit: int = 1
    kind: str = "homer"
    max_nodes: int = MAX_TOKENS
    hidden: int = 20
    room_features: bool = True
    week_features: bool = True
    horizon: str = "conditioned"
    steps: int = DEFAULT_STEPS
    batch_homes: int = DEFAULT_BATCH
    lr: float = 1e-3
    seed: int = 0

    @property
    def node_features(self) -> int:
        return N_REC_CLASSES + N_OBJ_CLASSES + (N_ROOM_TYPES if self.room_features else 0)

    @property
    def clock_features(self) -> int:
        return 2 * len(PERIODS_MINUTES) + (2 if self.week_features else 0)

    @property
    def context_len(self) -> int:
        return 2 * self.clock_features + 2

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @staticmethod
    def from_dict(data: dict) -> "HomerConfig":
        """Inverse of `to_dict`; a foreign config (FlowMaps, say) or a changed field list raises ValueError."""
        if not isinstance(data, dict) or data.get("kind") != "homer":
            raise ValueError("not a HOMER configuration (no kind = 'homer')")
        expected = {f.name for f in dataclasses.fields(HomerConfig)}
        if set(data) != expected:
            raise ValueError(f"config fields differ from HomerConfig: missing {sorted(expected - set(data))}, "
                             f"unknown {sorted(set(data) - expected)}")
        config = HomerConfig(**data)
        if config.horizon != "conditioned":
            raise ValueError(f"unknown horizon handling {config.horizon!r}")
        return config


# ----------------------------------------------------------------------------------------------------------------
# Graphs and time context
# ----------------------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class HomeGraph:
    """A home's static part of the graph, padded to `max_nodes`: receptacles 0..n_rec-1, then objects."""

    n_rec: int
    n_obj: int
    nodes: np.ndarray  # [N, F] float32 node features
    static_edges: np.ndarray  # [N, N] float32: small receptacles on their furniture
    movable: np.ndarray  # [N, N] bool: object row -> compatible receptacle column

    @property
    def object_rows(self) -> np.ndarray:
        return self.n_rec + np.arange(self.n_obj)


def home_graph(home: HomeSpec, config: HomerConfig) -> HomeGraph:
    n_rec, n_obj = len(home.receptacles), len(home.objects)
    n = config.max_nodes
    if n_rec + n_obj > n:
        raise ValueError(f"home {home.seed}: {n_rec} receptacles + {n_obj} objects exceed {n} graph nodes")
    nodes = np.zeros((n, config.node_features), dtype=np.float32)
    static = np.zeros((n, n), dtype=np.float32)
    movable = np.zeros((n, n), dtype=bool)
    for r in home.receptacles:
        nodes[r.index, catalog.RECEPTACLE_ID[r.cls]] = 1.0
        if config.room_features:
            nodes[r.index, N_REC_CLASSES + N_OBJ_CLASSES + catalog.ROOM_TYPES.index(home.rooms[r.room].type)] = 1.0
        if r.parent >= 0:
            static[r.index, r.parent] = 1.0
    for k, o in enumerate(home.objects):
        nodes[n_rec + k, N_REC_CLASSES + catalog.OBJECT_ID[o.cls]] = 1.0
        for r in home.receptacles:
            movable[n_rec + k, r.index] = is_compatible(home, o.cls, o.size, r)
    return HomeGraph(n_rec, n_obj, nodes, static, movable)


def clock_features(hours: np.ndarray, config: HomerConfig) -> np.ndarray:
    """sin/cos of the clock (minutes since Monday 00:00) at HOMER's periods (and one week): [B, 14 or 16]."""
    minutes = np.asarray(hours, dtype=np.float64)[:, None] * 60.0
    periods = np.array(PERIODS_MINUTES + ((WEEK_MINUTES,) if config.week_features else ()), dtype=np.float64)
    phase = 2 * np.pi * minutes / periods
    return np.concatenate([np.sin(phase), np.cos(phase)], axis=1)


def time_context(tau, tau_f, config: HomerConfig) -> np.ndarray:
    """The context c [B, context_len]: clock features at tau and tau_f, log and linear horizon."""
    tau, tau_f = np.atleast_1d(np.asarray(tau)), np.atleast_1d(np.asarray(tau_f))
    horizon = (tau_f - tau).astype(np.float64)
    if (horizon < 1).any():
        raise ValueError("need tau_f > tau")
    extra = np.stack([np.log(horizon) / np.log(HORIZON_HOURS), horizon / HORIZON_HOURS], axis=1)
    return np.concatenate([clock_features(tau, config), clock_features(tau_f, config), extra], axis=1).astype(np.float32)


@dataclass
class GraphBatch:
    nodes: Tensor  # [B, N, F]
    edges: Tensor  # [B, N, N]
    context: Tensor  # [B, C]
    movable: Tensor  # [B, N, N] bool
    valid: Tensor  # [B, N] bool
    targets: Tensor | None = None  # [B, N] long: parent column of each object row at tau_f, -100 elsewhere


class HomeTable:
    """Graphs and trajectories of many homes stacked into padded arrays, for vectorised batches."""

    def __init__(self, graphs: list[HomeGraph], assignments: list[np.ndarray]):
        n = graphs[0].nodes.shape[0]
        steps = assignments[0].shape[0]
        self.nodes = np.stack([g.nodes for g in graphs])
        self.static = np.stack([g.static_edges for g in graphs])
        self.movable = np.stack([g.movable for g in graphs])
        self.n_rec = np.array([g.n_rec for g in graphs])
        self.n_obj = np.array([g.n_obj for g in graphs])
        self.assignment = np.zeros((len(graphs), steps, MAX_OBJECTS), dtype=np.int16)
        for h, a in enumerate(assignments):
            self.assignment[h, :, : a.shape[1]] = a
        self.valid = np.arange(n)[None] < (self.n_rec + self.n_obj)[:, None]
        self.steps = steps

    def __len__(self) -> int:
        return len(self.n_rec)

    def batch(self, homes: np.ndarray, tau: np.ndarray, tau_f: np.ndarray, config: HomerConfig,
              scenes: np.ndarray | None = None) -> GraphBatch:
        """Scenes of `homes` at `tau` for the horizon tau_f; with `scenes` [B, MAX_OBJECTS] given (inference)
        those are the scenes and there are no targets, else the stored trajectory gives both."""
        b = len(homes)
        n = self.nodes.shape[1]
        edges = self.static[homes].copy()
        k = np.arange(MAX_OBJECTS)
        has = k[None] < self.n_obj[homes][:, None]  # [B, MAX_OBJECTS]
        rows = self.n_rec[homes][:, None] + k[None]
        bi = np.broadcast_to(np.arange(b)[:, None], has.shape)
        scene = self.assignment[homes, tau] if scenes is None else scenes
        edges[bi[has], rows[has], scene[has]] = 1.0
        targets = None
        if scenes is None:
            t = np.full((b, n), -100, dtype=np.int64)
            t[bi[has], rows[has]] = self.assignment[homes, tau_f][has]
            targets = torch.from_numpy(t)
        context = time_context(tau, tau_f, config)
        return GraphBatch(torch.from_numpy(self.nodes[homes]), torch.from_numpy(edges), torch.from_numpy(context),
                          torch.from_numpy(self.movable[homes]), torch.from_numpy(self.valid[homes]), targets)


# ----------------------------------------------------------------------------------------------------------------
# The Graph Translator Network
# ----------------------------------------------------------------------------------------------------------------

def _linear_of_parts(layer: nn.Linear, parts: list[Tensor]) -> Tensor:
    """layer(cat(parts, -1)) for parts that broadcast against each other (per-node parts stay [B, N, 1, d]):
    the same numbers as concatenating the repeated tensors, without building the [B, N, N, 2n+1] input."""
    out, start = layer.bias, 0
    for part in parts:
        width = part.shape[-1]
        out = out + part @ layer.weight[:, start:start + width].T
        start += width
    if start != layer.in_features:
        raise ValueError(f"parts give {start} inputs, the layer takes {layer.in_features}")
    return out


def _mlp_of_parts(mlp: nn.Sequential, parts: list[Tensor]) -> Tensor:
    return mlp[2](mlp[1](_linear_of_parts(mlp[0], parts)))


class GraphTranslator(nn.Module):
    """HOMER's Graph Translator Network (one graph step, edge importance 'predicted')."""

    def __init__(self, node_features: int, context_len: int, hidden: int = 20):
        super().__init__()
        self.node_features, self.context_len, self.hidden = node_features, context_len, hidden
        update_in = 5 * hidden + context_len
        self.mlp_influence = nn.Sequential(nn.Linear(2 * node_features + 1, hidden), nn.ReLU(), nn.Linear(hidden, hidden))
        self.mlp_update_importance = nn.Sequential(nn.Linear(update_in, hidden), nn.ReLU(), nn.Linear(hidden, 1))
        self.mlp_update_edges = nn.Sequential(nn.Linear(update_in, hidden), nn.ReLU(), nn.Linear(hidden, 1))

    def _messages(self, influence: Tensor, weights: Tensor, context: Tensor) -> list[Tensor]:
        """[from-from, from-to, to-to, to-from, own influence, context] for every edge (i, j), as broadcastable parts."""
        masked = influence * weights.unsqueeze(-1)
        outgoing = masked.sum(dim=2)  # [B, N, H]: sum_k w_ik x_ik
        incoming = masked.sum(dim=1)  # [B, N, H]: sum_k w_ki x_ki
        return [outgoing.unsqueeze(2), incoming.unsqueeze(2), incoming.unsqueeze(1), outgoing.unsqueeze(1),
                influence, context[:, None, None, :]]

    def forward(self, nodes: Tensor, edges: Tensor, context: Tensor, movable: Tensor, valid: Tensor) -> Tensor:
        """Edge logits [B, N, N], -inf on every immovable edge."""
        influence = _mlp_of_parts(self.mlp_influence, [nodes.unsqueeze(2), nodes.unsqueeze(1), edges.unsqueeze(-1)])
        pair_valid = (valid.unsqueeze(2) & valid.unsqueeze(1)).to(influence.dtype)
        importance = _mlp_of_parts(self.mlp_update_importance, self._messages(influence, edges, context)).squeeze(-1)
        importance = importance * pair_valid
        logits = _mlp_of_parts(self.mlp_update_edges, self._messages(influence, importance, context)).squeeze(-1)
        return logits.masked_fill(~movable, float("-inf"))

    def run(self, batch: GraphBatch) -> Tensor:
        return self(batch.nodes, batch.edges, batch.context, batch.movable, batch.valid)


def location_loss(logits: Tensor, targets: Tensor) -> Tensor:
    """Mean cross-entropy of the true parent over every object row (rows with target -100 are skipped)."""
    rows = targets >= 0
    return nn.functional.cross_entropy(logits[rows], targets[rows])


def parent_probabilities(logits: Tensor, movable: Tensor) -> Tensor:
    """Softmax over each row's movable edges; rows without any (receptacles, padding) are all zero."""
    has = movable.any(-1, keepdim=True)
    masked = logits.masked_fill(~movable, float("-inf"))
    probs = torch.softmax(torch.where(has, masked, torch.zeros_like(masked)), -1)
    return torch.where(movable, probs, torch.zeros_like(probs))


def build_model(config: HomerConfig) -> GraphTranslator:
    """The network with its initial weights drawn from a generator seeded by the config (global RNG untouched)."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(config.seed)
        return GraphTranslator(config.node_features, config.context_len, config.hidden)


# ----------------------------------------------------------------------------------------------------------------
# Checkpoints
# ----------------------------------------------------------------------------------------------------------------

def checkpoint_dir(root: Path, habit: int) -> Path:
    return Path(root) / f"habit{habit}" / "homer"


def find_homer_checkpoint(roots, habit: int) -> Path:
    """<root>/habit<h>/homer under the first root that holds a checkpoint."""
    return find_method_checkpoint(roots, habit, "homer")


def save_homer(directory: Path, model: GraphTranslator, config: HomerConfig, step: int,
               optimizer: torch.optim.Optimizer | None = None, info: dict | None = None) -> Path:
    from flowmaps.checkpoints import save_checkpoint

    return save_checkpoint(directory, config, {"network": model}, step, optimizer=optimizer, info=info)


def load_homer(directory: str | Path, optimizer: torch.optim.Optimizer | None = None):
    """(model, checkpoint) from a checkpoint directory, the optimiser too when one is given (to resume);
    FileNotFoundError / CheckpointError name the path."""
    from flowmaps.checkpoints import METADATA_FILE, load_checkpoint, read_checkpoint_config

    directory = Path(directory)
    if not (directory / METADATA_FILE).is_file():
        raise FileNotFoundError(f"{directory}: no HOMER checkpoint there (no {METADATA_FILE}); train one with "
                                f"`python -m eval.methods.homer train --habit <h>`")
    model = build_model(read_checkpoint_config(directory, HomerConfig))
    checkpoint = load_checkpoint(directory, {"network": model}, config_cls=HomerConfig, optimizer=optimizer)
    return model.eval(), checkpoint


# ----------------------------------------------------------------------------------------------------------------
# The method
# ----------------------------------------------------------------------------------------------------------------

class Homer(ReceptacleMethod):
    """p(receptacle at tau_f | scene at tau, tau, tau_f) from the Graph Translator Network."""

    name = "homer"

    def __init__(self, model: GraphTranslator, config: HomerConfig):
        self.model, self.config = model.eval(), config
        self._homes: dict[int, tuple[HomeSpec, HomeTable]] = {}
        self._scenes: dict[tuple, np.ndarray] = {}  # (home, tau, tau_f, scene) -> [n_obj, n_rec]

    @classmethod
    def from_checkpoint(cls, path: str | Path) -> "Homer":
        model, checkpoint = load_homer(path)
        config = checkpoint.config
        return cls(model, config)

    @classmethod
    def for_habit(cls, roots, habit: int) -> "Homer":
        return cls.from_checkpoint(find_homer_checkpoint(roots, habit))

    def _table(self, home: HomeSpec) -> HomeTable:
        cached = self._homes.get(home.seed)
        if cached is None or not (cached[0] is home or cached[0] == home):
            if len(self._homes) > 64:
                self._homes.clear()
            cached = (home, HomeTable([home_graph(home, self.config)], [np.zeros((1, len(home.objects)), np.int16)]))
            self._homes[home.seed] = cached
        return cached[1]

    def scene_probabilities(self, home: HomeSpec, assignment: np.ndarray, tau: int, tau_f: int) -> np.ndarray:
        """[n_obj, n_rec] parent probabilities at tau_f of every object of the scene at tau."""
        table = self._table(home)
        key = (home.seed, tau, tau_f, np.asarray(assignment).tobytes())
        if key not in self._scenes:
            scene = np.zeros((1, MAX_OBJECTS), dtype=np.int64)
            scene[0, : len(home.objects)] = assignment
            batch = table.batch(np.zeros(1, dtype=np.int64), np.array([tau]), np.array([tau_f]), self.config, scene)
            with torch.no_grad():
                probs = parent_probabilities(self.model.run(batch), batch.movable)[0].numpy().astype(np.float64)
            n_rec = table.n_rec[0]
            if len(self._scenes) >= 256:  # the distributional protocol asks 30 (tau, tau_f) pairs per object
                self._scenes.clear()
            self._scenes[key] = probs[n_rec:n_rec + len(home.objects), :n_rec]
        return self._scenes[key]

    def receptacle_probabilities(self, query: Query) -> tuple[np.ndarray, np.ndarray]:
        probs = self.scene_probabilities(query.home, query.assignment, query.tau, query.tau_f)[query.target]
        return np.arange(len(query.home.receptacles)), probs / probs.sum()


# ----------------------------------------------------------------------------------------------------------------
# Training
# ----------------------------------------------------------------------------------------------------------------

def load_table(data: Path, habit: int, split: str, config: HomerConfig, limit: int | None = None,
               seeds: list[int] | None = None, progress: bool = True) -> HomeTable:
    from tqdm import tqdm

    from sim.dataset import home_path, load_home, split_files

    files = [home_path(data, habit, split, s) for s in seeds] if seeds is not None else split_files(data, habit, split)
    files = files[:limit] if limit else files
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


def train_step(model: GraphTranslator, optimizer: torch.optim.Optimizer, batch: GraphBatch) -> float:
    model.train()
    loss = location_loss(model.run(batch), batch.targets)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()
    return float(loss.detach())


def train(data: Path, habit: int, out: Path, steps: int = DEFAULT_STEPS, batch_homes: int = DEFAULT_BATCH,
          seed: int = 0, fresh: bool = False, save_every: int = 500, limit_homes: int | None = None,
          progress: bool = True) -> Path:
    """Train one cross-home model on a habit's train split; deterministic given `seed`; resumes from `out`."""
    from tqdm import tqdm

    torch.set_num_threads(1)
    config = HomerConfig(habit=habit, steps=steps, batch_homes=batch_homes, seed=seed)
    directory = checkpoint_dir(out, habit)
    model = build_model(config)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    rng = np.random.default_rng([seed, habit])
    start, seconds, cpu_seconds = 0, 0.0, 0.0
    if not fresh and (directory / "checkpoint.json").is_file():
        start, seconds, cpu_seconds = _resume(directory, config, model, optimizer, rng)
        if start >= steps:
            print(f"{directory}: already trained for {start} steps; pass --fresh to retrain")
            return directory
    table = load_table(data, habit, "train", config, limit=limit_homes, progress=progress)
    began, began_cpu = time.perf_counter(), time.process_time()
    running = None

    def info(loss: float) -> dict:
        return {"rng_state": rng.bit_generator.state, "train_homes": len(table), "loss": loss,
                "train_seconds": round(seconds + time.perf_counter() - began, 1),
                "train_cpu_seconds": round(cpu_seconds + time.process_time() - began_cpu, 1), "data": str(data)}

    with tqdm(total=steps, initial=start, desc=f"homer habit {habit}", unit="step", disable=not progress) as bar:
        for step in range(start, steps):
            loss = train_step(model, optimizer, draw_batch(table, rng, batch_homes, config))
            running = loss if running is None else 0.98 * running + 0.02 * loss
            bar.update()
            bar.set_postfix(loss=f"{running:.3f}")
            if (step + 1) % save_every == 0 or step + 1 == steps:
                save_homer(directory, model, config, step + 1, optimizer, info(running))
    return directory


def _resume(directory: Path, config: HomerConfig, model, optimizer, rng) -> tuple[int, float, float]:
    from flowmaps.checkpoints import CheckpointError, read_checkpoint_config

    saved_config = read_checkpoint_config(directory, HomerConfig)
    same = {k: v for k, v in saved_config.to_dict().items() if k != "steps"} == \
        {k: v for k, v in config.to_dict().items() if k != "steps"}
    if not same:
        raise CheckpointError(f"{directory}: holds a HOMER run with another configuration "
                              f"({saved_config.to_dict()}); pass --fresh to overwrite it or choose another --out")
    saved, checkpoint = load_homer(directory, optimizer)
    model.load_state_dict(saved.state_dict())
    info = checkpoint.info
    rng.bit_generator.state = info["rng_state"]
    return checkpoint.step, float(info.get("train_seconds", 0.0)), float(info.get("train_cpu_seconds", 0.0))


# ----------------------------------------------------------------------------------------------------------------
# Receptacle accuracy on the minival homes
# ----------------------------------------------------------------------------------------------------------------

def rank_of(receptacles, probabilities, truth: int) -> float:
    """0-based rank of the true receptacle, ties broken by receptacle index (as `receptacle_goals` orders
    goals); inf when the method gives it no probability."""
    receptacles, probabilities = np.asarray(receptacles), np.asarray(probabilities)
    hit = np.flatnonzero(receptacles == truth)
    if len(hit) == 0 or probabilities[hit[0]] <= 0:
        return math.inf
    p = probabilities[hit[0]]
    return float(np.sum(probabilities > p) + np.sum((probabilities == p) & (receptacles < truth)))


HORIZON_BUCKETS = (("<=24h", 1, 24), ("1-7d", 25, 168), (">7d", 169, HORIZON_HOURS))


def accuracy(data: Path, habit: int, checkpoints, homes: int | None = None, max_pairs: int | None = None,
             progress: bool = True) -> dict:
    """Top-1 / top-5 receptacle accuracy at tau_f of HOMER, FreqPrior, LastSeen and OraclePosterior on the
    minival queries of eval/distributional.py (every object x `query_pairs(T)`)."""
    from tqdm import tqdm

    from eval.protocol import query_pairs
    from eval.protocol import query_at
    from eval.methods.baselines import LastSeen
    from eval.methods.priors import FreqPrior
    from sim.dataset import ensure_minival, home_path, load_home
    from sim.habits import posterior

    torch.set_num_threads(1)
    path = find_homer_checkpoint(checkpoints, habit)
    homer = Homer.from_checkpoint(path)
    freq = FreqPrior(data, habit, checkpoints[0] if isinstance(checkpoints, list) else checkpoints)
    last_seen = LastSeen(freq)
    seeds = ensure_minival(data, habit)[:homes]
    names = ("homer", "freqprior", "last_seen", "oracle_posterior")
    ranks: dict[str, list[float]] = {name: [] for name in names}
    horizons: list[int] = []
    rng = np.random.default_rng(0)
    for seed in tqdm(seeds, desc=f"habit {habit} minival", unit="home", disable=not progress):
        record = load_home(home_path(data, habit, "val", seed))
        home = record.home
        pairs = query_pairs(len(record.assignment))[:max_pairs]
        for target in range(len(home.objects)):
            for tau, tau_f in pairs:
                query = query_at(home, habit, record.assignment, record.boxes, target, tau, tau_f)
                truth = int(record.assignment[tau_f, target])
                ranks["homer"].append(rank_of(*homer.receptacle_probabilities(query), truth))
                ranks["freqprior"].append(rank_of(*freq.receptacle_probabilities(query), truth))
                order = [g.receptacle for g in last_seen.goals(query, np.zeros(2), rng).goals]
                ranks["last_seen"].append(float(order.index(truth)) if truth in order else math.inf)
                ranks["oracle_posterior"].append(rank_of(*posterior(home, habit, query.target_class, query.assignment,
                                                                    tau, tau_f), truth))
                horizons.append(tau_f - tau)
    horizons_arr = np.array(horizons)

    def scores(mask) -> dict:
        return {name: {"top1": float(np.mean(np.array(ranks[name])[mask] < 1)),
                       "top5": float(np.mean(np.array(ranks[name])[mask] < 5))} for name in names}

    metadata = json.loads((path / "checkpoint.json").read_text())
    return {"habit": habit, "homes": len(seeds), "queries": len(horizons), "checkpoint": str(path),
            "checkpoint_step": metadata["step"], "train_seconds": metadata["info"].get("train_seconds"),
            "train_cpu_seconds": metadata["info"].get("train_cpu_seconds"),
            "protocol": "eval/distributional.py queries: minival homes x every object x query_pairs(T); "
                        "ties broken by receptacle index; last_seen = eval.methods.baselines.LastSeen goal order",
            "methods": scores(np.ones(len(horizons), dtype=bool)),
            "by_horizon": {label: {"queries": int(((horizons_arr >= lo) & (horizons_arr <= hi)).sum()),
                                   **scores((horizons_arr >= lo) & (horizons_arr <= hi))}
                           for label, lo, hi in HORIZON_BUCKETS}}


def accuracy_table(result: dict) -> str:
    lines = [f"habit {result['habit']}: {result['queries']} queries on {result['homes']} minival homes",
             f"{'method':<18}{'top-1':>8}{'top-5':>8}" + "".join(f"{'top-1 ' + b:>14}" for b, _, _ in HORIZON_BUCKETS)]
    for name, s in result["methods"].items():
        lines.append(f"{name:<18}{100 * s['top1']:>7.1f}%{100 * s['top5']:>7.1f}%"
                     + "".join(f"{100 * result['by_horizon'][b][name]['top1']:>13.1f}%" for b, _, _ in HORIZON_BUCKETS))
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------------------------
# CLI
# ----------------------------------------------------------------------------------------------------------------

def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m eval.methods.homer", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    tr = sub.add_parser("train", help="train a cross-home HOMER model on a habit's train split")
    tr.add_argument("--habit", type=int, required=True, choices=(1, 2, 3))
    tr.add_argument("--data", type=Path, default=Path("data"))
    tr.add_argument("--out", type=Path, default=Path("checkpoints"), help="writes <out>/habit<h>/homer/")
    tr.add_argument("--steps", type=int, default=DEFAULT_STEPS, help=f"optimiser steps (default {DEFAULT_STEPS})")
    tr.add_argument("--batch", type=int, default=DEFAULT_BATCH, help=f"scenes per step (default {DEFAULT_BATCH})")
    tr.add_argument("--seed", type=int, default=0)
    tr.add_argument("--save-every", type=int, default=500)
    tr.add_argument("--homes", type=int, default=None, help="use only the first N train homes")
    tr.add_argument("--fresh", action="store_true", help="ignore an existing checkpoint and start over")
    ac = sub.add_parser("accuracy", help="top-1/top-5 receptacle accuracy on the minival queries")
    ac.add_argument("--habit", type=int, required=True, choices=(1, 2, 3))
    ac.add_argument("--data", type=Path, default=Path("data"))
    ac.add_argument("--checkpoints", type=Path, default=Path("checkpoints"))
    ac.add_argument("--homes", type=int, default=None, help="only the first N minival homes")
    ac.add_argument("--out", type=Path, default=None,
                    help="result JSON (default benchmarks/results/receptacle_accuracy_habit<h>_homer.json)")
    args = parser.parse_args(argv)
    from flowmaps.checkpoints import CheckpointError
    from sim.dataset import DataError

    try:
        if args.command == "train":
            if args.steps < 1 or args.batch < 1:
                print("error: --steps and --batch must be positive", file=sys.stderr)
                return 2
            began = time.perf_counter()
            directory = train(args.data, args.habit, args.out, args.steps, args.batch, args.seed, args.fresh,
                              args.save_every, args.homes)
            print(f"HOMER habit {args.habit}: {directory} ({time.perf_counter() - began:.0f} s this run)")
        else:
            result = accuracy(args.data, args.habit, [args.checkpoints], args.homes)
            out = args.out or Path("benchmarks/results") / f"receptacle_accuracy_habit{args.habit}_homer.json"
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps(result, indent=1) + "\n")
            print(accuracy_table(result))
            print(f"wrote {out}")
    except (FileNotFoundError, CheckpointError, DataError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
