"""Sampling from a trained FlowMaps model: metric boxes of the queried objects at tau_f."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch
from torch import Tensor

from flowmaps import inference
from flowmaps.checkpoints import load_checkpoint, read_checkpoint_config
from flowmaps.flow import DEFAULT_NFE, DEFAULT_SOLVER, evaluation_times, ode_solve, solver_steps
from flowmaps.network import FlowMapsNetwork
from flowmaps.tokens import SceneTokens, denormalise_boxes, object_token_indices
from flowmaps.vae import VAE, LatentStatistics


@dataclass
class FlowMapsPredictor:
    """A trained network, its VAE and latent statistics, in eval mode; samples integrate the flow by
    `solver` with `nfe` velocity evaluations (`flowmaps.flow.ode_solve`; euler at 20: steps of 0.05)."""

    network: FlowMapsNetwork
    vae: VAE
    statistics: LatentStatistics
    solver: str = DEFAULT_SOLVER
    nfe: int = DEFAULT_NFE

    def __post_init__(self) -> None:
        solver_steps(self.solver, self.nfe)  # a ValueError naming the solver where nfe does not suit it
        self.network.eval()
        self.vae.eval()

    @staticmethod
    def from_checkpoint(
        directory: str | Path, use_ema: bool = True, solver: str = DEFAULT_SOLVER, nfe: int = DEFAULT_NFE
    ) -> FlowMapsPredictor:
        """Load a flow checkpoint written by `train_flow` (EMA weights by default), to sample by `solver`."""
        config = read_checkpoint_config(directory)
        network = FlowMapsNetwork(config.network, config.latent_dim)
        vae = VAE(config.vae, config.latent_dim)
        checkpoint = load_checkpoint(directory, {"ema" if use_ema else "network": network, "vae": vae})
        if checkpoint.latent_statistics is None:
            raise ValueError(
                f"{directory}: the checkpoint holds no latent statistics; it is not a finished flow checkpoint"
            )
        return FlowMapsPredictor(network, vae, checkpoint.latent_statistics, solver, nfe)

    @torch.inference_mode()
    def sample_boxes(
        self,
        scene: SceneTokens,
        query_classes: Tensor,
        tau_f: Tensor,
        num_samples: int,
        generator: torch.Generator,
        query_objects: Tensor | None = None,
    ) -> Tensor:
        """Metric boxes [Q, N, 6] for Q queries (object class, tau_f) of one scene, N samples each: the
        decoded `sample_latents`."""
        return self.decode_boxes(
            self.sample_latents(scene, query_classes, tau_f, num_samples, generator, query_objects)
        )

    @torch.inference_mode()
    def sample_latents(
        self,
        scene: SceneTokens,
        query_classes: Tensor,
        tau_f: Tensor,
        num_samples: int,
        generator: torch.Generator,
        query_objects: Tensor | None = None,
    ) -> Tensor:
        """Standardised latents z1 [Q, N, d_z] for Q queries of one scene, N samples each, integrated from
        noise z0 [Q, N, d_z] drawn from `generator`. `query_objects` [Q]: the queried objects' indices among
        the scene's objects (as given to `scene_from_arrays`); a network with `NetworkConfig.query_box` is
        conditioned on their boxes at tau (the scene's tokens of them), one with `NetworkConfig.query_token`
        on their context tokens (ignored by a network with neither).

        The map encoder runs once for the scene; each query's conditioning, context modulation and
        keys/values are computed for all the solver's evaluation times at once (`inference.plan`) and
        shared by its N samples; on the CPU the map encoder and each velocity evaluation run as
        TorchScript-frozen graphs (`inference.frozen_graph`).
        """
        if scene.batch_size != 1:
            raise ValueError(
                f"sampling takes one scene (B = 1); got B = {scene.batch_size}. "
                "Call it once per scene so the map encoder is reused across its queries."
            )
        if query_classes.dim() != 1 or tuple(tau_f.shape) != tuple(query_classes.shape):
            raise ValueError(
                f"query_classes and tau_f must both have shape [Q]; got "
                f"{tuple(query_classes.shape)} and {tuple(tau_f.shape)}"
            )
        device = next(self.network.parameters()).device
        queries = query_classes.shape[0]
        context = inference.encode_scene(self.network, scene.to(device), frozen=True).index(
            torch.zeros(queries, dtype=torch.long, device=device)
        )
        query_classes, tau_f = query_classes.to(device), tau_f.to(device)
        z0 = torch.randn((queries, num_samples, self.network.latent_dim), generator=generator, device=device)
        times = evaluation_times(self.solver, self.nfe, device, z0.dtype)
        query_boxes = query_tokens = None
        if self.network.config.query_box or self.network.config.query_token:
            if query_objects is None or tuple(query_objects.shape) != (queries,):
                raise ValueError(
                    f"this model is conditioned on the queried objects: pass query_objects [Q] = [{queries}], "
                    f"their indices among the scene's objects; got "
                    f"{None if query_objects is None else tuple(query_objects.shape)}"
                )
            tokens = object_token_indices(scene, query_objects)
            if self.network.config.query_box:
                query_boxes = scene.boxes[0, tokens].to(device)  # normalised, as the scene's tokens are
            if self.network.config.query_token:
                query_tokens = tokens.to(device)
        plan = inference.plan(
            self.network,
            times,
            tau_f,
            query_classes,
            context,
            frozen=True,
            query_box=query_boxes,
            query_token=query_tokens,
        )
        return ode_solve(plan, z0, self.solver, self.nfe)

    @torch.inference_mode()
    def decode_boxes(self, z1: Tensor) -> Tensor:
        """Metric boxes [..., 6] of standardised latents [..., d_z]."""
        boxes, _ = self.vae.decode(self.statistics.destandardise(z1))
        return denormalise_boxes(boxes)
