"""Flow matching pieces: the CondOT path, exact mini-batch OT coupling, the t sampler, the Euler solver."""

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


def euler_times(step_size: float = 0.05, device: torch.device | str = "cpu", dtype=torch.float32) -> Tensor:
    """The explicit-Euler step times t_k = k h, k = 0 .. n - 1, n = round(1 / h), as `euler_solve` uses them."""
    steps = round(1.0 / step_size)
    if abs(steps * step_size - 1.0) > 1e-9:
        raise ValueError(f"step_size must divide 1 into whole steps; got {step_size}")
    return torch.tensor([k * step_size for k in range(steps)], device=device, dtype=dtype)


def euler_solve(velocity: Callable[[Tensor, Tensor], Tensor], z0: Tensor, step_size: float = 0.05) -> Tensor:
    """Integrate dz/dt = velocity(z, t) from t = 0 to 1 by explicit Euler: z_{k+1} = z_k + h v(z_k, t_k).

    t_k = `euler_times(step_size)` (20 steps for h = 0.05); `velocity` gets t as a 0-d tensor.
    """
    z = z0
    for t in euler_times(step_size, z0.device, z0.dtype):
        z = z + step_size * velocity(z, t)
    return z
