"""`SGM`: the trained edge predictor behind the Method interface (receptacle-level, like FreqPrior)."""

from __future__ import annotations

from pathlib import Path

from sim.homespec import HomeSpec

import numpy as np
import torch

from eval.core.protocol import Query
from eval.methods.base import ReceptacleMethod
from eval.methods.registry import BuildContext, register
from eval.methods.sgm.graph import HomeLayout, SceneGraph, build_graph, home_layout
from eval.methods.sgm.model import SGMNetwork, collate
from eval.methods.sgm.train import load_network

GRAPHS_PER_FORWARD = 64
_LAYOUT_CACHE = 128


class SGM(ReceptacleMethod):
    """P(receptacle at tau_f) over the object's compatible receptacles: the network's sigmoid scores
    of the candidate edges, normalised to sum to 1. Sees the observation history up to tau."""

    name = "sgm"

    def __init__(self, network: SGMNetwork):
        self.network = network.eval()
        self.table = network.prior_table.numpy()
        self._layouts: dict[int, tuple[HomeSpec, HomeLayout]] = {}

    @staticmethod
    def from_checkpoint(path: str | Path) -> SGM:
        """Load checkpoints/habit<h>/sgm/ (or any SGM checkpoint directory); a bad one raises
        flowmaps.checkpoints.CheckpointError naming the path."""
        network, _ = load_network(path)
        sgm = SGM(network)
        sgm.checkpoints = (Path(path),)
        return sgm

    def layout(self, home: HomeSpec) -> HomeLayout:
        hit = self._layouts.get(id(home))
        if hit is None or hit[0] is not home:
            if len(self._layouts) >= _LAYOUT_CACHE:
                self._layouts.clear()
            hit = (home, home_layout(home, self.table))
            self._layouts[id(home)] = hit
        return hit[1]

    def probabilities_many(self, queries: list[Query]) -> list[tuple[np.ndarray, np.ndarray]]:
        """(receptacle indices, probabilities) per query; queries that share a scene graph (same home,
        history and tau_f) share one graph."""
        graphs: list[SceneGraph] = []
        index: dict[tuple, int] = {}
        rows = []
        for q in queries:
            history = np.asarray(q.history_assignment)
            if len(history) != q.tau + 1:
                raise ValueError(f"query history has {len(history)} hours, expected tau + 1 = {q.tau + 1}")
            key = (id(q.home), q.tau_f, history.shape, history.tobytes())
            if key not in index:
                index[key] = len(graphs)
                graphs.append(build_graph(self.layout(q.home), history, q.tau_f))
            rows.append((index[key], q.target))
        out: list[tuple[np.ndarray, np.ndarray] | None] = [None] * len(queries)
        with torch.no_grad():
            for start in range(0, len(graphs), GRAPHS_PER_FORWARD):
                end = min(start + GRAPHS_PER_FORWARD, len(graphs))
                members = [k for k, (g, _) in enumerate(rows) if start <= g < end]
                batch = collate(graphs[start:end], [(rows[k][0] - start, rows[k][1]) for k in members])
                scores = self.network(batch).double().numpy()
                for row, k in enumerate(members):
                    recs = batch.candidates[row]
                    s = scores[row, : len(recs)]
                    p = s / s.sum() if s.sum() > 0 else np.full(len(recs), 1.0 / len(recs))
                    out[k] = (recs.copy(), p)
        return out

    def receptacle_probabilities(self, query: Query) -> tuple[np.ndarray, np.ndarray]:
        return self.probabilities_many([query])[0]

    def sample_many(self, queries: list[Query], k: int, rng: np.random.Generator) -> list[np.ndarray]:
        return [self.draw(q, r, p, k, rng) for q, (r, p) in zip(queries, self.probabilities_many(queries))]


@register("sgm", SGM, tags=("objnav", "belief", "receptacle", "trained"), loads="<checkpoints>/habit<h>/sgm")
def build_sgm(context: BuildContext) -> SGM:
    from eval.methods.sgm.train import find_checkpoint

    return SGM.from_checkpoint(find_checkpoint(list(context.checkpoints), context.habit))
