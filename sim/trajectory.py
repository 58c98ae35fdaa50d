"""Trajectories: runs of the habit model (`sim.habits`) drawn hour by hour, and `Trajectory`, one home's
run under one habit with its object boxes (the data contract).
"""

from __future__ import annotations

from dataclasses import dataclass

from sim.habits import RHYTHM, K, T, habit_model
from sim.homespec import HomeSpec
from sim.placement_driver import trajectory_boxes

import numpy as np


def _categorical(cum: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Index k with cum[k-1] < u <= cum[k] along the last axis; u in (0, 1], cum ends in exactly 1."""
    return (cum < u[..., None]).sum(-1)


def _hold(values: np.ndarray, events: np.ndarray, carry: np.ndarray) -> np.ndarray:
    """x[k] = values[k] where events[k], else x[k - 1] (x[-1] = carry): a state that is redrawn on events.

    values [C, ...], events broadcastable to it, carry values.shape[1:].
    """
    if len(values) == 1:
        return np.where(events, values, carry[None])
    events = np.broadcast_to(events, values.shape)
    steps = np.arange(1, len(values) + 1).reshape((-1,) + (1,) * (values.ndim - 1))
    last = np.maximum.accumulate(np.where(events, steps, 0), axis=0)  # 0: nothing since the carry
    return np.take_along_axis(np.concatenate([carry[None], values]), last, axis=0)


def _cumulative(p: np.ndarray) -> np.ndarray:
    """Cumulative sums along the last axis that end in exactly 1 wherever a row has mass."""
    cum = np.cumsum(p, axis=-1)
    total = cum[..., -1:]
    cum = np.where(total > 0, cum / np.where(total > 0, total, 1.0), 1.0)
    cum[..., -1] = 1.0
    return cum


def sample_assignments(
    home: HomeSpec, habit: int, rng: np.random.Generator, n_rollouts: int = 1, hours: int = T
) -> tuple[np.ndarray, np.ndarray]:
    """Draw `n_rollouts` independent runs of the model over the first `hours` hours.

    Returns (assignment [n_rollouts, hours, N_obj] receptacle indices, activity [n_rollouts, hours]).
    """
    if not 1 <= hours <= T:
        raise ValueError(f"hours must be in 1..{T}, got {hours}")
    model = habit_model(home, habit)
    n_obj = len(model.classes)
    width = max(len(c) for c in model.candidates)
    cand = np.zeros((n_obj, width), dtype=np.int64)
    n_phase = len(model.phase_dist[0])
    q = np.zeros((n_phase, n_obj, width))
    h = np.zeros((n_obj, K, width))
    for i in range(n_obj):
        n = len(model.candidates[i])
        cand[i, :n] = model.candidates[i]
        q[:, i, :n] = model.phase_dist[i]
        h[i, :, :n] = model.use_dist[i]
    next_phase = model.phase[(np.arange(T) + 1) % T]
    q_cum, h_cum = _cumulative(q), _cumulative(h)
    a_cum = _cumulative(model.activity_kernels)
    objects = np.arange(n_obj)
    R = n_rollouts

    def uniform(n):
        return 1.0 - rng.random(n)  # in (0, 1]

    # Every hour draws the same numbers whatever the state (activity R, then R x N_obj each for the
    # episode's usage and use place, the move test and the move's destination), so a block of hours is
    # drawn at once and the chain is vectorised over it; only the activity chain is stepped hour by hour.
    first = uniform(R + 3 * R * n_obj)
    z = _categorical(_cumulative(RHYTHM[0]), first[:R])
    use0, y0, r0 = first[R:].reshape(3, R, n_obj)
    use = use0 <= model.usage[:, z].T
    y = _categorical(h_cum[objects, z[:, None]], y0)
    r = _categorical(q_cum[model.phase[0]], r0)
    assignment = np.zeros((n_rollouts, hours, n_obj), dtype=np.int64)
    activity = np.zeros((n_rollouts, hours), dtype=np.int64)
    assignment[:, 0] = cand[objects, np.where(use, y, r)]
    activity[:, 0] = z
    # hours per block: many at once for few rollouts; one at a time where the rollouts fill the vectors
    block = max(1, (1 << 16) // (R * n_obj * width))
    for t0 in range(0, hours - 1, block):
        t1 = min(hours - 1, t0 + block)  # steps t0..t1-1 give hours t0+1..t1
        draws = uniform((t1 - t0) * (R + 4 * R * n_obj)).reshape(t1 - t0, R + 4 * R * n_obj)
        u_use, u_y, u_moved, u_r = draws[:, R:].reshape(t1 - t0, 4, R, n_obj).transpose(1, 0, 2, 3)
        zs = np.empty((t1 - t0, R), dtype=np.int64)
        for k, t in enumerate(range(t0, t1)):
            zs[k] = _categorical(a_cum[t, z if k == 0 else zs[k - 1]], draws[k, :R])
        # a new activity starts an episode: usage and use place are redrawn where the activity changed
        changed = zs != np.concatenate([z[None], zs[:-1]])
        new_use = u_use <= model.usage[:, zs].transpose(1, 2, 0)
        new_y = _categorical(h_cum[objects, zs[..., None]], u_y)
        use = _hold(new_use, changed[..., None], use)
        y = _hold(new_y, changed[..., None], y)
        r = _hold(_categorical(q_cum[next_phase[t0:t1], None], u_r), u_moved > model.stay[t0:t1, None, None], r)
        assignment[:, t0 + 1 : t1 + 1] = cand[objects, np.where(use, y, r)].transpose(1, 0, 2)
        activity[:, t0 + 1 : t1 + 1] = zs.T
        z, use, y, r = zs[-1], use[-1], y[-1], r[-1]
    return assignment, activity


@dataclass(frozen=True)
class Trajectory:
    """One home under one habit over T hours (the data contract), plus the latent activity."""

    habit: int
    seed: int  # the home's seed (layout, tie-breaks, placement hotspots)
    assignment: np.ndarray  # [T, N_obj] receptacle index per hour and object
    boxes: np.ndarray  # [T, N_obj, 6] object boxes (cx, cy, cz, sx, sy, sz), metres
    receptacle_boxes: np.ndarray  # [N_rec, 6]
    activity: np.ndarray  # [T] index into ACTIVITIES; latent, never shown to a method


def simulate(home: HomeSpec, habit: int, rng: np.random.Generator) -> Trajectory:
    """Simulate `home` under `habit` for T hours; the same generator state gives the same trajectory."""
    assignment, activity = sample_assignments(home, habit, rng)
    return Trajectory(
        habit,
        home.seed,
        assignment[0],
        trajectory_boxes(home, assignment[0], rng),
        home.receptacle_boxes(),
        activity[0],
    )
