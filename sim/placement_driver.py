"""A trajectory's placements in one call: the arrays and random numbers that the compiled loop
(`sim.placement_kernel`) takes, and numpy's draw of the fallbacks it hands back.
"""

from __future__ import annotations

from sim import placement
from sim.homespec import HomeSpec
from sim.surfaces import PlacementError, _rect

import numpy as np


def trajectory_boxes(
    home: HomeSpec, assignment: np.ndarray, rng: np.random.Generator, *, guard: float | None = None
) -> np.ndarray:
    """Boxes [T, N_obj, 6] along an assignment [T, N_obj]; a box changes only when its object moves.

    The values and the generator's final state are those of `placement.place_objects` at hour 0 followed by
    `placement._move` at every hour with a move; the placements run in one compiled loop (`sim.placement_kernel`).
    `guard`: how far a grid fallback's random number must lie from its cell's CDF ends for the loop to
    keep its cell (default `placement_kernel.GUARD`; 1 redraws every fallback with numpy).
    """
    from sim import placement_kernel as kernel

    assignment = np.asarray(assignment)
    surf, sizes = placement._surfaces(home), [o.size for o in home.objects]
    n = len(sizes)
    if assignment.ndim != 2 or assignment.shape[1] != n:
        raise ValueError(
            f"assignment must hold one receptacle index per hour and object ([T, {n}]), got shape {assignment.shape}"
        )
    moves = assignment[1:] != assignment[:-1]
    hours = np.concatenate([[0], np.flatnonzero(moves.any(axis=1)) + 1])  # hour 0 and every hour with a move
    keep = np.zeros((len(hours), n), dtype=bool)  # who keeps its box at the start of each such hour
    keep[1:] = ~moves[hours[1:] - 1]
    rows = np.ascontiguousarray(assignment[hours], dtype=np.int64)
    hour, obj = np.nonzero(~keep)  # the placements, hour by hour, in object order
    recs = rows[hour, obj]
    packed = _Packed(surf, sizes, obj, recs)
    calls = np.stack([hour, obj, recs, packed.ids], axis=1).astype(np.int64)
    boxes, rects, placed = np.zeros((n, 6)), np.zeros((n, 4)), np.zeros(n, dtype=bool)
    out = np.zeros((len(hours), n, 6))
    state = rng.bit_generator.state
    buf = rng.random((5 * placement.REJECTION_TRIES + 1) * len(calls))  # the most a placement can draw, each
    drawn = _Drawn(buf)
    call = 0
    while True:
        call, drawn.pos, status = kernel.place_calls(
            call,
            drawn.pos,
            calls,
            keep,
            rows,
            packed.size_z,
            boxes,
            rects,
            placed,
            out,
            *packed.arrays,
            buf,
            placement.REJECTION_TRIES,
            kernel.GUARD if guard is None else guard,
        )
        if status == kernel.DONE:
            break
        # a fallback the compiled loop could not vouch for (or no room): numpy draws it, from the same number
        h, i, rec = (int(v) for v in calls[call, :3])
        sampler, w, d, z, grow = surf.footprint(rec, sizes[i])
        blocked = np.concatenate([rects[placed & (rows[h] == rec)], surf.reserved(i, rec)])
        cx, cy = placement._grid_centre(surf, rec, sampler, (w, d), blocked, blocked + grow, drawn)
        boxes[i] = (cx, cy, z, w, d, float(sizes[i][2]))
        rects[i], placed[i] = _rect(boxes[i]), True
        if call == len(calls) - 1 or calls[call + 1, 0] != h:
            out[h] = boxes
        call += 1
    rng.bit_generator.state = state
    rng.random(drawn.pos)  # leave the generator where drawing one number at a time would have
    # every hour shows the boxes of the last hour with a move
    return out[np.searchsorted(hours, np.arange(len(assignment)), side="right") - 1]


class _Drawn:
    """Random numbers drawn in advance, handed out in order (`random()` as `Generator.random()`)."""

    def __init__(self, buf: np.ndarray):
        self.buf, self.pos = buf, 0

    def random(self, size=None) -> float:
        if size is not None:
            raise ValueError("_Drawn hands out one number at a time")
        self.pos += 1
        return float(self.buf[self.pos - 1])


class _Packed:
    """A home's samplers and reserved rectangles as the arrays `placement_kernel.place_calls` reads,
    one entry per (object, receptacle) pair that the placements use."""

    def __init__(self, surf: placement._Surfaces, sizes, objects: np.ndarray, recs: np.ndarray):
        self.surf, self.sizes = surf, sizes
        self.size_z = np.array([float(size[2]) for size in sizes])
        pairs, self.ids = np.unique(objects * len(surf.fields) + recs, return_inverse=True)
        self.pairs = [(int(p) // len(surf.fields), int(p) % len(surf.fields)) for p in pairs]
        for i, rec in self.pairs:
            if (i, rec) not in surf.plan.slots:
                raise PlacementError(
                    f"{surf.classes[i]} is on receptacle {rec}, which surface_plan did not "
                    f"admit it to; assignments must come from sim.trajectory"
                )
        self._pack()

    def _pack(self) -> None:
        entries = [self.surf.footprint(rec, self.sizes[i]) for i, rec in self.pairs]
        S, H = len(entries), placement.MAX_HOTSPOTS
        lo, hi, span = np.zeros((S, 2)), np.zeros((S, 2)), np.zeros((S, 2))
        cdf, n_cdf, table = np.full((S, H + 1), np.inf), np.zeros(S, dtype=np.int64), np.zeros((S, H + 1, 7, 2))
        footprint, rect, ud, total = np.zeros((S, 3)), np.zeros((S, 4)), np.zeros(S), np.zeros(S)
        coef, mu, sd, n_hot = np.zeros((S, H)), np.zeros((S, H, 2)), np.ones((S, H, 2)), np.zeros(S, dtype=np.int64)
        grid_n = np.array([(len(e[0].grid_x), len(e[0].grid_y)) for e in entries], dtype=np.int64).reshape(S, 2)
        grid_off = np.zeros((S, 2), dtype=np.int64)
        grid_off[1:] = np.cumsum(grid_n, axis=0)[:-1]
        gx, gy = np.zeros(grid_n[:, 0].sum()), np.zeros(grid_n[:, 1].sum())
        for k, (sampler, w, d, z, _) in enumerate(entries):
            h = len(sampler.mu)
            lo[k], hi[k], span[k] = sampler.lo, sampler.hi, sampler.span
            if sampler.cdf is not None:
                cdf[k, : h + 1], n_cdf[k] = sampler.cdf, h + 1
            table[k, : h + 1] = sampler.table
            footprint[k], rect[k], ud[k], total[k] = (w, d, z), sampler.rect, sampler.uniform_density, sampler.total
            coef[k, :h], mu[k, :h], sd[k, :h], n_hot[k] = sampler.coef, sampler.mu, sampler.s, h
            (ox, oy), (nx, ny) = grid_off[k], grid_n[k]
            gx[ox : ox + nx], gy[oy : oy + ny] = sampler.grid_x, sampler.grid_y
        rects = [self.surf.reserved(i, rec) for i, rec in self.pairs]
        offsets = np.zeros(len(rects) + 1, dtype=np.int64)
        offsets[1:] = np.cumsum([len(r) for r in rects])
        reserved = np.concatenate(rects) if rects else np.zeros((0, 4))
        self.arrays = (
            lo,
            hi,
            span,
            cdf,
            n_cdf,
            table,
            footprint,
            rect,
            ud,
            total,
            coef,
            mu,
            sd,
            n_hot,
            grid_off,
            grid_n,
            gx,
            gy,
            reserved,
            offsets,
        )
