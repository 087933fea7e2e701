"""Terrain-aware stepping on the elevation map: footholds, swing apex, ground plane.

**Footholds.** From the Raibert point :math:`r` of a swing leg, every map cell :math:`c`
within ``search_radius`` whose patch (the cells within ``edge_margin``) is known is a
candidate; the spread :math:`\\delta(c)` of its patch's heights measures an edge, a gap or
a steep slope under the foot, and the patch is *safe* when :math:`\\delta \\le`
``max_roughness``. The foothold is the candidate of least cost

.. math::

    J(c) = \\lVert c - r \\rVert^2 + w_p \\lVert c - c_{prev} \\rVert^2
           + w_\\delta \\max(0, \\delta(c) - \\delta_{max})^2 ,

(:math:`c_{prev}` the leg's foothold of the last refresh of the same swing, which keeps
the choice steady; :math:`w_\\delta` = ``roughness_weight``: an edge of 12 cm costs as
much as a 20 cm move, a bump of 4 cm on rough ground a 4 cm one), at the height of the
highest cell under the foot sphere there (where the sphere first touches) plus the foot
radius; with no candidate the Raibert point stays, at the map height there.

**Swing apex.** The swing of :mod:`controllers.swing` (apex :math:`h` above the lift-off
point, lift fraction :math:`\\lambda`) must pass every obstacle on its path: with the
path sampled at fractions :math:`d_k` of its length (map height :math:`H_k`, the highest
cell whose centre lies within the foot radius of the sample) and :math:`\\phi_k` the
phase at which the swing's x, y progress :math:`s(u)` reaches :math:`d_k`, the smallest
apex height that keeps the foot :math:`c_k` above :math:`H_k + \\rho` is, per sample (``clearance``
:math:`c`, tapered within ``taper`` of the lift-off and touchdown points, where the
foot rests on the ground it leaves or reaches, to the end point's offset
:math:`o_0, o_f \\le 0` from resting on the map there (the touchdown target lies
``touchdown_depth`` below the surface, a stance foot is pressed in a few mm):
:math:`c_k = \\min(w_0 c + (1 - w_0) o_0,\\ w_f c + (1 - w_f) o_f)`,
:math:`w = \\min(1, \\ell / \\tau)` with :math:`\\ell_0, \\ell_f` the distances along the path;
a clearance tapered to 0 instead made every flat swing's apex the cap, as the trajectory
must end below the surface),

.. math::

    h_k = \\frac{H_k + \\rho + c_k - z_0}{s(2\\phi_k)}\\ (\\phi_k < \\tfrac12) ,\\qquad
    h_k = \\frac{H_k + \\rho + c_k - z_0 - s(2\\phi_k - 1)(z_f - z_0)}{1 - s(2\\phi_k - 1)}
    \\ (\\phi_k \\ge \\tfrac12) ,

and the apex is :math:`\\max(h_{nom}, \\max_k h_k)`, capped at ``max_apex``.

**Ground plane.** The least-squares plane :math:`z = a + b x + c y` of the known cells
within a rectangle around the base (heading frame), which replaces the feet's plane of
:mod:`controllers.ground` as the target of its filter: body height and pitch follow the
terrain under and ahead of the robot, not only where its feet have been.
"""

from __future__ import annotations

import math

import numpy as np

from invopt.jit import compiled

__all__ = ["SpreadCache", "apex_heights", "ground_plane", "select_foothold",
           "select_foothold_cached"]


@compiled
def _cell(h, ki, kj, i, j):
    """Height of world cell (i, j), NaN when unknown."""
    N = h.shape[0]
    a, b = i % N, j % N
    if ki[a, b] == i and kj[a, b] == j:
        return h[a, b]
    return np.nan


@compiled
def _patch(h, ki, kj, i, j, m, buf):
    """Heights of the cells within ``m`` cells of (i, j) into ``buf``; the count, or -1 when
    one is unknown."""
    n = 0
    for di in range(-m, m + 1):
        for dj in range(-m, m + 1):
            if di * di + dj * dj > m * m:
                continue
            z = _cell(h, ki, kj, i + di, j + dj)
            if z != z:
                return -1
            buf[n] = z
            n += 1
    return n


@compiled
def _spread(h, ki, kj, i, j, m, buf):
    """Spread of the patch heights of world cell (i, j), NaN when one is unknown."""
    n = _patch(h, ki, kj, i, j, m, buf)
    if n <= 0:
        return np.nan
    return buf[:n].max() - buf[:n].min()


@compiled
def _choose(h, ki, kj, res, x, y, px, py, radius, margin, roughness, w_prev, w_spread, foot,
            cache, ci, cj, cv, version):
    """:func:`select_foothold`, the patch spreads read from (and written to) the cache
    ``cache`` (the spread of world cell ``(ci, cj)`` at map version ``cv``, per slot of the
    map) when ``version >= 0``."""
    r, m = math.ceil(radius / res), max(math.ceil(margin / res), 1)
    buf = np.empty((2 * m + 1) * (2 * m + 1))
    i0, j0 = math.floor(x / res), math.floor(y / res)
    N = cache.shape[0]
    best, bx, by, bs = np.inf, x, y, np.inf
    for di in range(-r, r + 1):
        for dj in range(-r, r + 1):
            cx, cy = (i0 + di + 0.5) * res, (j0 + dj + 0.5) * res
            d2 = (cx - x) ** 2 + (cy - y) ** 2
            if d2 > radius * radius:
                continue
            i, j = i0 + di, j0 + dj
            if version < 0:
                spread = _spread(h, ki, kj, i, j, m, buf)
            else:
                a, b = i % N, j % N
                if cv[a, b] == version and ci[a, b] == i and cj[a, b] == j:
                    spread = cache[a, b]
                else:
                    spread = _spread(h, ki, kj, i, j, m, buf)
                    cache[a, b], ci[a, b], cj[a, b], cv[a, b] = spread, i, j, version
            if spread != spread:
                continue
            cost = d2 + w_spread * max(spread - roughness, 0.0) ** 2
            if px == px:
                cost += w_prev * ((cx - px) ** 2 + (cy - py) ** 2)
            if cost < best:
                best, bx, by, bs = cost, cx, cy, spread
    if best < np.inf:
        return bx, by, _top(h, ki, kj, res, bx, by, foot), bs <= roughness
    return x, y, _cell(h, ki, kj, i0, j0), False


@compiled
def select_foothold(h, ki, kj, res, x, y, px, py, radius, margin, roughness, w_prev,
                    w_spread, foot):
    """The foothold near the Raibert point ``(x, y)`` (module docstring): ``(x, y, z,
    safe)``; ``(px, py)`` the previous foothold (NaN: none). ``z`` is the highest cell under
    the foot sphere (radius ``foot``) there (NaN when no cell near the Raibert point is
    known)."""
    none = np.zeros((1, 1), np.int64)
    return _choose(h, ki, kj, res, x, y, px, py, radius, margin, roughness, w_prev,
                   w_spread, foot, np.zeros((1, 1)), none, none, none, -1)


@compiled
def select_foothold_cached(h, ki, kj, res, x, y, px, py, radius, margin, roughness, w_prev,
                           w_spread, foot, cache, ci, cj, cv, version):
    """:func:`select_foothold` with the patch spreads cached per map ``version`` (the
    arrays of :class:`SpreadCache`): a spread depends only on the map and the margin, so
    between two scans each candidate cell's patch is read once, not on every tick."""
    return _choose(h, ki, kj, res, x, y, px, py, radius, margin, roughness, w_prev,
                   w_spread, foot, cache, ci, cj, cv, version)


class SpreadCache:
    """The patch spreads of :func:`select_foothold_cached` for one map (shape ``(N, N)``)
    and one margin: per map slot, the spread, the world cell it belongs to and the map
    version it was read at."""

    def __init__(self, N: int) -> None:
        self.spread = np.full((N, N), np.nan)
        self.i = np.zeros((N, N), np.int64)
        self.j = np.zeros((N, N), np.int64)
        self.version = np.full((N, N), -1, np.int64)


@compiled
def _top(h, ki, kj, res, x, y, radius):
    """Highest known cell whose centre lies within ``radius`` of ``(x, y)`` (where a sphere
    of that radius resting there touches)."""
    m = math.ceil(radius / res)
    i0, j0 = math.floor(x / res), math.floor(y / res)
    N = h.shape[0]
    top = -np.inf
    for di in range(-m, m + 1):
        i = i0 + di
        a = i % N  # _cell inline, its modulo once per row
        cx = (i + 0.5) * res - x
        for dj in range(-m, m + 1):
            j = j0 + dj
            cy = (j + 0.5) * res - y
            if cx * cx + cy * cy <= radius * radius:
                b = j % N
                if ki[a, b] != i or kj[a, b] != j:
                    continue
                z = h[a, b]
                if z == z and z > top:
                    top = z
    return top if top > -np.inf else _cell(h, ki, kj, i0, j0)


@compiled
def _smoothstep(x):
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


@compiled
def _inverse_smoothstep(d):
    """u in [0, 1] with s(u) = d: :math:`u = 1/2 - \\sin(\\arcsin(1 - 2d)/3)`, the root in
    [0, 1] of the cubic :math:`3u^2 - 2u^3 = d` (trigonometric form)."""
    d = min(max(d, 0.0), 1.0)
    return 0.5 - math.sin(math.asin(1.0 - 2.0 * d) / 3.0)


@compiled
def _offset(h, ki, kj, res, x, y, z, radius):
    """How far a foot sphere centred at ``(x, y, z)`` is below resting on the map there
    (:func:`_top` plus ``radius``), m: 0 or less (0 also when nothing is known there)."""
    top = _top(h, ki, kj, res, x, y, radius)
    if top != top:
        return 0.0
    return min(z - top - radius, 0.0)


@compiled
def apex_heights(h, ki, kj, res, p0, pf, swing, h_nom, lift, foot_radius, clearance, taper,
                 max_apex, samples, out):
    """Apex heights (4,) of the swing legs into ``out`` (module docstring); stance legs and
    legs with no known cell on their path keep ``h_nom``. The path is sampled at least
    ``samples`` times and every half cell."""
    m = math.ceil(foot_radius / res + 0.5)
    N = h.shape[0]
    for leg in range(4):
        out[leg] = h_nom
        if not swing[leg]:
            continue
        z0, zf = p0[leg, 2], pf[leg, 2]
        off0 = _offset(h, ki, kj, res, p0[leg, 0], p0[leg, 1], z0, foot_radius)
        off_f = _offset(h, ki, kj, res, pf[leg, 0], pf[leg, 1], zf, foot_radius)
        best = h_nom
        n = max(samples, math.ceil(math.hypot(pf[leg, 0] - p0[leg, 0],
                                              pf[leg, 1] - p0[leg, 1]) / (0.5 * res)))
        for k in range(1, n):
            d = k / n
            x = p0[leg, 0] + d * (pf[leg, 0] - p0[leg, 0])
            y = p0[leg, 1] + d * (pf[leg, 1] - p0[leg, 1])
            i0, j0 = math.floor(x / res), math.floor(y / res)
            top = -np.inf
            for di in range(-m, m + 1):  # the cells under the foot sphere's footprint
                i = i0 + di
                a = i % N  # _cell inline, its modulo once per row (a call per cell: ~1.7x)
                cx = (i + 0.5) * res - x
                for dj in range(-m, m + 1):
                    # the cells whose centres lie under the sphere's footprint (a cell
                    # straddling its rim may be missed: up to half a cell, which the
                    # clearance covers; counting every cell touched was measured worse:
                    # stairs12 12 of 20 seeds instead of 17, the higher swings land late)
                    j = j0 + dj
                    cy = (j + 0.5) * res - y
                    if cx * cx + cy * cy > foot_radius * foot_radius:
                        continue
                    b = j % N
                    if ki[a, b] != i or kj[a, b] != j:
                        continue
                    z = h[a, b]
                    if z == z and z > top:
                        top = z
            if top == -np.inf:
                continue
            # the clearance tapers within `taper` of the lift-off and touchdown points to
            # where the foot is there relative to the ground it leaves or reaches (below
            # it: a touchdown target `touchdown_depth` deep, a stance foot pressed in)
            length = d * math.hypot(pf[leg, 0] - p0[leg, 0], pf[leg, 1] - p0[leg, 1])
            rest = (1.0 - d) / d * length if d > 0 else 0.0
            w0, wf = min(1.0, length / taper), min(1.0, rest / taper)
            margin = min(w0 * clearance + (1.0 - w0) * off0,
                         wf * clearance + (1.0 - wf) * off_f)
            need = top + foot_radius + margin - z0
            phi = lift + _inverse_smoothstep(d) * (1.0 - lift)
            if phi < 0.5:
                sz = _smoothstep(2.0 * phi)
                hk = need / sz if sz > 1e-6 else max_apex
            else:
                sz = _smoothstep(2.0 * phi - 1.0)
                hk = (need - sz * (zf - z0)) / (1.0 - sz) if sz < 1.0 - 1e-6 else h_nom
            if hk > best:
                best = hk
        out[leg] = min(best, max_apex)
    return out


@compiled
def ground_plane(h, ki, kj, res, bx, by, yaw, x_lo, x_hi, y_lo, y_hi):
    """Least-squares plane ``(a, b, c, n)`` of the known cells in the heading-frame
    rectangle ``[x_lo, x_hi] x [y_lo, y_hi]`` around ``(bx, by)``; ``n`` cells (the plane
    is NaN below 10)."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    # the world cells of the rectangle's bounding box (a cell beyond it fails the test
    # below): its corners rotated into the world frame, one cell of margin
    ex = max(abs(cy * x_lo), abs(cy * x_hi)) + max(abs(sy * y_lo), abs(sy * y_hi))
    ey = max(abs(sy * x_lo), abs(sy * x_hi)) + max(abs(cy * y_lo), abs(cy * y_hi))
    ri, rj = math.ceil(ex / res) + 1, math.ceil(ey / res) + 1
    i0, j0 = math.floor(bx / res), math.floor(by / res)
    n = 0
    sx = sy_ = sz = sxx = sxy = syy = sxz = syz = 0.0
    N = h.shape[0]
    for di in range(-ri, ri + 1):
        i = i0 + di
        a = i % N  # _cell's slot, by rows
        x = (i + 0.5) * res
        for dj in range(-rj, rj + 1):
            j = j0 + dj
            y = (j + 0.5) * res
            u = cy * (x - bx) + sy * (y - by)
            v = -sy * (x - bx) + cy * (y - by)
            if u < x_lo or u > x_hi or v < y_lo or v > y_hi:
                continue
            b = j % N
            if ki[a, b] != i or kj[a, b] != j:
                continue  # unknown
            z = h[a, b]
            if z != z:
                continue
            n += 1
            sx += x
            sy_ += y
            sz += z
            sxx += x * x
            sxy += x * y
            syy += y * y
            sxz += x * z
            syz += y * z
    if n < 10:
        return np.nan, np.nan, np.nan, n
    mx, my, mz = sx / n, sy_ / n, sz / n
    vxx, vxy, vyy = sxx - n * mx * mx, sxy - n * mx * my, syy - n * my * my
    vxz, vyz = sxz - n * mx * mz, syz - n * my * mz
    det = vxx * vyy - vxy * vxy
    if not det > 1e-12 * max(vxx * vyy, 1e-300):
        return np.nan, np.nan, np.nan, n
    b = (vyy * vxz - vxy * vyz) / det
    c = (vxx * vyz - vxy * vxz) / det
    return mz - b * mx - c * my, b, c, n
