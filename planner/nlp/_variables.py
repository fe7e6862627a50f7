"""Decision variables of a shape NLP: (s, kx, ky) per section, scaled to O(1)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from planner.formulas import CA, cable_factor_expr, polygon_length_expr
from planner.nlp._model import ModelParameters, model_parameters, trunk_bounds
from planner.robot import Robot


@dataclass(frozen=True, eq=False)
class ShapeVariables:
    """The symbolic robot: scaled decision variables and the expressions every NLP term shares.

    Per section j the variables are ``z[3j:3j+3] = ((s - s_low) / s_range, kx / k_scale, ky / k_scale)``
    with ``(kx, ky) = kappa (cos phi, sin phi)``: the Cartesian form of ``(s, kappa, phi)``,
    analytic at kappa = 0 (the polar form has a vanishing gradient in phi there, so a solve that
    starts straight cannot choose a bending direction). IPOPT sees O(1) variables.

    Every expression reads the robot's numbers from ``model.symbols`` (the scaling included), never from
    constants: the NLPs of robots with the same layout are the same code (see :mod:`planner.nlp._model`).

    Attributes
    ----------
    robot : Robot
    model : ModelParameters
        The symbols of the model's numbers.
    model_values : ndarray, shape (model.count,)
        This robot's values of them (the solvers append them to every parameter vector).
    z : casadi.SX, shape (3 n,)
        The decision variables.
    s, kx, ky : tuple of casadi.SX
        Per section: trunk length (m) and Cartesian curvature (1/m) as expressions of ``z`` and the model.
    polygons : tuple of casadi.SX
        Per section: ``s sinc(kappa s / 2n)``, the cable-independent factor of every length.
    lengths : tuple of tuple of casadi.SX
        Per section and cable: the cable's length through its own section (m), built once and
        shared by every term that needs it.
    s_low, s_range, k_scale : ndarray, shape (n,)
        The scaling, this robot's values: ``s = s_low + s_range z_s``, ``kx = k_scale z_kx``.
    lbx, ubx : ndarray, shape (3 n,)
        Variable bounds: ``kappa <= k_scale`` is implied by the length box (the shortest cable is at
        most ``l_mean (1 - kappa d cos(pi / N))``), ``s`` by the longest cable (see
        :func:`planner.nlp._model.trunk_bounds`). Numbers given to the solvers at solve time.
    bend_limited : tuple of bool
        Sections whose 90-deg-per-guide bend limit is not implied by the bounds and needs a constraint
        (part of the layout).
    """

    robot: Robot
    model: ModelParameters
    model_values: np.ndarray
    z: ca.SX
    s: tuple
    kx: tuple
    ky: tuple
    polygons: tuple
    lengths: tuple
    s_low: np.ndarray
    s_range: np.ndarray
    k_scale: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    bend_limited: tuple

    def through(self, j: int, cos_psi, sin_psi):
        """Length (m) a cable at angle psi (cos, sin: casadi.SX or float) spends in section j and its connector
        (for the tangle)."""
        sec = self.model.sections[j]
        return (
            self.polygons[j] * cable_factor_expr(self.kx[j], self.ky[j], sec.radius, cos_psi, sin_psi) + sec.connector
        )

    def tangled(self, k: int) -> list:
        """Tangled lengths (m) of section k's cables: own length plus every proximal section's share."""
        sec = self.model.sections[k]
        out = []
        for i in range(len(sec.cos_psi)):
            total = self.lengths[k][i]
            for j in range(k):
                total = total + self.through(j, sec.cos_psi[i], sec.sin_psi[i])
            out.append(total)
        return out

    @property
    def parameters(self) -> ca.SX:
        """The model's parameter column, the tail of every NLP's parameters (see :meth:`with_model`)."""
        return self.model.symbols

    def with_model(self, params) -> np.ndarray:
        """A problem's parameter vector with this robot's model values appended: what the compiled code is
        called with. The one place that appends them (both solvers call it on every solve).

        Parameters
        ----------
        params : array_like, shape (m,)
            The problem's own parameters (goal, start, environment, ...).

        Returns
        -------
        ndarray, shape (m + model.count,)
        """
        return np.concatenate([np.asarray(params, dtype=float).ravel(), self.model_values])

    def to_z(self, config: np.ndarray) -> np.ndarray:
        """Solver coordinates (3 n,) of a configuration (n, 3); of a batch (M, n, 3), an array (M, 3 n)."""
        config = np.asarray(config, dtype=float)
        s, kappa, phi = config[..., 0], config[..., 1], config[..., 2]
        z = np.empty(config.shape)
        z[..., 0] = (s - self.s_low) / self.s_range
        z[..., 1] = kappa * np.cos(phi) / self.k_scale
        z[..., 2] = kappa * np.sin(phi) / self.k_scale
        return z.reshape(*config.shape[:-2], -1)

    def to_config(self, z: np.ndarray) -> np.ndarray:
        """Configuration (n, 3) of solver coordinates (3 n,), clipped into the variable box.

        kappa >= 0, phi in (-pi, pi], phi = 0 where kappa = 0; bends below 1e-12 rad are
        round-off of a straight section and reported straight.
        """
        values = np.asarray(z, dtype=float).reshape(self.lbx.shape).tolist()  # (plain math: a few sections)
        low, high = self.lbx.tolist(), self.ubx.tolist()
        rows = []
        for j, (s_low, s_range, k_scale) in enumerate(
            zip(self.s_low.tolist(), self.s_range.tolist(), self.k_scale.tolist())
        ):
            # clipped into the box (NaN stays NaN: max and min keep their first argument when it is NaN)
            u, x, y = (min(max(values[i], low[i]), high[i]) for i in range(3 * j, 3 * j + 3))
            s, kx, ky = s_low + s_range * u, k_scale * x, k_scale * y
            kappa = math.hypot(kx, ky)
            if kappa * s < 1e-12:
                kappa = 0.0
            phi = math.atan2(ky, kx) if kappa > 0 else 0.0
            phi = math.atan2(math.sin(phi), math.cos(phi))  # (as canonical_config)
            rows.append((s, kappa, math.pi if phi <= -math.pi else phi))
        return np.array(rows)


def shape_variables(robot: Robot, name: str = "z") -> ShapeVariables:
    """Build the scaled variables of ``robot`` (see :class:`ShapeVariables`)."""
    n = robot.n_sections
    model, values = model_parameters(robot)
    z = ca.SX.sym(name, 3 * n)
    s_low, s_range, k_scale = (
        np.array([model.field(values, j, name) for j in range(n)]) for name in ("length_min", "length_range", "k_scale")
    )
    s_high, bend_limited = trunk_bounds(robot)
    lbx = np.tile([0.0, -1.0, -1.0], n)
    ubx = np.tile([1.0, 1.0, 1.0], n)
    ubx[0::3] = (s_high - s_low) / s_range
    s, kx, ky, polygons, lengths = [], [], [], [], []
    for j, (sec, sym) in enumerate(zip(robot.sections, model.sections)):
        s.append(sym.length_min + sym.length_range * z[3 * j])
        kx.append(sym.k_scale * z[3 * j + 1])
        ky.append(sym.k_scale * z[3 * j + 2])
        guides = sym.guides if sec.is_tendon else None
        polygons.append(polygon_length_expr(CA, s[j], kx[j], ky[j], guides))
        lengths.append(
            tuple(
                polygons[j] * cable_factor_expr(kx[j], ky[j], sym.radius, c, si)
                for c, si in zip(sym.cos_psi, sym.sin_psi)
            )
        )
    for arr in (s_low, s_range, k_scale, lbx, ubx):
        arr.setflags(write=False)
    return ShapeVariables(
        robot,
        model,
        values,
        z,
        tuple(s),
        tuple(kx),
        tuple(ky),
        tuple(polygons),
        tuple(lengths),
        s_low,
        s_range,
        k_scale,
        lbx,
        ubx,
        tuple(bend_limited),
    )


def canonical_config(config: np.ndarray) -> np.ndarray:
    """Configurations (..., 3) with kappa >= 0, phi in (-pi, pi] and phi = 0 where kappa = 0."""
    config = np.array(config, dtype=float)
    phi = np.where(config[..., 1] > 0, config[..., 2], 0.0)
    phi = np.arctan2(np.sin(phi), np.cos(phi))
    config[..., 2] = np.where(phi <= -math.pi, math.pi, phi)
    return config
