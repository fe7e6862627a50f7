"""The common-time cubic brake a :class:`planner.Tracker` keeps in reserve: linear in the state it starts from.

From velocity ``v0`` and acceleration ``a0`` (one entry per coordinate) every coordinate comes to rest at the
same time T along the cubic Hermite velocity ``v(s) = v0 (1 - s)^2 (1 + 2 s) + a0 T s (1 - s)^2`` at
``s = t / T``. Its displacement is ``T [v0 H00(s) + a0 T H10(s)]`` (H the integrals of the Hermite basis):
linear in (v0, a0), so a linear function of the coordinates moves along it by the same combination of its
rates, and a trunk that slides along a boundary brakes along it.
"""

from __future__ import annotations

import numpy as np

#: The brake durations tried: a 5 % grid up from a lower bound no brake can beat, 24 at a time, the shortest that
#: keeps every limit taken (none up to :data:`LONGEST_BRAKE` s: no brake).
GRID = 1.05 ** np.arange(24)[:, None]
LONGEST_BRAKE = 60.0


def int_h00(s):
    """The integral of the Hermite basis h00 from 0 to s."""
    return s - s**3 + 0.5 * s**4


def int_h10(s):
    """The integral of the Hermite basis h10 from 0 to s."""
    return 0.5 * s**2 - (2.0 / 3.0) * s**3 + 0.25 * s**4


def brake_duration(velocity, acceleration, vmax, amax, jmax) -> float:
    """The shortest duration (s, to 5 %) of a common-time cubic brake from ``velocity`` and ``acceleration``
    (each (Q,)) that keeps every ``|v| <= vmax``, ``|a| <= amax``, ``|j| <= jmax`` (each (Q,)); inf when none
    does (within :data:`LONGEST_BRAKE`).

    The brake: ``v(s) = v0 (1 - s)^2 (1 + 2 s) + a0 T s (1 - s)^2`` at ``s = t / T``, so that
    ``a(s) = (1 - s)(a0 T (1 - 3 s) - 6 v0 s) / T`` and ``j(s) = (v0 (12 s - 6) + a0 T (6 s - 4)) / T^2``
    (linear: extreme at the ends). The extremes of v are at the ends and where a = 0, those of a at the ends
    and where j = 0: all in closed form. The search starts at a bound no brake can beat: ``6 v0 / T^2`` is
    ``2 j(1) + j(0)``, ``2 a0 / T`` is ``-(j(1) + j(0))`` and ``a(1/2) = -1.5 v0 / T - a0 / 4``.
    """
    v0, a0 = np.abs(np.asarray(velocity, dtype=float)), np.abs(np.asarray(acceleration, dtype=float))
    vmax, amax, jmax = (np.asarray(x, dtype=float) for x in (vmax, amax, jmax))
    low = float(max(np.sqrt(2.0 * v0 / jmax).max(), (a0 / jmax).max(), (1.5 * v0 / (amax + 0.25 * a0)).max(), 1e-6))
    while low <= LONGEST_BRAKE:
        durations = low * GRID
        ok = _brake_keeps_limits(durations, velocity, acceleration, vmax, amax, jmax).all(axis=1)
        if ok.any():
            return float(durations[ok.argmax(), 0])
        low = float(durations[-1, 0]) * GRID[1, 0]
    return float("inf")


def _brake_keeps_limits(T, velocity, acceleration, vmax, amax, jmax) -> np.ndarray:
    """Whether the cubic brake of each duration ``T`` (K, 1) keeps each coordinate's limits: (K, Q) booleans."""
    v0, a0 = np.asarray(velocity, dtype=float)[None, :], np.asarray(acceleration, dtype=float)[None, :]
    aT = a0 * T
    six_v = 6.0 * v0
    top = T * T * jmax * (1.0 + 1e-9)
    ok = (np.abs(six_v + 4.0 * aT) <= top) & (np.abs(six_v + 2.0 * aT) <= top)
    # (fmax/fmin take 0 for the nan of 0 / 0: an end, whose values are checked anyway)
    with np.errstate(divide="ignore", invalid="ignore"):
        s_a = np.fmin(np.fmax((six_v + 4.0 * aT) / (2.0 * six_v + 6.0 * aT), 0.0), 1.0)  # j = 0
        s_v = np.fmin(np.fmax(aT / (six_v + 3.0 * aT), 0.0), 1.0)  # a = 0
    acc = np.abs((1.0 - s_a) * (aT * (1.0 - 3.0 * s_a) - six_v * s_a)) <= T * amax * (1.0 + 1e-9)
    vel = np.abs((1.0 - s_v) ** 2 * (v0 * (1.0 + 2.0 * s_v) + aT * s_v)) <= vmax * (1.0 + 1e-9)
    ends = (np.abs(a0) <= amax * (1.0 + 1e-9)) & (np.abs(v0) <= vmax * (1.0 + 1e-9))
    return ok & acc & vel & ends


def brakeable_share(vmax: float, amax: float, jmax: float) -> float:
    """The largest share (0.5-1, to 0.01) of ``vmax`` within which every state of a jerk-limited motion can be
    braked by the cubic brake inside (vmax, amax, jmax): checked over the states of greatest speed for their
    acceleration (``|v| + a^2 / 2 j`` at the share), accelerating and decelerating."""
    a0 = np.linspace(0.0, amax, 41)

    def brakeable(share: float) -> bool:
        top = share * vmax
        v0 = top - a0 * a0 / (2.0 * jmax)
        keep = v0 >= 0.0
        v = np.concatenate([v0[keep], v0[keep], [top]])
        a = np.concatenate([a0[keep], -a0[keep], [0.0]])
        durations = np.geomspace(1e-5, LONGEST_BRAKE, 400)[:, None]
        return bool(np.all(np.any(_brake_keeps_limits(durations, v, a, vmax, amax, jmax), axis=0)))

    low, high = 0.5, 1.0
    if brakeable(high):
        return high
    while high - low > 0.01:
        mid = 0.5 * (low + high)
        low, high = (mid, high) if brakeable(mid) else (low, mid)
    return low


def brake_state(velocity, acceleration, duration: float, time: float):
    """The cubic brake of :func:`brake_duration` at ``time`` (s) into it: (displacement, velocity, acceleration),
    each (Q,) (at rest at its end and after)."""
    v0, a0 = np.asarray(velocity, dtype=float), np.asarray(acceleration, dtype=float)
    if duration <= 0.0 or time >= duration:
        s, T = 1.0, max(duration, 0.0)
    else:
        s, T = time / duration, duration
    p = T * (v0 * int_h00(s) + a0 * T * int_h10(s))
    if s >= 1.0:
        return p, np.zeros_like(v0), np.zeros_like(a0)
    v = (1.0 - s) ** 2 * (v0 * (1.0 + 2.0 * s) + a0 * T * s)
    a = (1.0 - s) * (a0 * T * (1.0 - 3.0 * s) - 6.0 * v0 * s) / T
    return p, v, a


def brake_excess(rows: np.ndarray, p, v, a, duration: float) -> np.ndarray:
    """The largest value of each ``rows @ q`` along the cubic brake from (p, v, a) of ``duration`` (s), (R,).

    Along the brake ``g = r . q`` is ``r . p + T [(r . v) H00(s) + (r . a) T H10(s)]``, whose derivative
    ``T (1 - s)^2 [(r . v)(1 + 2 s) + (r . a) T s]`` vanishes at most once inside: the largest value is at
    s = 0, s = 1 or there, exactly.
    """
    base = rows @ p
    if duration <= 0.0:
        return base
    alpha, beta = rows @ v, rows @ a
    bt = beta * duration
    end = duration * (alpha / 2.0 + bt / 12.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        turn = -alpha / (2.0 * alpha + bt)
    turn = np.where(np.isfinite(turn) & (turn > 0.0) & (turn < 1.0), turn, 0.0)
    inner = duration * (alpha * int_h00(turn) + bt * int_h10(turn))
    return base + np.maximum(np.maximum(end, inner), 0.0)
