"""Every kinematic formula, written once over a numpy-or-CasADi namespace.

The numbers the planner publishes (numpy) and the constraints IPOPT enforces
(CasADi) come from the same expressions. They are written in Cartesian
curvature ``(kx, ky) = kappa (cos phi, sin phi)``, which is analytic everywhere
including kappa = 0, and the argument of every division is guarded, not only
the result (CasADi's ``if_else`` evaluates both branches).

``ops`` is :data:`NP` (numpy, vectorised over any shape) or :data:`CA`
(CasADi SX/MX).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

#: Below this |x|, sinc-type functions use their Taylor series; the first omitted
#: term is below 1e-21 there.
SERIES_BELOW = 1e-3


class NumpyOps:
    """numpy implementation (vectorised over any shape).

    ``sinc_sqrt`` evaluates each branch only where it is used, entry by entry
    the same values as selecting with ``np.where``.
    """

    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    sqrt = staticmethod(np.sqrt)

    @staticmethod
    def sinc(x):
        """sin(x)/x, 1 at 0."""
        return np.sinc(np.asarray(x) / np.pi)

    @staticmethod
    def sinc_sqrt(q):
        """sin(sqrt(q))/sqrt(q) for q >= 0, analytic at q = 0."""
        small = q < SERIES_BELOW**2
        if isinstance(small, np.ndarray):
            count, size = np.count_nonzero(small), small.size
        else:
            count, size = int(small), 1
        if count == 0:
            r = np.sqrt(q)
            return np.sin(r) / r
        if count == size:
            return 1.0 - q / 6.0 + q * q / 120.0
        guarded = np.array(q, dtype=float)
        guarded[small] = 1.0
        r = np.sqrt(guarded)
        out = np.sin(r) / r
        q = q[small]
        out[small] = 1.0 - q / 6.0 + q * q / 120.0
        return out


class CasadiOps:
    """CasADi (SX/MX) implementation with guarded arguments."""

    sin = staticmethod(ca.sin)
    cos = staticmethod(ca.cos)
    sqrt = staticmethod(ca.sqrt)

    @staticmethod
    def sinc(x):
        """sin(x)/x, 1 at 0; the unused branch never sees x = 0."""
        small = x * x < SERIES_BELOW**2
        xg = ca.if_else(small, 1.0, x)
        return ca.if_else(small, 1.0 - x * x / 6.0 + x**4 / 120.0, ca.sin(xg) / xg)

    @staticmethod
    def sinc_sqrt(q):
        """sin(sqrt(q))/sqrt(q) for q >= 0; sqrt never sees q = 0."""
        small = q < SERIES_BELOW**2
        r = ca.sqrt(ca.if_else(small, 1.0, q))
        return ca.if_else(small, 1.0 - q / 6.0 + q * q / 120.0, ca.sin(r) / r)


NP = NumpyOps()
CA = CasadiOps()


def guide_factor(ops, s, kappa_sq, guides):
    """Chord factor ``sinc(kappa s / (2 n))`` of a tendon section (1 for intrinsic).

    Parameters
    ----------
    ops : NumpyOps or CasadiOps
    s, kappa_sq : scalar or array
        Trunk length (m) and squared curvature (1/m^2).
    guides : int or None
        Number of cable guides n; ``None`` for an intrinsic section (n -> inf).
    """
    if guides is None:
        return 1.0
    return ops.sinc_sqrt(kappa_sq * s * s / (4.0 * guides * guides))


def polygon_length_expr(ops, s, kx, ky, guides):
    """``s sinc(kappa s / (2n))``: the length of every cable of the section when straight, and the
    cable-independent factor of :func:`cable_length_expr`."""
    return s * guide_factor(ops, s, kx * kx + ky * ky, guides)


def cable_factor_expr(kx, ky, radius, cos_psi, sin_psi):
    """``1 + d (kx cos psi + ky sin psi)``: the cable-dependent factor of :func:`cable_length_expr`."""
    return 1.0 + radius * (kx * cos_psi + ky * sin_psi)


def cable_length_expr(ops, s, kx, ky, radius, psi, guides):
    """Length of one cable at angle psi through one section (m).

    ``l = s sinc(kappa s / (2n)) (1 + d (kx cos psi + ky sin psi))``, which is
    ``s sinc(.) (1 + kappa d cos(psi - phi))``: eqs. (5) and (17) of the paper for
    the three-cable layout, and any equally spaced layout in general.
    """
    return polygon_length_expr(ops, s, kx, ky, guides) * cable_factor_expr(kx, ky, radius, np.cos(psi), np.sin(psi))


def arc_entries(ops, s, kx, ky):
    """Entries of one arc's homogeneous transform.

    Returns
    -------
    rot : list of 3 lists of 3
        Rotation ``Rz(phi) Ry(-kappa s) Rz(-phi)`` (Rodrigues form about
        ``omega = s (ky, -kx, 0)``).
    pos : list of 3
        Tip position of the arc, eq. (15), in sinc form.
    """
    wx = s * ky
    wy = -s * kx
    theta_sq = wx * wx + wy * wy
    a = ops.sinc_sqrt(theta_sq)  # sin(theta)/theta
    half = ops.sinc_sqrt(theta_sq / 4.0)
    b = 0.5 * half * half  # (1 - cos theta)/theta^2
    rot = [
        [1.0 - b * wy * wy, b * wx * wy, a * wy],
        [b * wx * wy, 1.0 - b * wx * wx, -a * wx],
        [-a * wy, a * wx, 1.0 - b * theta_sq],
    ]
    pos = [-s * s * kx * b, -s * s * ky * b, s * a]
    return rot, pos
