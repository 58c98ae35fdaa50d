import pytest
import torch
from torch import nn

from flowmaps.configs import EMAConfig
from flowmaps.ema import ema_decay, update_ema


def test_decay_starts_at_zero_follows_the_power_law_and_is_capped():
    config = EMAConfig(max_decay=0.9999, inv_gamma=1.0, power=0.75)
    assert ema_decay(0, config) == 0.0
    assert ema_decay(15, config) == pytest.approx(1 - 16**-0.75)
    assert ema_decay(10**8, config) == 0.9999


def test_update_moves_each_parameter_towards_the_model_by_one_minus_decay():
    torch.manual_seed(0)
    model, ema = nn.Linear(3, 2), nn.Linear(3, 2)
    before = [p.detach().clone() for p in ema.parameters()]
    update_ema(ema, model, decay=0.9)
    for old, new, target in zip(before, ema.parameters(), model.parameters()):
        torch.testing.assert_close(new, 0.9 * old + 0.1 * target)
    update_ema(ema, model, decay=ema_decay(0, EMAConfig()))
    assert all(torch.equal(a, b) for a, b in zip(ema.parameters(), model.parameters()))
