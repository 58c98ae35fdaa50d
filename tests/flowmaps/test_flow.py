import itertools
import math

import pytest
import torch
from torch import nn

from flowmaps.configs import OptimiserConfig
from flowmaps.flow import condot_path, euler_solve, ot_coupling, sample_logit_normal
from flowmaps.train import learning_rate


def test_condot_path_interpolates_and_its_target_is_the_time_derivative():
    generator = torch.Generator().manual_seed(0)
    z0, z1 = torch.randn(5, 3, generator=generator), torch.randn(5, 3, generator=generator)
    assert torch.equal(condot_path(z0, z1, torch.zeros(5)).z_t, z0)
    torch.testing.assert_close(condot_path(z0, z1, torch.ones(5)).z_t, z1)
    t = torch.rand(5, generator=generator)
    h = 1e-3
    derivative = (condot_path(z0, z1, t + h).z_t - condot_path(z0, z1, t - h).z_t) / (2 * h)
    torch.testing.assert_close(condot_path(z0, z1, t).target_velocity, derivative, atol=1e-3, rtol=1e-3)


def test_condot_path_rejects_mismatched_shapes():
    with pytest.raises(ValueError, match=r"t must have shape \[B\] = \[4\]"):
        condot_path(torch.zeros(4, 2), torch.zeros(4, 2), torch.zeros(4, 1))


def squared_cost(z0, z1):
    return float((z0 - z1).square().sum())


def test_ot_coupling_is_a_permutation_that_lowers_the_transport_cost():
    generator = torch.Generator().manual_seed(0)
    z0, z1 = torch.randn(64, 4, generator=generator), torch.randn(64, 4, generator=generator) + 1.0
    permutation = ot_coupling(z0, z1)
    assert sorted(permutation.tolist()) == list(range(64))
    assert squared_cost(z0[permutation], z1) < 0.8 * squared_cost(z0, z1)


def test_ot_coupling_finds_the_brute_force_optimum():
    generator = torch.Generator().manual_seed(1)
    z0, z1 = torch.randn(6, 2, generator=generator), torch.randn(6, 2, generator=generator)
    best = min(squared_cost(z0[list(p)], z1) for p in itertools.permutations(range(6)))
    assert math.isclose(squared_cost(z0[ot_coupling(z0, z1)], z1), best, rel_tol=1e-9)


def test_logit_normal_times_follow_the_generator_and_the_distribution():
    t = sample_logit_normal(20000, torch.Generator().manual_seed(0))
    assert torch.equal(t, sample_logit_normal(20000, torch.Generator().manual_seed(0)))
    assert not torch.equal(t, sample_logit_normal(20000, torch.Generator().manual_seed(1)))
    assert bool(((t > 0) & (t < 1)).all())
    logit = torch.log(t / (1 - t))
    assert abs(float(logit.mean())) < 0.03 and abs(float(logit.std()) - 1) < 0.03


def test_euler_takes_twenty_steps_at_the_grid_times():
    times = []
    euler_solve(lambda z, t: times.append(float(t)) or torch.zeros_like(z), torch.zeros(1), step_size=0.05)
    assert times == pytest.approx([0.05 * k for k in range(20)])
    with pytest.raises(ValueError, match="step_size must divide 1"):
        euler_solve(lambda z, t: z, torch.zeros(1), step_size=0.3)


def test_euler_integrates_straight_line_fields_exactly():
    """The CondOT field towards one point, v(z, t) = (z1 - z) / (1 - t), has straight trajectories."""
    generator = torch.Generator().manual_seed(0)
    z0, z1 = torch.randn(8, 3, generator=generator, dtype=torch.float64), torch.randn(3, dtype=torch.float64)
    torch.testing.assert_close(euler_solve(lambda z, t: (z1 - z) / (1 - t), z0), z1.expand(8, 3), atol=1e-9, rtol=0)
    shift = torch.tensor([1.0, -2.0, 0.5], dtype=torch.float64)
    torch.testing.assert_close(euler_solve(lambda z, t: shift.expand_as(z), z0), z0 + shift, atol=1e-12, rtol=0)


def eight_gaussians(n: int, generator: torch.Generator) -> torch.Tensor:
    angles = 2 * math.pi * torch.randint(0, 8, (n,), generator=generator) / 8
    centres = 2.0 * torch.stack([torch.cos(angles), torch.sin(angles)], dim=1)
    return centres + 0.1 * torch.randn(n, 2, generator=generator)


def sliced_wasserstein(a: torch.Tensor, b: torch.Tensor, generator: torch.Generator, projections: int = 64) -> float:
    """Mean over random directions of the 1-D W1 distance between equally many projected samples."""
    directions = torch.randn(2, projections, generator=generator)
    directions = directions / directions.norm(dim=0)
    return float((torch.sort(a @ directions, dim=0).values - torch.sort(b @ directions, dim=0).values).abs().mean())


class ToyVelocity(nn.Module):
    """v(z, t) for 2-D points: an MLP on [z, sin/cos features of t]."""

    def __init__(self) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(2 + 8, 128), nn.SiLU(), nn.Linear(128, 128), nn.SiLU(), nn.Linear(128, 2))

    def forward(self, z: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        angles = t.reshape(-1, 1).expand(z.shape[0], 1) * torch.arange(1, 5) * math.pi
        return self.net(torch.cat([z, torch.sin(angles), torch.cos(angles)], dim=1))


def test_flow_core_learns_eight_gaussians():
    """Sliced-Wasserstein threshold 0.2: noise vs target scores about 0.5, two target draws about 0.05,
    and this run about 0.13; every mode must hold at least 5% of the samples (12.5% is perfect)."""
    torch.manual_seed(0)
    generator = torch.Generator().manual_seed(0)
    velocity = ToyVelocity()
    optimizer = torch.optim.Adam(velocity.parameters())
    schedule = OptimiserConfig(iterations=800, lr=2e-3, warmup_steps=20)
    for step in range(schedule.iterations):
        optimizer.param_groups[0]["lr"] = learning_rate(step, schedule)
        z1 = eight_gaussians(256, generator)
        z0 = torch.randn(256, 2, generator=generator)
        path = condot_path(z0[ot_coupling(z0, z1)], z1, sample_logit_normal(256, generator))
        loss = (velocity(path.z_t, path.t) - path.target_velocity).square().mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    with torch.no_grad():
        noise = torch.randn(2000, 2, generator=generator)
        samples = euler_solve(velocity, noise)
    target = eight_gaussians(2000, generator)
    assert sliced_wasserstein(samples, target, generator) < 0.2
    assert sliced_wasserstein(noise, target, generator) > 0.4
    angles = 2 * math.pi * torch.arange(8) / 8
    modes = 2.0 * torch.stack([torch.cos(angles), torch.sin(angles)], dim=1)
    nearest = torch.cdist(samples, modes).min(dim=1)
    share_per_mode = torch.bincount(nearest.indices[nearest.values < 0.5], minlength=8) / len(samples)
    assert float(share_per_mode.min()) > 0.05, share_per_mode
