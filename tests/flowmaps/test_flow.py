import itertools
import math
import re

import pytest
import torch
from torch import nn

from flowmaps.configs import OptimiserConfig
from flowmaps.flow import SOLVERS, condot_path, evaluation_times, ode_solve, ot_coupling, sample_logit_normal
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
    ode_solve(lambda z, t: times.append(float(t)) or torch.zeros_like(z), torch.zeros(1))
    assert times == [float(torch.tensor(0.05 * k)) for k in range(20)]
    assert torch.equal(evaluation_times("euler", 20), torch.tensor([k * 0.05 for k in range(20)]))


@pytest.mark.parametrize("solver, h", [("euler", 0.125), ("midpoint", 0.25), ("heun", 0.25), ("rk4", 0.5)])
def test_each_solver_evaluates_nfe_times_at_its_planned_times(solver, h):
    """At nfe = 8 a solver evaluates the velocity 8 times, each at one of `evaluation_times` (the very
    floats a plan looks up) and at every one of them, in steps of h: from 0 by h (by h / 2 where a step
    evaluates at its middle) up to 1 where a step evaluates at its end, else to the last step's start."""
    seen = []
    ode_solve(lambda z, t: seen.append(float(t)) or torch.ones_like(z), torch.zeros(1), solver, 8)
    times = [float(t) for t in evaluation_times(solver, 8)]
    middles, ends = solver in ("midpoint", "rk4"), solver in ("heun", "rk4")
    assert len(seen) == 8 and set(seen) == set(times)
    assert times == [j * (h / 2 if middles else h) for j in range(len(times))]
    assert times[-1] == (1.0 if ends else 1.0 - (h / 2 if middles else h))


@pytest.mark.parametrize(
    "solver, nfe, message",
    [
        (
            "midpoint",
            5,
            "midpoint evaluates the velocity 2 times a step, so nfe must be a positive multiple of 2; got 5",
        ),
        ("heun", 7, "heun evaluates the velocity 2 times"),
        ("rk4", 10, "rk4 evaluates the velocity 4 times a step, so nfe must be a positive multiple of 4; got 10"),
        ("rk4", 2, "multiple of 4; got 2"),
        ("euler", 0, "euler evaluates the velocity 1 time a step, so nfe must be a positive multiple of 1; got 0"),
        ("euler", 2.0, "got 2.0"),
        ("rk5", 4, "unknown ODE solver 'rk5'; choose from euler, midpoint, heun, rk4"),
    ],
)
def test_an_nfe_a_solver_cannot_use_in_whole_steps_is_refused(solver, nfe, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        ode_solve(lambda z, t: z, torch.zeros(1), solver, nfe)
    with pytest.raises(ValueError, match=re.escape(message)):
        evaluation_times(solver, nfe)


def test_euler_integrates_straight_line_fields_exactly():
    """The CondOT field towards one point, v(z, t) = (z1 - z) / (1 - t), has straight trajectories."""
    generator = torch.Generator().manual_seed(0)
    z0, z1 = torch.randn(8, 3, generator=generator, dtype=torch.float64), torch.randn(3, dtype=torch.float64)
    torch.testing.assert_close(ode_solve(lambda z, t: (z1 - z) / (1 - t), z0), z1.expand(8, 3), atol=1e-9, rtol=0)


@pytest.mark.parametrize("solver", SOLVERS)
def test_every_solver_integrates_a_time_linear_field_exactly(solver):
    """v(z, t) = a + b t: z(1) = z0 + a + b / 2, which Euler misses by b h / 2 and the others hit."""
    z0 = torch.randn(8, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    a, b = torch.tensor([1.0, -2.0, 0.5], dtype=torch.float64), torch.tensor([0.5, 1.0, -3.0], dtype=torch.float64)
    solved = ode_solve(lambda z, t: (a + b * t).expand_as(z), z0, solver, 4)
    exact = z0 + a + b / 2
    miss = b * 0.25 / 2 if solver == "euler" else torch.zeros(3, dtype=torch.float64)
    torch.testing.assert_close(exact - solved, miss.expand(8, 3), atol=1e-6, rtol=0)


@pytest.mark.parametrize("solver, order", [("euler", 1), ("midpoint", 2), ("heun", 2), ("rk4", 4)])
def test_each_solver_converges_at_its_order(solver, order):
    """dz/dt = sin(z) + t^2, a field that curves: the error at t = 1 against a fine RK4 solution shrinks by
    about 2^order each time the steps halve (8, 16, 32 steps)."""
    velocity = lambda z, t: torch.sin(z) + t * t
    z0 = torch.tensor([0.7, -1.3], dtype=torch.float64)
    exact = ode_solve(velocity, z0, "rk4", 8192)
    per_step = {"euler": 1, "midpoint": 2, "heun": 2, "rk4": 4}[solver]
    errors = [float((ode_solve(velocity, z0, solver, per_step * n) - exact).abs().max()) for n in (8, 16, 32)]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(2**order * 0.8 < r < 2**order * 1.25 for r in ratios), (errors, ratios)


def test_rk4_of_an_exponential_matches_its_taylor_polynomial():
    """One RK4 step of dz/dt = z is z0 (1 + h + h^2/2 + h^3/6 + h^4/24): the tableau's weights."""
    z0 = torch.tensor([1.0, 2.0], dtype=torch.float64)
    torch.testing.assert_close(ode_solve(lambda z, t: z, z0, "rk4", 4), z0 * (1 + 1 + 1 / 2 + 1 / 6 + 1 / 24))
    torch.testing.assert_close(ode_solve(lambda z, t: z, z0, "heun", 2), z0 * (1 + 1 + 1 / 2))
    torch.testing.assert_close(ode_solve(lambda z, t: z, z0, "midpoint", 2), z0 * (1 + 1 + 1 / 2))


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
        samples = ode_solve(velocity, noise)
    target = eight_gaussians(2000, generator)
    assert sliced_wasserstein(samples, target, generator) < 0.2
    assert sliced_wasserstein(noise, target, generator) > 0.4
    angles = 2 * math.pi * torch.arange(8) / 8
    modes = 2.0 * torch.stack([torch.cos(angles), torch.sin(angles)], dim=1)
    nearest = torch.cdist(samples, modes).min(dim=1)
    share_per_mode = torch.bincount(nearest.indices[nearest.values < 0.5], minlength=8) / len(samples)
    assert float(share_per_mode.min()) > 0.05, share_per_mode
