"""Sampling from a trained FlowMaps model, and ranked navigation goals from the samples."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from sklearn.cluster import DBSCAN
from torch import Tensor

from flowmaps.checkpoints import load_checkpoint, read_checkpoint_config
from flowmaps.flow import euler_solve, euler_times
from flowmaps.network import FlowMapsNetwork
from flowmaps.tokens import SceneTokens, denormalise_boxes
from flowmaps.vae import VAE, LatentStatistics

NUM_GOAL_SAMPLES = 25  # N_preds in the paper's ObjNav protocol


@dataclass
class Goal:
    """A navigation goal: a 3-D point (metres) and the share of samples behind it."""

    point: np.ndarray
    mass: float
    receptacle: int | None = None  # set by receptacle-level methods


@dataclass
class FlowMapsPredictor:
    """A trained network, its VAE and latent statistics, in eval mode."""

    network: FlowMapsNetwork
    vae: VAE
    statistics: LatentStatistics
    step_size: float = 0.05

    def __post_init__(self) -> None:
        self.network.eval()
        self.vae.eval()

    @staticmethod
    def from_checkpoint(directory: str | Path, use_ema: bool = True) -> FlowMapsPredictor:
        """Load a flow checkpoint written by `train_flow` (EMA weights by default)."""
        config = read_checkpoint_config(directory)
        network = FlowMapsNetwork(config.network, config.latent_dim)
        vae = VAE(config.vae, config.latent_dim)
        checkpoint = load_checkpoint(directory, {"ema" if use_ema else "network": network, "vae": vae})
        if checkpoint.latent_statistics is None:
            raise ValueError(f"{directory}: the checkpoint holds no latent statistics; "
                             "it is not a finished flow checkpoint")
        return FlowMapsPredictor(network, vae, checkpoint.latent_statistics)

    @torch.inference_mode()
    def sample_boxes(self, scene: SceneTokens, query_classes: Tensor, tau_f: Tensor, num_samples: int,
                     generator: torch.Generator) -> Tensor:
        """Metric boxes [Q, N, 6] for Q queries (object class, tau_f) of one scene, N samples each.

        The map encoder runs once for the scene; each query's conditioning, context modulation and
        keys/values are computed for all Euler steps at once (`FlowMapsNetwork.plan`) and shared by its
        N samples; on the CPU the map encoder and each step run as TorchScript-frozen graphs
        (`FlowMapsNetwork.frozen`).
        """
        if scene.batch_size != 1:
            raise ValueError(f"sample_boxes takes one scene (B = 1); got B = {scene.batch_size}. "
                             "Call it once per scene so the map encoder is reused across its queries.")
        if query_classes.dim() != 1 or tuple(tau_f.shape) != tuple(query_classes.shape):
            raise ValueError(f"query_classes and tau_f must both have shape [Q]; got "
                             f"{tuple(query_classes.shape)} and {tuple(tau_f.shape)}")
        device = next(self.network.parameters()).device
        queries = query_classes.shape[0]
        context = self.network.encode_scene(scene.to(device), frozen=True).index(torch.zeros(queries, dtype=torch.long,
                                                                                device=device))
        query_classes, tau_f = query_classes.to(device), tau_f.to(device)
        z0 = torch.randn((queries, num_samples, self.network.latent_dim), generator=generator, device=device)
        plan = self.network.plan(euler_times(self.step_size, device, z0.dtype), tau_f, query_classes, context,
                                 frozen=True)
        z1 = euler_solve(plan, z0, self.step_size)
        boxes, _ = self.vae.decode(self.statistics.destandardise(z1))
        return denormalise_boxes(boxes)

    def goals(self, scene: SceneTokens, query_class: int, tau_f: int, agent_xy: np.ndarray,
              generator: torch.Generator, num_samples: int = NUM_GOAL_SAMPLES) -> list[Goal]:
        """Ranked goals for one queried object: N_preds samples clustered by `rank_goals`."""
        boxes = self.sample_boxes(scene, torch.tensor([query_class]), torch.tensor([tau_f]), num_samples, generator)
        return rank_goals(boxes[0].cpu().numpy(), agent_xy)


def rank_goals(boxes: np.ndarray, agent_xy: np.ndarray, eps: float = 1.0, min_samples: int = 2) -> list[Goal]:
    """Cluster sampled boxes [N, 6] with DBSCAN on floor (x, y); goals by mass, ties by distance to the agent.

    A goal's point is its cluster's mean centre (x, y, z) and its mass the share of the N samples.
    DBSCAN's noise samples become single-sample goals, so they rank after every real cluster.
    """
    boxes = np.asarray(boxes, dtype=np.float64)
    if boxes.ndim != 2 or boxes.shape[1] != 6 or len(boxes) == 0:
        raise ValueError(f"boxes must be a non-empty [N, 6] array; got shape {boxes.shape}")
    labels = DBSCAN(eps=eps, min_samples=min_samples).fit(boxes[:, :2]).labels_
    groups = [np.flatnonzero(labels == label) for label in np.unique(labels[labels >= 0])]
    groups += [np.array([index]) for index in np.flatnonzero(labels < 0)]
    goals = [Goal(point=boxes[group, :3].mean(axis=0), mass=len(group) / len(boxes)) for group in groups]
    agent_xy = np.asarray(agent_xy, dtype=np.float64)[:2]
    return sorted(goals, key=lambda goal: (-goal.mass, float(np.linalg.norm(goal.point[:2] - agent_xy))))
