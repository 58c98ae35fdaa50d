"""Exponential moving average of model weights with the inverse-gamma warm-up of the decay."""

from __future__ import annotations

import torch
from torch import nn

from flowmaps.configs import EMAConfig


def ema_decay(step: int, config: EMAConfig) -> float:
    """decay_k = min(max_decay, 1 - (1 + k / inv_gamma)^(-power)); 0 at k = 0, so the EMA starts as the model."""
    return min(config.max_decay, 1.0 - (1.0 + step / config.inv_gamma) ** -config.power)


@torch.no_grad()
def update_ema(ema_model: nn.Module, model: nn.Module, decay: float) -> None:
    """ema <- decay * ema + (1 - decay) * model, parameter by parameter; buffers are copied."""
    for ema_parameter, parameter in zip(ema_model.parameters(), model.parameters(), strict=True):
        ema_parameter.lerp_(parameter, 1.0 - decay)
    for ema_buffer, buffer in zip(ema_model.buffers(), model.buffers(), strict=True):
        ema_buffer.copy_(buffer)
