"""The SGM edge predictor: node / edge MLPs, one HEATConv, a Transformer over a query's candidates.

`HEATConv` is the heterogeneous edge-enhanced graph attention layer of PyTorch Geometric
(`torch_geometric.nn.HEATConv`, Mo et al. 2021) in plain torch, with the same parameters and
equations (PyG installs cleanly here, but the project does not depend on it for one layer):
    x'_v   = W_{type(v)} x_v + b_{type(v)}                          (type-specific transform)
    t_e    = LeakyReLU(Emb(type(e)))                                  (edge-type embedding)
    a_e    = LeakyReLU(A a(e))                                        (edge-attribute embedding)
    s_e    = LeakyReLU(att([x'_i, x'_j, t_e, a_e]))   for e = (j -> i)
    alpha  = softmax of s over the edges into i, then dropout
    out_i  = x'_i + sum_{e = (j -> i)} alpha_e * lin([x'_j, a_e])
(LeakyReLU slope 0.2, one head here; with several heads the outputs are concatenated.)
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from eval.methods.sgm.graph import EDGE_DIM, EDGE_TYPES, N_CLASS_TOKENS, NODE_FEATURES, NODE_TYPES, SceneGraph


@dataclass(frozen=True)
class SGMConfig:
    """Sizes follow the public SGM code's HEAT model; training length is this project's (see train)."""

    habit: int = 1
    class_embedding_dim: int = 16
    node_hidden: tuple[int, ...] = (64, 64)
    node_embedding_dim: int = 64
    edge_hidden: tuple[int, ...] = (64, 64)
    edge_embedding_dim: int = 32
    edge_type_embedding_dim: int = 2
    heat_heads: int = 1
    heat_dropout: float = 0.05
    transformer_layers: int = 2
    transformer_heads: int = 2
    transformer_dropout: float = 0.25
    output_hidden: tuple[int, ...] = (64, 64)
    lr: float = 1e-4
    graphs_per_batch: int = 16  # every object of each graph is a query: about 180 queries a batch
    steps: int = 4000
    seed: int = 0

    def to_dict(self) -> dict:
        return {"method": "sgm", **dataclasses.asdict(self)}

    @staticmethod
    def from_dict(data: dict) -> SGMConfig:
        data = dict(data)
        if data.pop("method", None) != "sgm":
            raise ValueError('not an SGM config (no "method": "sgm")')
        names = {f.name for f in dataclasses.fields(SGMConfig)}
        if set(data) != names:
            raise ValueError(
                f"config fields differ from SGMConfig: missing {sorted(names - set(data))}, "
                f"unknown {sorted(set(data) - names)}"
            )
        for key in ("node_hidden", "edge_hidden", "output_hidden"):
            data[key] = tuple(data[key])
        return SGMConfig(**data)


def _uniform_(tensor: Tensor, fan_in: int) -> None:
    bound = 1.0 / math.sqrt(fan_in) if fan_in > 0 else 0.0
    nn.init.uniform_(tensor, -bound, bound)


class HeteroLinear(nn.Module):
    """x W_type + b_type; weight [num_types, in, out] as in PyG's HeteroLinear."""

    def __init__(self, in_channels: int, out_channels: int, num_types: int):
        super().__init__()
        self.in_channels, self.out_channels, self.num_types = in_channels, out_channels, num_types
        self.weight = nn.Parameter(torch.empty(num_types, in_channels, out_channels))
        self.bias = nn.Parameter(torch.empty(num_types, out_channels))
        _uniform_(self.weight, in_channels)
        _uniform_(self.bias, in_channels)

    def forward(self, x: Tensor, types: Tensor) -> Tensor:
        every = x @ self.weight.permute(1, 0, 2).reshape(self.in_channels, -1)  # [N, types * out]
        every = every.view(len(x), self.num_types, self.out_channels)
        return every[torch.arange(len(x)), types] + self.bias[types]


class HEATConv(nn.Module):
    """Heterogeneous edge-enhanced graph attention (see the module docstring); messages flow
    edge_index[0] -> edge_index[1], attention is normalised over each target's incoming edges."""

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        num_node_types: int,
        num_edge_types: int,
        edge_type_emb_dim: int,
        edge_dim: int,
        edge_attr_emb_dim: int,
        heads: int = 1,
        negative_slope: float = 0.2,
        dropout: float = 0.0,
    ):
        super().__init__()
        self.out_channels, self.heads = out_channels, heads
        self.negative_slope, self.dropout = negative_slope, dropout
        self.hetero_lin = HeteroLinear(in_channels, out_channels, num_node_types)
        self.edge_type_emb = nn.Embedding(num_edge_types, edge_type_emb_dim)
        self.edge_attr_emb = nn.Linear(edge_dim, edge_attr_emb_dim, bias=False)
        self.att = nn.Linear(2 * out_channels + edge_type_emb_dim + edge_attr_emb_dim, heads, bias=False)
        self.lin = nn.Linear(out_channels + edge_attr_emb_dim, out_channels)

    def forward(self, x: Tensor, edge_index: Tensor, node_type: Tensor, edge_type: Tensor, edge_attr: Tensor) -> Tensor:
        x = self.hetero_lin(x, node_type)
        source, target = edge_index[0], edge_index[1]
        type_emb = F.leaky_relu(self.edge_type_emb(edge_type), self.negative_slope)
        attr_emb = F.leaky_relu(self.edge_attr_emb(edge_attr), self.negative_slope)
        score = F.leaky_relu(
            self.att(torch.cat([x[target], x[source], type_emb, attr_emb], dim=-1)), self.negative_slope
        )
        alpha = segment_softmax(score, target, len(x))
        alpha = F.dropout(alpha, p=self.dropout, training=self.training)
        message = self.lin(torch.cat([x[source], attr_emb], dim=-1)).unsqueeze(-2) * alpha.unsqueeze(-1)  # [E, H, C]
        out = x.new_zeros(len(x), self.heads, self.out_channels).index_add_(0, target, message)
        return (out + x.unsqueeze(1)).reshape(len(x), self.heads * self.out_channels)


def segment_softmax(score: Tensor, index: Tensor, n: int) -> Tensor:
    """Softmax of score [E, H] over the entries that share an index (PyG's torch_geometric.utils.softmax)."""
    expanded = index.unsqueeze(-1).expand_as(score)
    top = score.new_full((n, score.shape[1]), float("-inf")).scatter_reduce(0, expanded, score.detach(), "amax")
    exp = (score - top[index]).exp()
    total = exp.new_zeros(n, score.shape[1]).index_add_(0, index, exp)
    return exp / (total[index] + 1e-16)


def _mlp(sizes: list[int]) -> nn.Sequential:
    """Linear-ReLU after every layer, the last included (the reference's embedding MLPs)."""
    layers = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), nn.ReLU()]
    return nn.Sequential(*layers)


@dataclass
class Batch:
    """Several scene graphs concatenated, and the queries asked of them (one per row)."""

    class_tokens: Tensor  # [N] long
    node_types: Tensor  # [N] long
    node_features: Tensor  # [N, 5]
    edge_index: Tensor  # [2, E]
    edge_types: Tensor  # [E]
    edge_features: Tensor  # [E, EDGE_DIM]
    object_node: Tensor  # [Q] the query object's node
    candidate_nodes: Tensor  # [Q, C] furniture nodes (0 where padded)
    candidate_edges: Tensor  # [Q, C] the (object, receptacle) edge of each candidate (0 where padded)
    mask: Tensor  # [Q, C] True for a real candidate
    candidates: list[np.ndarray]  # per query, the receptacle indices of its candidates
    labels: Tensor | None  # [Q, C] 1 for the receptacle at tau_f


def collate(graphs: list[SceneGraph], queries: list[tuple[int, int]], targets: list[int] | None = None) -> Batch:
    """queries: (graph index, object index); targets: the receptacle at tau_f of each query (training)."""
    node_offsets = np.concatenate([[0], np.cumsum([g.layout.n_nodes for g in graphs])])
    edge_offsets = np.concatenate([[0], np.cumsum([g.edge_index.shape[1] for g in graphs])])
    width = max(len(graphs[g].layout.candidates[o]) for g, o in queries)
    shape = (len(queries), width)
    cand_nodes, cand_edges = np.zeros(shape, dtype=np.int64), np.zeros(shape, dtype=np.int64)
    mask, labels = np.zeros(shape, dtype=bool), np.zeros(shape, dtype=np.float32)
    object_node, candidates = np.zeros(len(queries), dtype=np.int64), []
    for q, (g, o) in enumerate(queries):
        layout = graphs[g].layout
        recs = layout.candidates[o]
        n = len(recs)
        object_node[q] = node_offsets[g] + layout.object_node(o)
        cand_nodes[q, :n] = node_offsets[g] + layout.furniture_node(0) + recs
        cand_edges[q, :n] = edge_offsets[g] + graphs[g].candidate_edges(o)
        mask[q, :n] = True
        candidates.append(recs)
        if targets is not None:
            hits = recs == targets[q]
            if not hits.any():
                raise ValueError(f"receptacle {targets[q]} is not a candidate of object {o} ({recs.tolist()})")
            labels[q, :n] = hits
    cat = np.concatenate
    return Batch(
        torch.from_numpy(cat([g.layout.class_tokens for g in graphs])),
        torch.from_numpy(cat([g.layout.node_types for g in graphs])),
        torch.from_numpy(cat([g.node_features for g in graphs])),
        torch.from_numpy(cat([g.edge_index + node_offsets[k] for k, g in enumerate(graphs)], axis=1)),
        torch.from_numpy(cat([g.edge_types for g in graphs])),
        torch.from_numpy(cat([g.edge_features for g in graphs])),
        torch.from_numpy(object_node),
        torch.from_numpy(cand_nodes),
        torch.from_numpy(cand_edges),
        torch.from_numpy(mask),
        candidates,
        torch.from_numpy(labels) if targets is not None else None,
    )


class SGMNetwork(nn.Module):
    """HEAT edge classifier of the public SGM code (model_type 'heat', node_fuse_method 'avg').

    The FreqPrior table it was trained with is a buffer (`prior_table`), so a checkpoint is complete.
    """

    def __init__(self, config: SGMConfig, prior_table: np.ndarray):
        super().__init__()
        self.config = config
        c = config
        self.register_buffer("prior_table", torch.as_tensor(np.asarray(prior_table), dtype=torch.float64))
        self.class_embedding = nn.Embedding(N_CLASS_TOKENS, c.class_embedding_dim)
        self.node_mlp = _mlp([c.class_embedding_dim + len(NODE_FEATURES), *c.node_hidden, c.node_embedding_dim])
        self.edge_mlp = _mlp([EDGE_DIM, *c.edge_hidden, c.edge_embedding_dim])
        self.conv = HEATConv(
            c.node_embedding_dim,
            c.node_embedding_dim,
            len(NODE_TYPES),
            len(EDGE_TYPES),
            c.edge_type_embedding_dim,
            c.edge_embedding_dim,
            c.edge_embedding_dim,
            heads=c.heat_heads,
            dropout=c.heat_dropout,
        )
        width = c.node_embedding_dim * c.heat_heads  # heads are concatenated, as in PyG
        self.node_out = nn.Identity() if c.heat_heads == 1 else nn.Linear(width, c.node_embedding_dim)
        d_model = c.node_embedding_dim + c.edge_embedding_dim
        layer = nn.TransformerEncoderLayer(
            d_model=d_model,
            nhead=c.transformer_heads,
            dim_feedforward=d_model,
            dropout=c.transformer_dropout,
            batch_first=True,
        )
        self.transformer = nn.TransformerEncoder(layer, num_layers=c.transformer_layers, enable_nested_tensor=False)
        self.output_mlp = _mlp([d_model, *c.output_hidden])
        self.output_layer = nn.Linear(c.output_hidden[-1], 1)

    def forward(self, batch: Batch) -> Tensor:
        """Sigmoid scores [Q, C] of every query's candidate edges (0 where padded)."""
        x = torch.cat([self.class_embedding(batch.class_tokens), batch.node_features], dim=-1)
        nodes = self.node_mlp(x)
        edges = self.edge_mlp(batch.edge_features)
        nodes = self.conv(nodes, batch.edge_index, batch.node_types, batch.edge_types, edges).relu()
        nodes = self.node_out(nodes)
        fused = (nodes[batch.object_node].unsqueeze(1) + nodes[batch.candidate_nodes]) / 2.0
        fused = torch.cat([fused, edges[batch.candidate_edges]], dim=-1)
        fused = fused * batch.mask.unsqueeze(-1)
        fused = self.transformer(fused, src_key_padding_mask=~batch.mask)
        scores = torch.sigmoid(self.output_layer(self.output_mlp(fused))).squeeze(-1)
        return scores * batch.mask


def weighted_bce(scores: Tensor, labels: Tensor, mask: Tensor) -> Tensor:
    """Binary cross-entropy over the real candidates, negatives re-weighted by #pos / #neg."""
    m = mask.float()
    n_pos = (labels * m).sum()
    n_neg = ((1 - labels) * m).sum()
    weights = torch.where(labels > 0, torch.ones_like(labels), n_pos / n_neg.clamp(min=1.0)) * m
    loss = F.binary_cross_entropy(scores.clamp(1e-7, 1 - 1e-7), labels, reduction="none")
    return (loss * weights).sum() / m.sum()
