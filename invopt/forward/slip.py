"""Value iteration on the apex return map of a planar spring-loaded inverted pendulum (SLIP).

A point mass :math:`m` on a massless leg of rest length :math:`l_0` and stiffness
:math:`k` runs under gravity :math:`g`. Flight is ballistic; at the apex the leg is
placed at the touchdown angle :math:`\\alpha` from the vertical (foot ahead of the
body), and touchdown happens when the foot reaches the ground, at body height
:math:`l_0 \\cos\\alpha`. In stance (foot at the origin, body at :math:`(x, y)`,
:math:`r = \\sqrt{x^2 + y^2}`)

.. math::

    m \\ddot x = k (l_0 - r) \\frac{x}{r} , \\qquad
    m \\ddot y = k (l_0 - r) \\frac{y}{r} - m g ,

integrated by :func:`scipy.integrate.solve_ivp` until lift-off (:math:`r = l_0`
again). The next apex is the top of the following flight. The model is
conservative, so the apex energy :math:`E = m g y + \\tfrac12 m v_x^2` is constant
and, **at a fixed energy, the apex speed follows from the apex height**,
:math:`v_x = \\sqrt{2 (E/m - g y)}`: the return map is one-dimensional, height to
height. A step *falls* when the foot cannot be placed (apex below
:math:`l_0 \\cos\\alpha`), the body touches the ground, the body stops and falls
backward (:math:`v_x` reaches 0 in stance), there is no lift-off within
``t_max``, or the leg lifts off moving downward (no flight phase).

Value iteration over a grid of apex heights :math:`y_i` and touchdown angles
:math:`\\alpha_a` minimises the discounted cost

.. math::

    V(y_i) = \\min_a \\left[ c(y_i, \\alpha_a) + \\gamma \\sum_j P_a(i, j) V(y_j) \\right] ,
    \\qquad c = (y'_{ia} - y_{\\mathrm{target}})^2 \\text{ or } c_{\\mathrm{fall}} ,

with :math:`P_a` the linear interpolation of the next height :math:`y'_{ia}`
between its two grid neighbours (clipped to the grid ends); a fall is terminal
(no further cost).

Default parameters: the human running model of Geyer, Seyfarth & Blickhan,
*Compliant leg behaviour explains basic dynamics of walking and running*,
Proc. R. Soc. B 273 (2006), also Seyfarth et al., J. Biomech. 35 (2002):
:math:`m = 80` kg, :math:`l_0 = 1` m, :math:`k = 20` kN/m, angle of attack
:math:`\\alpha_0 \\approx 68^\\circ` from the horizontal, i.e. about :math:`22^\\circ`
from the vertical in the convention used here.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from invopt.errors import ConfigError, InfeasibleFitError

__all__ = ["ApexStep", "SLIPParams", "apex_map", "apex_map_batch", "fixed_point_angle"]


@dataclasses.dataclass(frozen=True)
class SLIPParams:
    """Physical constants (SI units) and integration tolerances of the SLIP runner.

    Defaults: human running, Geyer-Seyfarth-Blickhan 2006 (see the module docstring).
    """

    m: float = 80.0  # kg
    l0: float = 1.0  # m, leg rest length
    k: float = 20_000.0  # N/m, leg stiffness
    g: float = 9.81  # m/s^2
    rtol: float = 1e-10
    atol: float = 1e-12
    t_max: float = 2.0  # s, longest stance before "no lift-off"

    def __post_init__(self) -> None:
        for name in ("m", "l0", "k", "g", "rtol", "atol", "t_max"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"expected a positive finite {name}, found {value!r}; "
                                  "give SI units (kg, m, N/m, m/s^2, s)", key=name)

    def energy(self, height: float, speed: float) -> float:
        """Apex energy :math:`m g y + \\tfrac12 m v_x^2`, J."""
        return self.m * (self.g * height + 0.5 * speed**2)

    def apex_speed(self, height: float | np.ndarray, energy: float) -> np.ndarray:
        """Forward apex speed at ``height`` for the apex ``energy``.

        Raises
        ------
        ConfigError
            If the energy is below :math:`m g y` at some height.
        """
        height = np.asarray(height, dtype=float)
        kinetic = energy / self.m - self.g * height
        if np.any(kinetic <= 0):
            raise ConfigError(
                f"energy {energy:.6g} J is too low for apex height {height.max():.4g} m (needs "
                f"more than m g y = {self.m * self.g * height.max():.6g} J); raise the energy or "
                "lower the largest height", key="energy")
        return np.sqrt(2.0 * kinetic)


@dataclasses.dataclass(frozen=True)
class ApexStep:
    """One apex-to-apex step: the next apex, or why the runner fell."""

    height: float  # m, next apex height (nan if fell)
    speed: float  # m/s, next apex forward speed (nan if fell)
    fell: bool
    reason: str  # "" or the cause of the fall
    liftoff_angle: float = np.nan  # rad from the vertical (negative: foot behind the body)
    stance_time: float = np.nan  # s


def _fall(reason: str) -> ApexStep:
    return ApexStep(np.nan, np.nan, True, reason)


def _stance_rhs(p: SLIPParams):
    w2 = p.k / p.m

    def rhs(t, s):
        x, y, vx, vy = s
        r = np.hypot(x, y)
        a = w2 * (p.l0 / r - 1.0)
        return [vx, vy, a * x, a * y - p.g]

    return rhs


def apex_map(state: tuple[float, float], alpha: float, params: SLIPParams | None = None
             ) -> ApexStep:
    """Map an apex ``state = (height, forward speed)`` and touchdown angle to the next apex.

    Parameters
    ----------
    state : (float, float)
        Apex height above the ground, m, and forward speed, m/s (> 0).
    alpha : float
        Touchdown angle of the leg from the vertical, rad, in (0, pi/2).
    params : SLIPParams, optional

    Returns
    -------
    ApexStep
        The next apex, or ``fell=True`` with the reason.

    Raises
    ------
    ConfigError
        On a non-positive height or speed or an angle outside (0, pi/2).
    """
    from scipy.integrate import solve_ivp

    p = params if params is not None else SLIPParams()
    y0, vx0 = (float(v) for v in state)
    if not (y0 > 0 and vx0 > 0):
        raise ConfigError(f"expected a positive apex height and forward speed, found "
                          f"({y0}, {vx0}); the runner moves in +x", key="state")
    if not 0 < alpha < np.pi / 2:
        raise ConfigError(f"expected a touchdown angle in (0, pi/2) rad from the vertical, "
                          f"found {alpha}; convert degrees with np.radians", key="alpha")
    y_td = p.l0 * np.cos(alpha)
    if y0 <= y_td:
        return _fall(f"apex {y0:.4g} m is below the touchdown height l0 cos(alpha) = "
                     f"{y_td:.4g} m: the foot cannot be placed")
    s0 = [-p.l0 * np.sin(alpha), y_td, vx0, -np.sqrt(2.0 * p.g * (y0 - y_td))]

    def liftoff(t, s):
        return np.hypot(s[0], s[1]) - p.l0

    def ground(t, s):
        return s[1]

    def backward(t, s):
        return s[2]

    for ev, direction in ((liftoff, 1.0), (ground, -1.0), (backward, -1.0)):
        ev.terminal, ev.direction = True, direction
    sol = solve_ivp(_stance_rhs(p), (0.0, p.t_max), s0, method="DOP853", rtol=p.rtol,
                    atol=p.atol, events=(liftoff, ground, backward))
    if sol.t_events[1].size:
        return _fall("the body touched the ground in stance")
    if sol.t_events[2].size:
        return _fall("the body stopped in stance and falls backward")
    if not sol.t_events[0].size:
        return _fall(f"no lift-off within t_max = {p.t_max} s")
    x, y, vx, vy = sol.y_events[0][0]
    if vy <= 0:
        return _fall("the leg lifts off moving downward: no flight phase")
    return ApexStep(y + vy**2 / (2.0 * p.g), vx, False, "", float(np.arctan2(-x, y)),
                    float(sol.t_events[0][0]))


def _rk4(S: np.ndarray, h, p: SLIPParams) -> np.ndarray:
    """One classical Runge-Kutta step of the stance dynamics for states S (4, N)."""
    w2 = p.k / p.m

    def f(s):
        a = w2 * (p.l0 / np.sqrt(s[0] ** 2 + s[1] ** 2) - 1.0)
        return np.stack([s[2], s[3], a * s[0], a * s[1] - p.g])

    k1 = f(S)
    k2 = f(S + 0.5 * h * k1)
    k3 = f(S + 0.5 * h * k2)
    return S + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + f(S + h * k3))


def apex_map_batch(heights: np.ndarray, speeds: np.ndarray, alphas: np.ndarray,
                   params: SLIPParams | None = None, dt: float = 1e-4) -> np.ndarray:
    """Next apex heights of many steps at once (nan for a fall); same map as :func:`apex_map`.

    An independent integrator: fixed-step RK4 on all stances together, the lift-off
    located by Newton iterations on the length of a partial step. Inputs broadcast
    to one shape; the result has that shape. With ``dt = 1e-4`` s it agrees with
    :func:`apex_map` to about 1e-9 m for the default parameters.
    """
    p = params if params is not None else SLIPParams()
    y0, v0, al = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in
                                       (heights, speeds, alphas)))
    shape, y0, v0, al = y0.shape, y0.ravel(), v0.ravel(), al.ravel()
    out = np.full(y0.size, np.nan)
    y_td = p.l0 * np.cos(al)
    live = np.flatnonzero((y0 > y_td) & (al > 0) & (al < np.pi / 2) & (v0 > 0))
    S = np.stack([-p.l0 * np.sin(al[live]), y_td[live], v0[live],
                  -np.sqrt(2.0 * p.g * (y0[live] - y_td[live]))])
    t = 0.0
    while live.size and t < p.t_max:
        S_new = _rk4(S, dt, p)
        r_old, r_new = np.hypot(S[0], S[1]), np.hypot(S_new[0], S_new[1])
        fell = (S_new[1] <= 0) | (S_new[2] <= 0)
        up = (r_new >= p.l0) & ~fell
        if up.any():  # Newton on the partial step h: r(h) = l0
            So = S[:, up]
            h = dt * (p.l0 - r_old[up]) / (r_new[up] - r_old[up])
            for _ in range(4):
                Sh = _rk4(So, h, p)
                r = np.hypot(Sh[0], Sh[1])
                h = h - (r - p.l0) * r / (Sh[0] * Sh[2] + Sh[1] * Sh[3])
            Sh = _rk4(So, h, p)
            out[live[up]] = np.where(Sh[3] > 0, Sh[1] + Sh[3] ** 2 / (2.0 * p.g), np.nan)
        keep = ~(fell | up)
        live, S, t = live[keep], S_new[:, keep], t + dt
    return out.reshape(shape)


def fixed_point_angle(height: float, energy: float, bracket: tuple[float, float],
                      params: SLIPParams | None = None) -> float:
    """Touchdown angle (rad from the vertical) whose next apex height equals ``height``.

    Raises
    ------
    InfeasibleFitError
        If the height error does not change sign over ``bracket`` (or a step falls there).
    """
    from scipy.optimize import brentq

    p = params if params is not None else SLIPParams()
    v = float(p.apex_speed(height, energy))

    def err(alpha):
        step = apex_map((height, v), alpha, p)
        return np.nan if step.fell else step.height - height

    lo, hi = err(bracket[0]), err(bracket[1])
    if not (np.isfinite(lo) and np.isfinite(hi) and lo * hi < 0):
        raise InfeasibleFitError(
            f"no fixed point bracketed: height error {lo:.3g} m at {bracket[0]:.4g} rad and "
            f"{hi:.3g} m at {bracket[1]:.4g} rad (nan: a fall); widen or move the bracket")
    return float(brentq(err, *bracket, xtol=1e-14, rtol=1e-14))
