"""HOMER's Graph Translator Network, its loss and its parent probabilities (the equations: the package
docstring, eval/methods/homer/__init__.py)."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from eval.methods.homer.config import HomerConfig
from eval.methods.homer.graph import GraphBatch


def _linear_of_parts(layer: nn.Linear, parts: list[Tensor]) -> Tensor:
    """layer(cat(parts, -1)) for parts that broadcast against each other (per-node parts stay [B, N, 1, d]):
    the same numbers as concatenating the repeated tensors, without building the [B, N, N, 2n+1] input."""
    out, start = layer.bias, 0
    for part in parts:
        width = part.shape[-1]
        out = out + part @ layer.weight[:, start : start + width].T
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
        self.mlp_influence = nn.Sequential(
            nn.Linear(2 * node_features + 1, hidden), nn.ReLU(), nn.Linear(hidden, hidden)
        )
        self.mlp_update_importance = nn.Sequential(nn.Linear(update_in, hidden), nn.ReLU(), nn.Linear(hidden, 1))
        self.mlp_update_edges = nn.Sequential(nn.Linear(update_in, hidden), nn.ReLU(), nn.Linear(hidden, 1))

    def _messages(self, influence: Tensor, weights: Tensor, context: Tensor) -> list[Tensor]:
        """[from-from, from-to, to-to, to-from, own influence, context] for every edge (i, j), broadcastable."""
        masked = influence * weights.unsqueeze(-1)
        outgoing = masked.sum(dim=2)  # [B, N, H]: sum_k w_ik x_ik
        incoming = masked.sum(dim=1)  # [B, N, H]: sum_k w_ki x_ki
        return [
            outgoing.unsqueeze(2),
            incoming.unsqueeze(2),
            incoming.unsqueeze(1),
            outgoing.unsqueeze(1),
            influence,
            context[:, None, None, :],
        ]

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
