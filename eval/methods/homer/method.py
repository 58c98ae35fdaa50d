"""`Homer`: the trained Graph Translator Network behind the Method interface (receptacle-level)."""

from __future__ import annotations

from pathlib import Path

from sim.homespec import MAX_OBJECTS, HomeSpec

import numpy as np
import torch

from eval.core.protocol import Query
from eval.methods.base import ReceptacleMethod
from eval.methods.homer.config import HomerConfig
from eval.methods.homer.graph import HomeTable, home_graph
from eval.methods.homer.model import GraphTranslator, parent_probabilities
from eval.methods.homer.train import find_homer_checkpoint, load_homer
from eval.methods.registry import BuildContext, register


class Homer(ReceptacleMethod):
    """p(receptacle at tau_f | scene at tau, tau, tau_f) from the Graph Translator Network."""

    name = "homer"

    def __init__(self, model: GraphTranslator, config: HomerConfig):
        self.model, self.config = model.eval(), config
        self._homes: dict[int, tuple[HomeSpec, HomeTable]] = {}
        self._scenes: dict[tuple, np.ndarray] = {}  # (home, tau, tau_f, scene) -> [n_obj, n_rec]

    @classmethod
    def from_checkpoint(cls, path: str | Path) -> Homer:
        model, checkpoint = load_homer(path)
        homer = cls(model, checkpoint.config)
        homer.checkpoints = (Path(path),)
        return homer

    @classmethod
    def for_habit(cls, roots, habit: int) -> Homer:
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
            self._scenes[key] = probs[n_rec : n_rec + len(home.objects), :n_rec]
        return self._scenes[key]

    def receptacle_probabilities(self, query: Query) -> tuple[np.ndarray, np.ndarray]:
        probs = self.scene_probabilities(query.home, query.assignment, query.tau, query.tau_f)[query.target]
        return np.arange(len(query.home.receptacles)), probs / probs.sum()


@register("homer", Homer, tags=("objnav", "belief", "receptacle", "trained"), loads="<checkpoints>/habit<h>/homer")
def build_homer(context: BuildContext) -> Homer:
    return Homer.for_habit(list(context.checkpoints), context.habit)
