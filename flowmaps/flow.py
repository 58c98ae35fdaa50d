"""Flow matching pieces: the CondOT path, exact mini-batch OT coupling, the t sampler, the fixed-step ODE solvers."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment
from torch import Tensor


@dataclass
class PathSample:
    """A point on the path: z_t [B, ...], t [B], and the velocity d z_t / dt the network regresses."""

    z_t: Tensor
    t: Tensor
    target_velocity: Tensor


def condot_path(z0: Tensor, z1: Tensor, t: Tensor) -> PathSample:
    """Conditional optimal-transport path with sigma = 0.

        z_t = (1 - t) z0 + t z1,    u_t = d z_t / dt = z1 - z0.
    z0 is the noise end, z1 the data end; t [B] broadcasts over the trailing axes.
    """
    if z0.shape != z1.shape:
        raise ValueError(f"z0 and z1 must have the same shape; got {tuple(z0.shape)} and {tuple(z1.shape)}")
    if tuple(t.shape) != (z0.shape[0],):
        raise ValueError(f"t must have shape [B] = [{z0.shape[0]}]; got {tuple(t.shape)}")
    t_b = t.view(-1, *([1] * (z0.dim() - 1)))
    return PathSample(z_t=(1 - t_b) * z0 + t_b * z1, t=t, target_velocity=z1 - z0)


def ot_coupling(z0: Tensor, z1: Tensor) -> Tensor:
    """Permutation `perm` [B] such that pairs (z0[perm[i]], z1[i]) solve the exact mini-batch OT problem.

        perm = argmin over permutations pi of sum_i ||z0[pi(i)] - z1[i]||^2,
    solved by the Hungarian method (scipy's linear_sum_assignment). Only z0 is permuted, so z1 stays
    aligned with its conditioning.
    """
    if z0.shape != z1.shape or z0.dim() != 2:
        raise ValueError(f"z0 and z1 must both be [B, d]; got {tuple(z0.shape)} and {tuple(z1.shape)}")
    cost = torch.cdist(z1.detach().double(), z0.detach().double()).square().cpu().numpy()
    rows, columns = linear_sum_assignment(cost)
    permutation = np.empty(len(rows), dtype=np.int64)
    permutation[rows] = columns
    return torch.from_numpy(permutation).to(z0.device)


def sample_logit_normal(batch_size: int, generator: torch.Generator, device: torch.device | str = "cpu") -> Tensor:
    """t = sigmoid(s), s ~ N(0, 1): [B] times in (0, 1) concentrated around 1/2."""
    return torch.sigmoid(torch.randn(batch_size, generator=generator, device=device))


Velocity = Callable[[Tensor, Tensor], Tensor]


def _euler_step(velocity: Velocity, z: Tensor, h: float, t: Tensor) -> Tensor:
    """z + h v(z, t_k)."""
    return z + h * velocity(z, t[0])


def _midpoint_step(velocity: Velocity, z: Tensor, h: float, t: Tensor) -> Tensor:
    """z + h v(z + h/2 v(z, t_k), t_k + h/2)."""
    return z + h * velocity(z + (h / 2) * velocity(z, t[0]), t[1])


def _heun_step(velocity: Velocity, z: Tensor, h: float, t: Tensor) -> Tensor:
    """The explicit trapezoid: k1 = v(z, t_k), k2 = v(z + h k1, t_k + h); z + h/2 (k1 + k2)."""
    k1 = velocity(z, t[0])
    return z + (h / 2) * (k1 + velocity(z + h * k1, t[1]))


def _rk4_step(velocity: Velocity, z: Tensor, h: float, t: Tensor) -> Tensor:
    """Classical Runge-Kutta: k1 at (z, t_k), k2 at (z + h/2 k1, t_k + h/2), k3 at (z + h/2 k2, t_k + h/2),
    k4 at (z + h k3, t_k + h); z + h/6 (k1 + 2 k2 + 2 k3 + k4)."""
    k1 = velocity(z, t[0])
    k2 = velocity(z + (h / 2) * k1, t[1])
    k3 = velocity(z + (h / 2) * k2, t[1])
    k4 = velocity(z + h * k3, t[2])
    return z + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)


# Per solver: its step, the velocity evaluations a step makes, and the grid its times lie on: points a
# step (its start, and its middle where it evaluates there) and whether a step also evaluates at the
# next one's start (so the last at t = 1).
_SCHEMES = {
    "euler": (_euler_step, 1, 1, False),
    "midpoint": (_midpoint_step, 2, 2, False),
    "heun": (_heun_step, 2, 1, True),
    "rk4": (_rk4_step, 4, 2, True),
}
SOLVERS = tuple(_SCHEMES)
# How a sample is integrated unless a command or method is told otherwise (the paper: euler, steps of 0.05).
DEFAULT_SOLVER, DEFAULT_NFE = "euler", 20


def solver_steps(solver: str, nfe: int) -> int:
    """The whole steps `solver` takes on [0, 1] with `nfe` velocity evaluations; a ValueError naming the
    solver where it cannot use nfe in whole steps (midpoint and heun: an even nfe, rk4: a multiple of 4)."""
    if solver not in _SCHEMES:
        raise ValueError(f"unknown ODE solver {solver!r}; choose from {', '.join(SOLVERS)}")
    per_step = _SCHEMES[solver][1]
    if isinstance(nfe, bool) or not isinstance(nfe, int) or nfe < per_step or nfe % per_step:
        raise ValueError(
            f"{solver} evaluates the velocity {per_step} time{'s' * (per_step > 1)} a step, so nfe must be a "
            f"positive multiple of {per_step}; got {nfe!r}"
        )
    return nfe // per_step


def evaluation_times(
    solver: str = DEFAULT_SOLVER, nfe: int = DEFAULT_NFE, device: torch.device | str = "cpu", dtype=torch.float32
) -> Tensor:
    """Every time at which `ode_solve(..., solver, nfe)` evaluates the velocity, in order, once each: the
    tensor the solver takes its times from, so that a plan of these times (`inference.plan`) holds each of
    them bit for bit.

    With n steps of h = 1 / n and t_k = k h: euler t_0 .. t_{n-1}; heun t_0 .. t_n; midpoint the steps'
    starts and middles, j h/2 for j = 0 .. 2n - 1; rk4 j h/2 for j = 0 .. 2n.
    """
    steps = solver_steps(solver, nfe)
    _, _, per_step, to_next = _SCHEMES[solver]
    spacing = 1.0 / (per_step * steps)  # (2k) (h / 2) is k h exactly: halving a float is exact
    return torch.tensor([j * spacing for j in range(per_step * steps + to_next)], device=device, dtype=dtype)


def ode_solve(velocity: Velocity, z0: Tensor, solver: str = DEFAULT_SOLVER, nfe: int = DEFAULT_NFE) -> Tensor:
    """Integrate dz/dt = velocity(z, t) from t = 0 to 1 in fixed steps, `nfe` velocity evaluations in all.

    solver (`SOLVERS`): euler (1 evaluation a step, first order), midpoint or heun (2, second order), rk4
    (4, fourth order); n = nfe / evaluations a step, h = 1 / n. `velocity` gets t as a 0-d tensor, one of
    `evaluation_times(solver, nfe)`. Euler at nfe = 20: z_{k+1} = z_k + 0.05 v(z_k, 0.05 k).
    """
    steps = solver_steps(solver, nfe)
    times = evaluation_times(solver, nfe, z0.device, z0.dtype)
    step, _, per_step, to_next = _SCHEMES[solver]
    h, z = 1.0 / steps, z0
    for k in range(steps):
        z = step(velocity, z, h, times[per_step * k : per_step * k + per_step + to_next])
    return z
