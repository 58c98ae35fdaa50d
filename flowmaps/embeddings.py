"""Embedders shared by the VAE and the flow network: boxes, class labels, type flags, hours, flow time."""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from flowmaps.tokens import NUM_OBJECT_CLASSES, NUM_RECEPTACLE_CLASSES, RECEPTACLE, T_MAX


def init_weights(module: nn.Module) -> None:
    """The appendix's init, for `module.apply`: Xavier-uniform linears, N(0, 0.02^2) tables, zero biases."""
    if isinstance(module, nn.Linear):
        nn.init.xavier_uniform_(module.weight)
        if module.bias is not None:
            nn.init.zeros_(module.bias)
    elif isinstance(module, nn.Embedding):
        nn.init.normal_(module.weight, std=0.02)


def mlp(in_features: int, width: int, activation: type[nn.Module] = nn.SiLU) -> nn.Sequential:
    """Linear -> activation -> Linear."""
    return nn.Sequential(nn.Linear(in_features, width), activation(), nn.Linear(width, width))


class BoxEmbedding(nn.Module):
    """Normalised box [..., 6] -> [..., d] from four branches: |c|, c/|c|, |s|, s/|s|.

    Each branch is two stacked Linear-GELU-Linear blocks. The translation pair and the size pair are
    summed and layer-normed per group, the groups summed, and a final LayerNorm applied:
        e = LN(LN(f_|c| + f_c/|c|) + LN(f_|s| + f_s/|s|)).
    `linear=True` is the linear-bbox-emb ablation: e = W [c, s] + b.
    """

    def __init__(self, width: int, linear: bool = False) -> None:
        super().__init__()
        self.linear = linear
        if linear:
            self.projection = nn.Linear(6, width)
            return

        def branch(in_features: int) -> nn.Sequential:
            return nn.Sequential(mlp(in_features, width, nn.GELU), mlp(width, width, nn.GELU))

        self.translation_magnitude, self.translation_direction = branch(1), branch(3)
        self.size_magnitude, self.size_direction = branch(1), branch(3)
        self.translation_norm, self.size_norm = nn.LayerNorm(width), nn.LayerNorm(width)
        self.output_norm = nn.LayerNorm(width)

    def forward(self, boxes: Tensor) -> Tensor:
        if self.linear:
            return self.projection(boxes)
        centre, size = boxes[..., :3], boxes[..., 3:]
        centre_norm = centre.norm(dim=-1, keepdim=True)
        size_norm = size.norm(dim=-1, keepdim=True)
        translation = self.translation_magnitude(centre_norm) + self.translation_direction(
            centre / centre_norm.clamp_min(1e-6)
        )
        extent = self.size_magnitude(size_norm) + self.size_direction(size / size_norm.clamp_min(1e-6))
        return self.output_norm(self.translation_norm(translation) + self.size_norm(extent))


class LabelEmbedding(nn.Module):
    """Integer label [...] -> [..., d]: a learned table followed by Linear-SiLU-Linear.

    The MLP runs over the table's rows and the result is indexed, which equals MLP(table[label])
    and costs num_labels rows instead of one per token.
    """

    def __init__(self, num_labels: int, width: int) -> None:
        super().__init__()
        self.table = nn.Embedding(num_labels, width)
        self.mlp = mlp(width, width)

    def embedded_table(self) -> Tensor:
        """MLP(table) [num_labels, d]."""
        return self.mlp(self.table.weight)

    def forward(self, labels: Tensor) -> Tensor:
        return self.embedded_table()[labels]


class SceneClassEmbedding(nn.Module):
    """Class id of a scene token -> [..., d], from the receptacle or the object table by its type flag."""

    def __init__(self, width: int) -> None:
        super().__init__()
        self.receptacle = LabelEmbedding(NUM_RECEPTACLE_CLASSES, width)
        self.object = LabelEmbedding(NUM_OBJECT_CLASSES, width)

    def forward(self, class_ids: Tensor, type_flags: Tensor) -> Tensor:
        both = torch.cat([self.receptacle.embedded_table(), self.object.embedded_table()])
        rows = torch.where(type_flags == RECEPTACLE, class_ids, NUM_RECEPTACLE_CLASSES + class_ids)
        return both[rows]


class HourEmbedding(nn.Embedding):
    """Learned table over the integer hours [0, T_MAX) (one for tau, a separate one for tau_f)."""

    def __init__(self, width: int) -> None:
        super().__init__(T_MAX, width)


class ClockEmbedding(nn.Module):
    """Hour [B] long -> [B, d] from the clock: Fourier features of the hour of day (periods 24/k,
    k = 1..4) and of the hour of the week (168/k, k = 1..3), then Linear-SiLU-Linear.

    The `clock` time encoding (`NetworkConfig.time_encoding`): every hour shares the features' weights,
    so 4:00 on Monday teaches the model about 4:00 on Tuesday, where a learned table row is trained
    only by its own hour (672 rows, each seen in a few thousand samples of a short run).
    """

    DAY_HARMONICS, WEEK_HARMONICS = 4, 3

    def __init__(self, width: int) -> None:
        super().__init__()
        periods = [24.0 / k for k in range(1, self.DAY_HARMONICS + 1)]
        periods += [168.0 / k for k in range(1, self.WEEK_HARMONICS + 1)]
        self.register_buffer("frequencies", 2 * math.pi / torch.tensor(periods), persistent=False)
        self.mlp = mlp(2 * len(periods), width)

    def forward(self, hour: Tensor) -> Tensor:
        angles = hour.float()[:, None] * self.frequencies[None]
        return self.mlp(torch.cat([torch.cos(angles), torch.sin(angles)], dim=-1))


class HorizonEmbedding(nn.Module):
    """Horizon h = tau_f - tau hours [B] -> [B, d]: decays exp(-h / s), s = 1, 2, 4, ..., 512, and
    log(1 + h) / log(T_MAX), then Linear-SiLU-Linear.

    How long ago the scene was seen is what tells whether an object is still where it lay; with the
    paper's two hour tables the network would have to learn the difference of two table rows.
    Negative horizons count as 0.
    """

    SCALES = tuple(2.0**k for k in range(10))

    def __init__(self, width: int) -> None:
        super().__init__()
        self.register_buffer("scales", torch.tensor(self.SCALES), persistent=False)
        self.mlp = mlp(len(self.SCALES) + 1, width)

    def forward(self, horizon: Tensor) -> Tensor:
        h = horizon.float().clamp_min(0)[:, None]
        features = torch.cat([torch.exp(-h / self.scales[None]), torch.log1p(h) / math.log(T_MAX)], dim=-1)
        return self.mlp(features)


class FlowTimeEmbedding(nn.Module):
    """Flow time t in [0, 1] [B] -> [B, d]: 256 sinusoidal features of 1000 t, then Linear-SiLU-Linear.

    phi(t)_k = cos(1000 t w_k), phi(t)_{128+k} = sin(1000 t w_k), w_k = 10000^(-k/128), k < 128.
    The factor 1000 spreads t over the range of DiT's diffusion steps, so the frequencies resolve it.
    """

    def __init__(self, width: int, num_features: int = 256) -> None:
        super().__init__()
        half = num_features // 2
        self.register_buffer("frequencies", torch.exp(-math.log(10000.0) * torch.arange(half) / half), persistent=False)
        self.mlp = mlp(num_features, width)

    def forward(self, t: Tensor) -> Tensor:
        angles = 1000.0 * t.float()[:, None] * self.frequencies[None]
        return self.mlp(torch.cat([torch.cos(angles), torch.sin(angles)], dim=-1))
