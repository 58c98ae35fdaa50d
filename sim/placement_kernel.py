"""The compiled loop of `sim.placement_driver.trajectory_boxes`: every placement of a trajectory in one call.

The loop does what `placement._move` does call by call - the object's occupied and reserved
rectangles, the 32 rejection draws of its `FootprintSampler`, the first free draw, else the grid
fallback - on arrays packed by `sim.placement_driver`, and returns where it needs Python (the numba facts
this relies on are in docs/reference/numba.md):

- The rejection draws are exact: the same IEEE operations in the same order as numpy's, and
  `ndtri` is scipy's own C function (`scipy.special.cython_special`), called through its address.
- The grid fallback is not exact here (numpy's `exp`, its pairwise sums and the BLAS product differ
  from compiled loops in the last bits), so its draw is checked: the fallback's cell is accepted only
  when the random number lies more than `GUARD` from both ends of the cell's CDF interval. A
  computed CDF is within about 1e-12 of numpy's (thousands of cells), so numpy would pick the same
  cell. Otherwise the loop stops and the caller redraws that fallback with numpy (`placement._grid_centre`).

The random numbers are drawn by the caller in advance (the generator's doubles, in order) and the
loop says how many it used. Compiled once per machine: numba caches the machine code next to this
file (`__pycache__`), so later processes load it in a fraction of a second.
"""

from __future__ import annotations

import llvmlite.binding as llvm
import numba
import numpy as np
from numba import types
from numba.extending import get_cython_function_address

GUARD = 1e-9  # how far a fallback's random number must lie from its cell's CDF ends to be trusted
DONE, HAND_BACK = 0, 1  # how the loop returns: finished, or a fallback for numpy (not vouched for, or no free spot)

llvm.add_symbol("flowmaps_scipy_ndtri", get_cython_function_address("scipy.special.cython_special", "ndtri"))
_ndtri = types.ExternalFunction("flowmaps_scipy_ndtri", types.float64(types.float64))


@numba.njit(cache=True, nogil=True)
def _hits(cx, cy, grown, n_blocked):
    for r in range(n_blocked):
        if cx > grown[r, 0] and cx < grown[r, 2] and cy > grown[r, 1] and cy < grown[r, 3]:
            return True
    return False


@numba.njit(cache=True, nogil=True)
def _draw(s, comp, j, axis, lo, hi, span, table, buf, pos, tries):
    """Coordinate `axis` of sampler s's draw j from component comp, as `FootprintSampler.sample` computes it."""
    if comp == 0:
        v = lo[s, axis] + span[s, axis] * buf[pos + 3 * tries + 2 * j + axis]
    else:
        a, b = table[s, comp, 0, axis], table[s, comp, 1, axis]
        x = _ndtri(table[s, comp, 2, axis] + table[s, comp, 3, axis] * buf[pos + tries + 2 * j + axis])
        x = a if not x >= a else x  # np.maximum(x, a)
        x = b if not x <= b else x  # np.minimum(x, b)
        v = table[s, comp, 4, axis] + table[s, comp, 5, axis] * (table[s, comp, 6, axis] * x)
    v = lo[s, axis] if not v >= lo[s, axis] else v
    return hi[s, axis] if not v <= hi[s, axis] else v


@numba.njit(cache=True, nogil=True)
def _rejection(s, lo, hi, span, cdf, n_cdf, table, buf, pos, tries, grown, n_blocked):
    """The first of sampler s's `tries` draws from buf[pos:pos + 5 tries] clear of `grown`: (found, x, y)."""
    for j in range(tries):
        u = buf[pos + j]
        comp = 0
        while comp < n_cdf[s] and cdf[s, comp] <= u:  # searchsorted(side="right")
            comp += 1
        x = _draw(s, comp, j, 0, lo, hi, span, table, buf, pos, tries)
        y = _draw(s, comp, j, 1, lo, hi, span, table, buf, pos, tries)
        if not _hits(x, y, grown, n_blocked):
            return True, x, y
    return False, 0.0, 0.0


@numba.njit(cache=True, nogil=True)
def _fallback(
    s,
    w,
    d,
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
    blocked,
    grown,
    n_blocked,
    u,
    scratch,
    guard,
):
    """The grid fallback's cell for random number u: (status, x, y), status DONE or HAND_BACK."""
    fx0, fy0, fx1, fy1 = rect[s, 0], rect[s, 1], rect[s, 2], rect[s, 3]
    ox, nx, oy, ny = grid_off[s, 0], grid_n[s, 0], grid_off[s, 1], grid_n[s, 1]
    H = n_hot[s]
    xs = np.empty(nx + n_blocked)
    ys = np.empty(ny + n_blocked)
    xs[:nx], ys[:ny] = gx[ox : ox + nx], gy[oy : oy + ny]
    mx, my = nx, ny
    for r in range(n_blocked):  # the centres pushed against each blocked rectangle
        c = blocked[r, 2] + w / 2
        if c <= fx1 + 1e-12:
            xs[mx] = c
            mx += 1
        c = blocked[r, 3] + d / 2
        if c <= fy1 + 1e-12:
            ys[my] = c
            my += 1
    ex = np.empty((mx, 3))  # the Gaussians' factors per axis (the x ones weighted)
    ey = np.empty((my, 3))
    for h in range(H):
        for i in range(mx):
            ex[i, h] = np.exp(-0.5 * ((xs[i] - mu[s, h, 0]) / sd[s, h, 0]) ** 2) * coef[s, h]
        for j in range(my):
            ey[j, h] = np.exp(-0.5 * ((ys[j] - mu[s, h, 1]) / sd[s, h, 1]) ** 2)
    weights = scratch[: mx * my]
    norm = max(total[s], 1e-300)
    summed = 0.0
    for i in range(mx):
        x = xs[i]
        x_in = x >= fx0 and x <= fx1
        for j in range(my):
            y = ys[j]
            k = i * my + j
            weights[k] = 0.0
            if not (x_in and y >= fy0 and y <= fy1 and total[s] > 0):
                continue
            if _hits(x, y, grown, n_blocked):
                continue
            g = 0.0
            for h in range(H):
                g += ex[i, h] * ey[j, h]
            weights[k] = (ud[s] + g) / norm
            summed += weights[k]
    if summed <= 0:  # no free spot: numpy's fallback raises the error
        return HAND_BACK, 0.0, 0.0
    running, previous = 0.0, 0.0
    for k in range(mx * my):  # the first cell whose CDF value exceeds u
        running += weights[k]
        cdf = running / summed
        if cdf > u:
            if cdf - u <= guard or (k > 0 and u - previous <= guard) or weights[k] <= 0:
                return HAND_BACK, 0.0, 0.0
            return DONE, xs[k // my], ys[k % my]
        previous = cdf
    return HAND_BACK, 0.0, 0.0


_i8, _f8, _b1 = types.int64, types.float64, types.boolean
_SIGNATURE = types.UniTuple(_i8, 3)(
    _i8,
    _i8,
    _i8[:, ::1],
    _b1[:, ::1],
    _i8[:, ::1],
    _f8[::1],
    _f8[:, ::1],
    _f8[:, ::1],
    _b1[::1],
    _f8[:, :, ::1],
    _f8[:, ::1],
    _f8[:, ::1],
    _f8[:, ::1],
    _f8[:, ::1],
    _i8[::1],
    _f8[:, :, :, ::1],
    _f8[:, ::1],
    _f8[:, ::1],
    _f8[::1],
    _f8[::1],
    _f8[:, ::1],
    _f8[:, :, ::1],
    _f8[:, :, ::1],
    _i8[::1],
    _i8[:, ::1],
    _i8[:, ::1],
    _f8[::1],
    _f8[::1],
    _f8[:, ::1],
    _i8[::1],
    _f8[::1],
    _i8,
    _f8,
)


@numba.njit(_SIGNATURE, cache=True, nogil=True)  # compiled (or loaded from the cache) on import
def place_calls(
    start,
    pos,
    calls,
    keep,
    rows,
    sizes_z,
    boxes,
    rects,
    placed,
    out,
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
    reserved_off,
    buf,
    tries,
    guard,
):
    """Run calls[start:] ([C, 4]: hour, object, receptacle, the pair's id in the packed arrays).

    Hour h's placed mask starts as keep[h] and rows[h] is its assignment; out[h] gets the boxes when
    its last call is done. `tries`: placement.REJECTION_TRIES; `guard`: GUARD (a test passes 1 to hand
    every fallback back). Returns (call, pos, status): the call it stopped at (len(calls) when done), the
    next unused random number in buf, and why it stopped.
    """
    n_calls, n_obj = calls.shape[0], rows.shape[1]
    max_r = n_obj + reserved.shape[0]
    blocked = np.empty((max_r, 4))
    grown = np.empty((max_r, 4))
    scratch = np.empty(0)
    for c in range(start, n_calls):
        h, i, rec, s = calls[c, 0], calls[c, 1], calls[c, 2], calls[c, 3]
        if c == 0 or calls[c - 1, 0] != h:
            placed[:] = keep[h]
        n_blocked = 0
        for j in range(n_obj):  # the occupied rectangles in object order, then the reserved ones
            if placed[j] and rows[h, j] == rec:
                blocked[n_blocked] = rects[j]
                n_blocked += 1
        for r in range(reserved_off[s], reserved_off[s + 1]):
            blocked[n_blocked] = reserved[r]
            n_blocked += 1
        w, d = footprint[s, 0], footprint[s, 1]
        g0, g1, g2, g3 = -w / 2 + 1e-9, -d / 2 + 1e-9, w / 2 - 1e-9, d / 2 - 1e-9
        for r in range(n_blocked):
            grown[r, 0], grown[r, 1] = blocked[r, 0] + g0, blocked[r, 1] + g1
            grown[r, 2], grown[r, 3] = blocked[r, 2] + g2, blocked[r, 3] + g3
        if n_cdf[s] > 0:
            found, cx, cy = _rejection(s, lo, hi, span, cdf, n_cdf, table, buf, pos, tries, grown, n_blocked)
            pos += 5 * tries
        else:  # one centre left: no draws
            cx, cy = (lo[s, 0] + hi[s, 0]) / 2, (lo[s, 1] + hi[s, 1]) / 2
            found = not _hits(cx, cy, grown, n_blocked)
        if not found:
            cells = (grid_n[s, 0] + n_blocked) * (grid_n[s, 1] + n_blocked)
            if scratch.shape[0] < cells:
                scratch = np.empty(2 * cells)
            status, cx, cy = _fallback(
                s,
                w,
                d,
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
                blocked,
                grown,
                n_blocked,
                buf[pos],
                scratch,
                guard,
            )
            if status != DONE:
                return c, pos, status
            pos += 1
        boxes[i, 0], boxes[i, 1], boxes[i, 2] = cx, cy, footprint[s, 2]
        boxes[i, 3], boxes[i, 4], boxes[i, 5] = w, d, sizes_z[i]
        rects[i, 0], rects[i, 1], rects[i, 2], rects[i, 3] = cx - w / 2, cy - d / 2, cx + w / 2, cy + d / 2
        placed[i] = True
        if c == n_calls - 1 or calls[c + 1, 0] != h:
            out[h] = boxes
    return n_calls, pos, DONE
