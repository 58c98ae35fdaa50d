"""The exact posterior of the habit model (`sim.habits`, whose notation it uses): where an object is at
tau_f, given every object's receptacle at tau.

Given z_tau the objects are independent: an episode's draws depend only on z, and the background
chains on nothing but the clock. With m^i_tau the background marginal,
      L_i(z) = p(x^i_tau | z_tau = z) = u_i(z) h_i(x^i | z) + (1 - u_i(z)) m^i_tau(x^i),
      p(z_tau = z | scene) proportional to p(z_tau = z) prod_i L_i(z).
For the query object, P(in use | z, x) = u h(x | z) / L(z). Propagating to tau_f, with
C(z) = prod_t A_t[z, z] (the episode lasts) and B = prod_t A_t - diag(C) (it ended, z_tau_f = z'):
      p(x_tau_f) = sum_z p(z | scene) { C(z) [P(use) e_x + P(free) b] + sum_z' B[z, z'] [u(z') h(. | z')
                   + (1 - u(z')) (P(use) m_tau_f + P(free) b)] },
where b = S e_x + sum_t (1 - sigma_t) prod_{s > t} sigma_s q_{j(t+1)} is the background propagated
from x (S = prod_t sigma_t; with one phase b = S e_x + (1 - S) q) and m_t = m_{t-1} P_{t-1} is
precomputed per object (m_0 = q_{j(0)}). Only K x K products and closed forms: exact, and cheap enough
to answer every query of an evaluation.
"""

from __future__ import annotations

from sim.habits import HabitModel, K, T, habit_model
from sim.homespec import HomeSpec

import numpy as np


def activity_posterior(home: HomeSpec, habit: int, scene_at_tau, tau: int) -> np.ndarray:
    """p(z_tau | scene at tau) [K], from p(z_tau) prod_i L_i(z); see the module docstring."""
    model = habit_model(home, habit)
    scene = _scene_locals(model, scene_at_tau)
    _check_time(tau, tau)
    post = model.activity_marginals[tau].copy()
    for i, local in enumerate(scene):
        post *= _likelihood(model, i, local, tau)
    total = post.sum()
    if total <= 0:
        raise ValueError(
            f"the scene at tau={tau} is impossible under habit {habit}: no activity explains "
            f"where every object is; pass an assignment produced by this habit's simulate"
        )
    return post / total


def posterior(
    home: HomeSpec, habit: int, object_cls: str, scene_at_tau, tau: int, tau_f: int
) -> tuple[np.ndarray, np.ndarray]:
    """Exact p(receptacle of `object_cls` at tau_f | every object's receptacle at tau).

    `scene_at_tau` is the receptacle index of every object at tau (`Trajectory.assignment[tau]`).
    Returns (candidate receptacle indices [n], probabilities [n]) summing to 1.
    """
    model = habit_model(home, habit)
    _check_time(tau, tau_f)
    i = model.object_index(object_cls)
    x = _scene_locals(model, scene_at_tau)[i]
    post_z = activity_posterior(home, habit, scene_at_tau, tau)
    lik = _likelihood(model, i, x, tau)
    in_use = np.divide(model.usage[i] * model.use_dist[i][:, x], lik, out=np.zeros(K), where=lik > 0)
    lasts = np.ones(K)
    reach = np.eye(K)
    for t in range(tau, tau_f):
        lasts *= np.diagonal(model.activity_kernels[t])
        reach = reach @ model.activity_kernels[t]
    ended = reach - np.diag(lasts)  # B[z, z']: the episode ended and the activity at tau_f is z'
    seen = np.zeros(len(model.candidates[i]))
    seen[x] = 1.0
    free = model.background_from(i, x, tau, tau_f)
    hidden = model.background_marginal(i, tau_f)
    p_lasts = post_z * lasts
    p = p_lasts @ in_use * seen + p_lasts @ (1 - in_use) * free
    beta = post_z @ ended  # mass of each activity at tau_f after the episode ended
    gamma = (post_z * in_use) @ ended  # ... of which the object was in use at tau
    u = model.usage[i]
    p = p + (beta * u) @ model.use_dist[i]
    p = p + ((1 - u) * gamma).sum() * hidden + ((1 - u) * (beta - gamma)).sum() * free
    return model.candidates[i].copy(), p / p.sum()


def _likelihood(model: HabitModel, i: int, local: int, tau: int) -> np.ndarray:
    """L_i(z) [K] = u_i(z) h_i(x | z) + (1 - u_i(z)) m^i_tau(x)."""
    u = model.usage[i]
    return u * model.use_dist[i][:, local] + (1 - u) * model.background_marginal(i, tau)[local]


def _scene_locals(model: HabitModel, scene_at_tau) -> list[int]:
    """Receptacle indices of the scene -> each object's candidate position."""
    scene = np.asarray(scene_at_tau)
    if scene.shape != (len(model.classes),):
        raise ValueError(
            f"scene_at_tau must hold one receptacle index per object ({len(model.classes)}), "
            f"got shape {scene.shape}; pass Trajectory.assignment[tau]"
        )
    out = []
    for i, rec in enumerate(scene):
        hits = np.flatnonzero(model.candidates[i] == rec)
        if len(hits) == 0:
            raise ValueError(
                f"{model.classes[i]} is on receptacle {int(rec)}, which cannot hold it "
                f"(candidates: {model.candidates[i].tolist()})"
            )
        out.append(int(hits[0]))
    return out


def _check_time(tau: int, tau_f: int) -> None:
    if not 0 <= tau <= tau_f < T:
        raise ValueError(f"need 0 <= tau <= tau_f < {T}, got tau={tau}, tau_f={tau_f}")
