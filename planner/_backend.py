"""Element-wise maths shared by the numpy and CasADi forms of every formula.

Each kinematic formula in :mod:`planner.kinematics` is written once against an
``ops`` object, so the numbers the planner publishes (numpy) and the constraints
IPOPT enforces (CasADi) come from the same expression. Both forms are finite and
smooth at zero curvature: the argument of every division is guarded, not only
the result (CasADi's ``if_else`` evaluates both branches).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

# Below this |x|, sinc-type functions use their Taylor series; the first omitted
# term is below 1e-21 there.
_SERIES_BELOW = 1e-3


class NumpyOps:
    """numpy implementation (vectorised over any shape)."""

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
        q = np.asarray(q, dtype=float)
        small = q < _SERIES_BELOW**2
        r = np.sqrt(np.where(small, 1.0, q))
        return np.where(small, 1.0 - q / 6.0 + q * q / 120.0, np.sin(r) / r)


class CasadiOps:
    """CasADi (SX/MX) implementation with guarded arguments."""

    sin = staticmethod(ca.sin)
    cos = staticmethod(ca.cos)
    sqrt = staticmethod(ca.sqrt)

    @staticmethod
    def sinc(x):
        """sin(x)/x, 1 at 0; the unused branch never sees x = 0."""
        small = x * x < _SERIES_BELOW**2
        xg = ca.if_else(small, 1.0, x)
        return ca.if_else(small, 1.0 - x * x / 6.0 + x**4 / 120.0, ca.sin(xg) / xg)

    @staticmethod
    def sinc_sqrt(q):
        """sin(sqrt(q))/sqrt(q) for q >= 0; sqrt never sees q = 0."""
        small = q < _SERIES_BELOW**2
        r = ca.sqrt(ca.if_else(small, 1.0, q))
        return ca.if_else(small, 1.0 - q / 6.0 + q * q / 120.0, ca.sin(r) / r)


NP = NumpyOps()
CA = CasadiOps()
