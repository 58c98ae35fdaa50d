"""Inference with the flow network: the sampling plan and TorchScript-frozen graphs.

A plan computes everything of v(z, t) that does not depend on z for all solver times at once (`plan`);
on the CPU in eval mode, the map encoder and each planned step can run as TorchScript-frozen graphs
(`frozen_graph`, `encode_scene`), the same arithmetic without Python's per-call cost.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from flowmaps.network import CrossAttention, FlowMapsNetwork, MapEncoder, SceneContext
from flowmaps.tokens import SceneTokens


def encode_scene(network: FlowMapsNetwork, scene: SceneTokens, frozen: bool = False) -> SceneContext:
    """The map encoder's context; frozen: as a TorchScript-frozen graph where that applies (`frozen_graph`)."""
    if frozen and not network.training and scene.boxes.device.type == "cpu":
        tensors = (scene.boxes, scene.class_ids, scene.type_flags, scene.padding_mask, scene.tau)
        graph = frozen_graph(network, "map_encoder", lambda: (_SceneEncoding(network.map_encoder), tensors))
        return SceneContext(graph(*tensors), scene.padding_mask, scene.tau)
    return network.encode_scene(scene)


def frozen_graph(network: FlowMapsNetwork, key: str, build: Callable[[], tuple[nn.Module, tuple]]) -> Callable:
    """The module of `build()` (of the network's layers) traced on its example inputs and frozen by
    TorchScript, cached by key (`build` runs only on a miss: nothing is built per call).

    Sampling calls small layers hundreds of times a query, where Python's per-call cost is a
    large part of the time; the frozen graph runs the same operations (results equal bit for bit,
    tests) at other shapes too. It shares the weights' storage, so in-place changes reach it;
    `.to()`, `load_state_dict` and the like drop the cache. Only for eval mode on the CPU.
    """
    graph = network._frozen_graphs.get(key)
    if graph is None:
        module, example = build()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # TracerWarning on shape branches: the caller's key fixes them
            graph = torch.jit.freeze(torch.jit.trace(module.eval(), example, check_trace=False))
        network._frozen_graphs[key] = graph
    return graph


def plan(
    network: FlowMapsNetwork,
    times: Tensor,
    tau_f: Tensor,
    query_class: Tensor,
    context: SceneContext,
    frozen: bool = False,
    query_box: Tensor | None = None,
    query_token: Tensor | None = None,
) -> VelocityPlan:
    """Everything of v(z, t) that does not depend on z, for all solver times [n] at once
    (`flowmaps.flow.evaluation_times`).

    For B rows and n times: the conditioning, every block's modulations and context keys/values,
    batched as n B rows (one matrix product per layer instead of n). The plan is then called as
    v(z, t) for each t in `times`; it equals `FlowMapsNetwork.velocity` at those times up to float rounding.
    frozen: where the rows share one scene, an eval-mode network on the CPU runs each step as a
    TorchScript-frozen graph (`frozen_graph`; the same arithmetic without Python's per-call cost).
    query_box [B, 6], query_token [B] long: what `FlowMapsNetwork.velocity` takes of them; the queried
    objects' context tokens are picked once, for all times.
    """
    n, batch = times.shape[0], context.tokens.shape[0]
    object_token = None if query_token is None else context.gather(query_token)
    c = network.conditioning(
        times.repeat_interleave(batch),
        tau_f.repeat(n),
        query_class.repeat(n),
        context.tau.repeat(n),
        None if query_box is None else query_box.repeat(n, 1),
        None if object_token is None else object_token.repeat(n, 1),
    )
    keep = CrossAttention.attention_mask(context.padding_mask)
    if bool((context.padding_mask == context.padding_mask[:1]).all()):
        # One scene's rows (sampling): its padded tokens are dropped before their keys are projected,
        # which the mask would zero anyway, and attention runs without a mask.
        valid = ~context.padding_mask[0]
        context, keep = SceneContext(context.tokens[:, valid], context.padding_mask[:, valid], context.tau), None
    if batch == 1:
        # One row: its n times share the context tokens, which the modulation broadcasts over (one
        # LayerNorm of the context a block instead of n). (Rows with the same padding may still be
        # different scenes, so more rows repeat their tokens.)
        repeated = context
    else:
        repeated = SceneContext(
            context.tokens.repeat(n, 1, 1), context.padding_mask.repeat(n, 1), context.tau.repeat(n)
        )
    blocks = [block.conditioning_terms(c, repeated) for block in network.blocks]
    final = network.final_layer.conditioning_terms(c)
    # Split per time once here, so each solver step only looks its terms up: the blocks' terms in
    # order (8 a block), then the final layer's shift and scale. Rows are time-major (n B rows), so
    # one `unbind` a term gives its n views.
    flat = [term for terms in blocks for term in terms] + list(final)
    per_time = [list(terms) for terms in zip(*(term.unflatten(0, (n, batch)).unbind(0) for term in flat))]
    step = None
    if frozen and keep is None and not network.training and context.tokens.device.type == "cpu":
        # The one-row modulation is a branch the trace fixes: one graph each way.
        step = frozen_graph(
            network,
            f"velocity_one_row_{batch == 1}",
            lambda: (_PlannedVelocity(network), (torch.zeros(batch, 1, network.latent_dim), per_time[0])),
        )
    return VelocityPlan(network, {float(t): k for k, t in enumerate(times)}, per_time, keep, step)


class _SceneEncoding(nn.Module):
    """`MapEncoder` on the scene's tensors, as a module for `torch.jit.trace`."""

    def __init__(self, encoder: MapEncoder) -> None:
        super().__init__()
        self.encoder = encoder

    def forward(
        self, boxes: Tensor, class_ids: Tensor, type_flags: Tensor, padding_mask: Tensor, tau: Tensor
    ) -> Tensor:
        return self.encoder(SceneTokens(boxes, class_ids, type_flags, padding_mask, tau)).tokens


class _PlannedVelocity(nn.Module):
    """`VelocityPlan.__call__`'s arithmetic without a mask, as a module for `torch.jit.trace`."""

    def __init__(self, network: FlowMapsNetwork) -> None:
        super().__init__()
        self.network = network

    def forward(self, z_t: Tensor, terms: list[Tensor]) -> Tensor:
        return _planned_velocity(self.network, z_t, terms, None)


def _planned_velocity(network: FlowMapsNetwork, z_t: Tensor, terms: list[Tensor], keep: Tensor | None) -> Tensor:
    x = network.latent_lift(z_t)
    for index, block in enumerate(network.blocks):
        x = block.forward_with(x, tuple(terms[8 * index : 8 * index + 8]), keep)
    return network.final_layer.forward_with(x, terms[-2], terms[-1])


@dataclass
class VelocityPlan:
    """`plan`'s result: v(z, t) at the planned times, from each time's precomputed
    block terms and final-layer modulation."""

    network: FlowMapsNetwork
    times: dict[float, int]
    per_time: list[list[Tensor]]  # per time: 8 terms a block, then the final layer's shift and scale
    keep: Tensor | None  # None: the padded tokens' keys were dropped (rows of one scene)
    step: Callable | None = None  # the frozen graph of v (`frozen_graph`), where the plan was made so

    def __call__(self, z_t: Tensor, t: Tensor) -> Tensor:
        k = self.times.get(float(t))
        if k is None:
            raise ValueError(f"t = {float(t)} is not one of the planned times {list(self.times)}")
        if self.step is not None:
            return self.step(z_t, self.per_time[k])
        return _planned_velocity(self.network, z_t, self.per_time[k], self.keep)
