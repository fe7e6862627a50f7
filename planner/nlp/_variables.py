"""Decision variables of a shape NLP: (s, kx, ky) per section, scaled to O(1)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from planner.formulas import CA, cable_factor_expr, polygon_length_expr
from planner.robot import Robot


@dataclass(frozen=True, eq=False)
class ShapeVariables:
    """The symbolic robot: scaled decision variables and the expressions every NLP term shares.

    Per section j the variables are ``z[3j:3j+3] = ((s - s_low) / s_range, kx / k_scale, ky / k_scale)``
    with ``(kx, ky) = kappa (cos phi, sin phi)``: the Cartesian form of ``(s, kappa, phi)``,
    analytic at kappa = 0 (the polar form has a vanishing gradient in phi there, so a solve that
    starts straight cannot choose a bending direction). IPOPT sees O(1) variables.

    Attributes
    ----------
    robot : Robot
    z : casadi.SX, shape (3 n,)
        The decision variables.
    s, kx, ky : tuple of casadi.SX
        Per section: trunk length (m) and Cartesian curvature (1/m) as expressions of ``z``.
    polygons : tuple of casadi.SX
        Per section: ``s sinc(kappa s / 2n)``, the cable-independent factor of every length.
    lengths : tuple of tuple of casadi.SX
        Per section and cable: the cable's length through its own section (m), built once and
        shared by every term that needs it.
    s_low, s_range, k_scale : ndarray, shape (n,)
        The scaling: ``s = s_low + s_range z_s``, ``kx = k_scale z_kx``.
    lbx, ubx : ndarray, shape (3 n,)
        Variable bounds: ``kappa <= k_scale`` is implied by the length box (the shortest cable is at
        most ``l_mean (1 - kappa d cos(pi / N))``), ``s`` by the longest cable (see :func:`_trunk_bounds`).
    bend_limited : tuple of bool
        Sections whose 90-deg-per-guide bend limit is not implied by the bounds and needs a constraint.
    """

    robot: Robot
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

    def through(self, j: int, cos_psi: float, sin_psi: float):
        """Length (m) a cable at angle psi spends in section j and its connector (for the tangle)."""
        sec = self.robot.sections[j]
        return (
            self.polygons[j] * cable_factor_expr(self.kx[j], self.ky[j], sec.radius, cos_psi, sin_psi) + sec.connector
        )

    def tangled(self, k: int) -> list:
        """Tangled lengths (m) of section k's cables: own length plus every proximal section's share."""
        sec = self.robot.sections[k]
        out = []
        for i in range(sec.n_cables):
            total = self.lengths[k][i]
            for j in range(k):
                total = total + self.through(j, float(sec.cos_psi[i]), float(sec.sin_psi[i]))
            out.append(total)
        return out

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
        z = np.clip(np.asarray(z, dtype=float).reshape(-1, 3), self.lbx.reshape(-1, 3), self.ubx.reshape(-1, 3))
        s = self.s_low + self.s_range * z[:, 0]
        kx, ky = self.k_scale * z[:, 1], self.k_scale * z[:, 2]
        kappa = np.hypot(kx, ky)
        kappa = np.where(kappa * s < 1e-12, 0.0, kappa)
        return canonical_config(np.stack([s, kappa, np.arctan2(ky, kx)], axis=-1))


def shape_variables(robot: Robot, name: str = "z") -> ShapeVariables:
    """Build the scaled variables of ``robot`` (see :class:`ShapeVariables`)."""
    n, N = robot.n_sections, robot.n_cables
    z = ca.SX.sym(name, 3 * n)
    s_low = np.array([sec.length_min for sec in robot.sections])
    s_range = np.array([sec.length_max - sec.length_min for sec in robot.sections])
    k_scale = np.array(
        [(1.0 - sec.length_min / sec.length_max) / (sec.radius * math.cos(math.pi / N)) for sec in robot.sections]
    )
    s_high, bend_limited = _trunk_bounds(robot, k_scale)
    lbx = np.tile([0.0, -1.0, -1.0], n)
    ubx = np.tile([1.0, 1.0, 1.0], n)
    ubx[0::3] = (s_high - s_low) / s_range
    s, kx, ky, polygons, lengths = [], [], [], [], []
    for j, sec in enumerate(robot.sections):
        s.append(s_low[j] + s_range[j] * z[3 * j])
        kx.append(k_scale[j] * z[3 * j + 1])
        ky.append(k_scale[j] * z[3 * j + 2])
        polygons.append(polygon_length_expr(CA, s[j], kx[j], ky[j], sec.guides))
        lengths.append(
            tuple(
                polygons[j] * cable_factor_expr(kx[j], ky[j], sec.radius, float(c), float(si))
                for c, si in zip(sec.cos_psi, sec.sin_psi)
            )
        )
    for arr in (s_low, s_range, k_scale, lbx, ubx):
        arr.setflags(write=False)
    return ShapeVariables(
        robot,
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


def _trunk_bounds(robot: Robot, k_scale: np.ndarray) -> tuple[np.ndarray, list[bool]]:
    """Upper bound on every trunk length s (m) and whether the bend limit needs a constraint.

    Intrinsic sections: s is the mean actuator length, so s <= l_max. Tendon
    sections: with x = kappa s / (2 n), the mean cable length is s sinc(x), so
    sin(x) = kappa l_mean / (2 n) <= c = K l_max / (2 n) with K the curvature
    bound. If c < 1, every valid arc (x <= pi / 2) has x <= asin(c) < pi / 2 and
    s <= l_max / sinc(asin(c)); inside that box the bend limit holds by itself.
    Otherwise s <= l_max / sinc(pi / 2) and the limit is an explicit constraint.
    """
    s_high, limited = [], []
    for sec, K in zip(robot.sections, k_scale):
        if not sec.is_tendon:
            s_high.append(sec.length_max)
            limited.append(False)
            continue
        c = K * sec.length_max / (2 * sec.guides)
        x_max = math.asin(c) if c < 1 else math.pi / 2
        s_high.append(sec.length_max * x_max / math.sin(x_max))
        limited.append(c >= 1)
    return np.array(s_high), limited


def canonical_config(config: np.ndarray) -> np.ndarray:
    """Configurations (..., 3) with kappa >= 0, phi in (-pi, pi] and phi = 0 where kappa = 0."""
    config = np.array(config, dtype=float)
    phi = np.where(config[..., 1] > 0, config[..., 2], 0.0)
    phi = np.arctan2(np.sin(phi), np.cos(phi))
    config[..., 2] = np.where(phi <= -math.pi, math.pi, phi)
    return config
