"""HOMER's graphs: a home's static graph (nodes, static edges, the movable mask), the time context of a
(tau, tau_f) pair, and `HomeTable`, many homes stacked into padded arrays for vectorised batches."""

from __future__ import annotations

from dataclasses import dataclass

from sim import catalog
from sim.homespec import MAX_OBJECTS, HomeSpec, is_compatible

import numpy as np
import torch
from torch import Tensor

from eval.methods.homer.config import (
    HORIZON_HOURS,
    N_OBJ_CLASSES,
    N_REC_CLASSES,
    PERIODS_MINUTES,
    WEEK_MINUTES,
    HomerConfig,
)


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
    return np.concatenate([clock_features(tau, config), clock_features(tau_f, config), extra], axis=1).astype(
        np.float32
    )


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

    def batch(
        self,
        homes: np.ndarray,
        tau: np.ndarray,
        tau_f: np.ndarray,
        config: HomerConfig,
        scenes: np.ndarray | None = None,
    ) -> GraphBatch:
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
        return GraphBatch(
            torch.from_numpy(self.nodes[homes]),
            torch.from_numpy(edges),
            torch.from_numpy(context),
            torch.from_numpy(self.movable[homes]),
            torch.from_numpy(self.valid[homes]),
            targets,
        )
