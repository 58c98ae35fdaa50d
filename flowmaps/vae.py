"""VAE over one dynamic object (normalised box + class) with a d_z-dimensional latent, and its loss."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from flowmaps.configs import VAEConfig
from flowmaps.embeddings import BoxEmbedding, LabelEmbedding, init_weights
from flowmaps.tokens import LOG_SIZE_RANGE, NUM_OBJECT_CLASSES, denormalise_boxes


class ResidualBlock(nn.Module):
    """x + Dropout(SiLU(LN(W2 Dropout(SiLU(LN(W1 x)))))), hidden width = expansion * width."""

    def __init__(self, width: int, expansion: int, dropout: float) -> None:
        super().__init__()
        hidden = expansion * width
        self.layers = nn.Sequential(
            nn.Linear(width, hidden),
            nn.LayerNorm(hidden),
            nn.SiLU(),
            nn.Dropout(dropout),
            nn.Linear(hidden, width),
            nn.LayerNorm(width),
            nn.SiLU(),
            nn.Dropout(dropout),
        )

    def forward(self, x: Tensor) -> Tensor:
        return x + self.layers(x)


def residual_trunk(in_features: int, config: VAEConfig) -> nn.Sequential:
    """Linear(in, width) followed by `depth` residual blocks."""
    return nn.Sequential(
        nn.Linear(in_features, config.width),
        *(ResidualBlock(config.width, config.expansion, config.dropout) for _ in range(config.depth)),
    )


class VAE(nn.Module):
    """q(z | box, class) = N(mu, diag exp(logvar)); decoder z -> (normalised box via sigmoid, 41 class logits)."""

    def __init__(self, config: VAEConfig, latent_dim: int) -> None:
        super().__init__()
        self.config, self.latent_dim = config, latent_dim
        self.box_embedding = BoxEmbedding(config.width, linear=config.linear_bbox_emb)
        self.class_embedding = LabelEmbedding(NUM_OBJECT_CLASSES, config.width)
        self.encoder = nn.Sequential(residual_trunk(config.width, config), nn.Linear(config.width, 2 * latent_dim))
        self.decoder = residual_trunk(latent_dim, config)
        self.box_head = nn.Linear(config.width, 6)
        self.class_head = nn.Linear(config.width, NUM_OBJECT_CLASSES)
        self.apply(init_weights)

    def encode(self, boxes: Tensor, class_ids: Tensor) -> tuple[Tensor, Tensor]:
        """Normalised boxes [B, 6] and object class ids [B] -> (mu, logvar), each [B, d_z]."""
        hidden = self.box_embedding(boxes) + self.class_embedding(class_ids)
        mu, logvar = self.encoder(hidden).chunk(2, dim=-1)
        return mu, logvar

    @staticmethod
    def sample_latent(mu: Tensor, logvar: Tensor, generator: torch.Generator) -> Tensor:
        """Reparameterised draw z = mu + exp(logvar / 2) * eps, eps ~ N(0, I)."""
        noise = torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)
        return mu + torch.exp(0.5 * logvar) * noise

    def decode(self, z: Tensor) -> tuple[Tensor, Tensor]:
        """Latents [..., d_z] -> (normalised boxes [..., 6] in (0, 1), class logits [..., 41])."""
        hidden = self.decoder(z)
        return torch.sigmoid(self.box_head(hidden)), self.class_head(hidden)


@dataclass
class VAELosses:
    """The weighted total and its unweighted terms (batch means)."""

    total: Tensor
    ciou: Tensor
    centre_l1: Tensor
    size_l1: Tensor
    class_ce: Tensor
    kl: Tensor
    kl_beta: float


def kl_beta(step: int, config: VAEConfig) -> float:
    """beta_t rising linearly from 0 to kl_beta_max over kl_warmup_steps, then constant."""
    return config.kl_beta_max * min(1.0, step / max(1, config.kl_warmup_steps))


def vae_loss(vae: VAE, boxes: Tensor, class_ids: Tensor, step: int, generator: torch.Generator) -> VAELosses:
    """1.0 CIoU + 5.0 smooth-L1 centre + 5.0 smooth-L1 size + 1.0 CE + beta_t KL(q || N(0, I)).

    CIoU and the centre term are in metres, the size term in log-size units log(s + eps) - log(eps)
    (the normalised size times LOG_SIZE_RANGE, as in the public code, which does not rescale it).
    In the [0, 1] normalised space both smooth-L1 terms are quadratic and about 100x too weak to
    anchor CIoU, whose distance term rho^2 / c^2 shrinks as a box grows: the decoder then learns
    metre-long rods around small objects (seen in the overfit test before this choice).
    """
    config = vae.config
    mu, logvar = vae.encode(boxes, class_ids)
    predicted_boxes, class_logits = vae.decode(VAE.sample_latent(mu, logvar, generator))
    predicted, target = denormalise_boxes(predicted_boxes), denormalise_boxes(boxes)
    ciou = ciou_loss(predicted, target).mean()
    centre_l1 = F.smooth_l1_loss(predicted[:, :3], target[:, :3], beta=config.centre_l1_beta)
    size_l1 = F.smooth_l1_loss(predicted_boxes[:, 3:] * LOG_SIZE_RANGE, boxes[:, 3:] * LOG_SIZE_RANGE)
    class_ce = F.cross_entropy(class_logits, class_ids)
    kl = (-0.5 * (1 + logvar - mu.square() - logvar.exp()).sum(dim=-1)).mean()
    beta = kl_beta(step, config)
    total = (
        config.ciou_weight * ciou
        + config.centre_l1_weight * centre_l1
        + config.size_l1_weight * size_l1
        + config.class_weight * class_ce
        + beta * kl
    )
    return VAELosses(total, ciou, centre_l1, size_l1, class_ce, kl, beta)


def ciou_loss(predicted: Tensor, target: Tensor, eps: float = 1e-9) -> Tensor:
    """Complete-IoU loss of axis-aligned 3-D boxes (cx, cy, cz, sx, sy, sz) [..., 6] -> [...].

        L = 1 - IoU + rho^2 / c^2 + alpha v,
    rho = distance between the centres, c = diagonal of the smallest box enclosing both,
    v = (4 / pi^2) mean over the faces (xy, xz, yz) of (atan(a_t / b_t) - atan(a_p / b_p))^2,
    alpha = v / (1 - IoU + v), held constant in the gradient as in Zheng et al. (2020).
    0 for identical boxes; above 1 for disjoint ones.
    """
    centre_p, size_p = predicted[..., :3], predicted[..., 3:].clamp_min(eps)
    centre_t, size_t = target[..., :3], target[..., 3:].clamp_min(eps)
    low_p, high_p = centre_p - size_p / 2, centre_p + size_p / 2
    low_t, high_t = centre_t - size_t / 2, centre_t + size_t / 2
    intersection = (torch.minimum(high_p, high_t) - torch.maximum(low_p, low_t)).clamp_min(0).prod(dim=-1)
    union = size_p.prod(dim=-1) + size_t.prod(dim=-1) - intersection
    iou = intersection / union.clamp_min(eps)
    enclosing_diagonal = (torch.maximum(high_p, high_t) - torch.minimum(low_p, low_t)).square().sum(dim=-1)
    centre_distance = (centre_p - centre_t).square().sum(dim=-1)
    faces = ((0, 1), (0, 2), (1, 2))
    v = (4 / math.pi**2) * torch.stack(
        [
            (torch.atan(size_t[..., a] / size_t[..., b]) - torch.atan(size_p[..., a] / size_p[..., b])).square()
            for a, b in faces
        ]
    ).mean(dim=0)
    with torch.no_grad():
        alpha = v / (1 - iou + v).clamp_min(eps)
    return 1 - iou + centre_distance / enclosing_diagonal.clamp_min(eps) + alpha * v


@dataclass
class LatentStatistics:
    """Per-dimension mean and std of the VAE latents; the flow works on standardised latents."""

    mean: Tensor
    std: Tensor

    def standardise(self, z: Tensor) -> Tensor:
        return (z - self.mean) / self.std

    def destandardise(self, z: Tensor) -> Tensor:
        return z * self.std + self.mean


@torch.no_grad()
def compute_latent_statistics(
    vae: VAE, batches: Iterable[tuple[Tensor, Tensor]], generator: torch.Generator
) -> LatentStatistics:
    """Mean/std per dimension of reparameterised latents z over (normalised boxes, class ids) batches.

    Sampled z rather than mu, because the flow is trained on sampled z (as the public code does).
    """
    was_training = vae.training
    vae.eval()
    count = 0
    total = torch.zeros(vae.latent_dim, dtype=torch.float64)
    total_square = torch.zeros_like(total)
    for boxes, class_ids in batches:
        z = VAE.sample_latent(*vae.encode(boxes, class_ids), generator).double()
        count += z.shape[0]
        total += z.sum(dim=0)
        total_square += z.square().sum(dim=0)
    vae.train(was_training)
    if count < 2:
        raise ValueError(f"latent statistics need at least 2 samples; the batches held {count}")
    mean = total / count
    variance = (total_square - count * mean.square()) / (count - 1)
    return LatentStatistics(mean=mean.float(), std=variance.clamp_min(1e-12).sqrt().float())
