"""A model's numbers as NLP parameters, and the layout that fixes the structure of the generated code.

Every shape NLP is written over symbols for the model's numbers, not over the numbers themselves: two
models with the same :class:`Layout` generate the same expressions, hence byte-identical C code, and one
compiled library serves both (a second robot of the same design, a calibrated model). The numbers enter
at solve time as the tail of the parameter vector (:meth:`ModelParameters.values`; the solvers append
them, see :class:`planner.nlp.ShapeSolver` and :class:`planner.nlp.FastSolver`).

Parameters (:data:`SECTION_FIELDS` per section, then the section's ``cos psi`` and ``sin psi`` per cable;
the robot's reach first):

``length_min``, ``length_range``
    The section's length box ``[length_min, length_min + length_range]`` (m); also the scaling of the
    trunk-length variable, ``s = length_min + length_range z_s``.
``k_scale``
    The scaling of the curvature variables, ``kx = k_scale z_kx`` (1/m).
``radius``, ``guides``, ``connector``, ``outer_radius``
    Cable radius (m), number of guides (tendon sections; 0 for intrinsic ones), connector length (m),
    trunk radius (m).
``actuator_low``, ``actuator_span``
    The scaling of the actuator travel rows, ``(tangled - actuator_low) / actuator_span`` (m; 0 and 1 for a
    section without travel limits).

What is derived from the numbers but changes the structure of the code is the :class:`Layout`: the
actuation of every section (intrinsic sections have no guide factor), its cable count, whether its bend
limit needs a row of its own (``bend_limited``), which of its travel limits exist (a missing one is an
infinite bound: no row side, hence no slack of the fast path), and the backbone sample counts of the
environment rows (:func:`environment_counts`, connector pieces included). Row and variable bounds are
numbers too, but no parameters of this vector: IPOPT takes them at solve time, and the fast path takes
them as parameters of its own (:func:`planner.nlp.bound_values`); the margin of the limits enters only
there. Derived numbers (``k_scale``, the travel scaling, the upper bound of every trunk length) are
computed once in numpy, not in the generated code. A connector of length 0 is a parameter like any other
(it adds exact zeros); only the environment rows' connector samples depend on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from planner.robot import Robot

#: The scalar parameters of one section, in the order of the parameter vector (its cables' ``cos psi`` and
#: ``sin psi`` follow).
SECTION_FIELDS = (
    "length_min",
    "length_range",
    "k_scale",
    "radius",
    "guides",
    "connector",
    "outer_radius",
    "actuator_low",
    "actuator_span",
)


@dataclass(frozen=True)
class SectionLayout:
    """What of one section decides the structure of the NLP code.

    Attributes
    ----------
    tendon : bool
        Tendon actuation (a guide factor in every length); intrinsic otherwise.
    n_cables : int
    bend_limited : bool
        The 90-deg-per-guide bend limit is not implied by the variable box and has a row.
    actuator_min, actuator_max : bool
        The travel limit exists (a row side and a slack of the fast path).
    environment_samples : int
        Backbone samples of the environment rows (:func:`environment_counts`).
    connector_pieces : int
        Samples along the connector after the section in the environment rows (0 without a connector).
    """

    tendon: bool
    n_cables: int
    bend_limited: bool
    actuator_min: bool
    actuator_max: bool
    environment_samples: int
    connector_pieces: int

    @property
    def tag(self) -> str:
        """A short label: actuation and cables, then ``b`` (bend row), ``l`` / ``u`` (travel limits)."""
        flags = "b" * self.bend_limited + "l" * self.actuator_min + "u" * self.actuator_max
        return f"{'t' if self.tendon else 'i'}{self.n_cables}{flags}"


@dataclass(frozen=True)
class Layout:
    """The structure of a model's NLPs: models with equal layouts generate identical code.

    Attributes
    ----------
    sections : tuple of SectionLayout
    """

    sections: tuple[SectionLayout, ...]

    @property
    def name(self) -> str:
        """A name for the generated functions and libraries, from the layout only (e.g. ``t3_t3lu``)."""
        return "_".join(sec.tag for sec in self.sections)


def environment_counts(robot: Robot) -> list[int]:
    """Backbone samples per section for the environment rows: spacing at most the section's trunk radius."""
    return [max(3, math.ceil(s.length_max / s.outer_radius) + 1) for s in robot.sections]


def connector_pieces(section) -> int:
    """Pieces the connector after ``section`` is cut into by the environment rows' samples (0: none)."""
    return max(1, math.ceil(section.connector / section.outer_radius)) if section.connector else 0


def curvature_scales(robot: Robot) -> np.ndarray:
    """Per section, the bound on the curvature implied by the length box (1/m), shape (n,).

    The shortest cable is at most ``l_mean (1 - kappa d cos(pi / N))``.
    """
    N = robot.n_cables
    return np.array(
        [(1.0 - sec.length_min / sec.length_max) / (sec.radius * math.cos(math.pi / N)) for sec in robot.sections]
    )


def trunk_bounds(robot: Robot) -> tuple[np.ndarray, list[bool]]:
    """Upper bound on every trunk length s (m), shape (n,), and whether the bend limit needs a constraint.

    Intrinsic sections: s is the mean actuator length, so s <= l_max. Tendon
    sections: with x = kappa s / (2 n), the mean cable length is s sinc(x), so
    sin(x) = kappa l_mean / (2 n) <= c = K l_max / (2 n) with K the curvature
    bound. If c < 1, every valid arc (x <= pi / 2) has x <= asin(c) < pi / 2 and
    s <= l_max / sinc(asin(c)); inside that box the bend limit holds by itself.
    Otherwise s <= l_max / sinc(pi / 2) and the limit is an explicit constraint.
    """
    s_high, limited = [], []
    for sec, K in zip(robot.sections, curvature_scales(robot)):
        if not sec.is_tendon:
            s_high.append(sec.length_max)
            limited.append(False)
            continue
        c = K * sec.length_max / (2 * sec.guides)
        x_max = math.asin(c) if c < 1 else math.pi / 2
        s_high.append(sec.length_max * x_max / math.sin(x_max))
        limited.append(c >= 1)
    return np.array(s_high), limited


def layout_of(robot: Robot) -> Layout:
    """The :class:`Layout` of ``robot``."""
    _, limited = trunk_bounds(robot)
    counts = environment_counts(robot)
    return Layout(
        tuple(
            SectionLayout(
                sec.is_tendon,
                sec.n_cables,
                bool(limited[j]),
                sec.actuator_min is not None,
                sec.actuator_max is not None,
                counts[j],
                connector_pieces(sec),
            )
            for j, sec in enumerate(robot.sections)
        )
    )


@dataclass(frozen=True, eq=False)
class SectionSymbols:
    """The parameters of one section as casadi.SX scalars (see the module notes for their meaning).

    Attributes
    ----------
    length_min, length_range, k_scale, radius, guides, connector, outer_radius, actuator_low, actuator_span
        casadi.SX scalars.
    cos_psi, sin_psi : tuple of casadi.SX
        Per cable.
    block : slice
        Where the section's parameters are in the model's vector.
    """

    length_min: ca.SX
    length_range: ca.SX
    k_scale: ca.SX
    radius: ca.SX
    guides: ca.SX
    connector: ca.SX
    outer_radius: ca.SX
    actuator_low: ca.SX
    actuator_span: ca.SX
    cos_psi: tuple
    sin_psi: tuple
    block: slice


@dataclass(frozen=True, eq=False)
class ModelParameters:
    """The numbers of a model as a parameter vector: its symbols, and its values for a given robot.

    Attributes
    ----------
    layout : Layout
    symbols : casadi.SX, shape (count, 1)
        The parameter column; every expression of the NLP reads the model's numbers from it.
    reach : casadi.SX
        The robot's reach (m): the scale of tip-position errors.
    sections : tuple of SectionSymbols
    """

    layout: Layout
    symbols: ca.SX
    reach: ca.SX
    sections: tuple

    @property
    def count(self) -> int:
        """Length of the parameter vector."""
        return int(self.symbols.shape[0])

    @classmethod
    def of(cls, layout: Layout) -> ModelParameters:
        """The symbols of every model of ``layout``."""
        width = [len(SECTION_FIELDS) + 2 * sec.n_cables for sec in layout.sections]
        symbols = ca.SX.sym("model", 1 + sum(width))
        sections, at = [], 1
        for sec, w in zip(layout.sections, width):
            fields = [symbols[at + k] for k in range(len(SECTION_FIELDS))]
            angles = at + len(SECTION_FIELDS)
            cos_psi = tuple(symbols[angles + i] for i in range(sec.n_cables))
            sin_psi = tuple(symbols[angles + sec.n_cables + i] for i in range(sec.n_cables))
            sections.append(SectionSymbols(*fields, cos_psi, sin_psi, slice(at, at + w)))
            at += w
        return cls(layout, symbols, symbols[0], tuple(sections))

    def field(self, values: np.ndarray, j: int, name: str) -> float:
        """Section ``j``'s value of the parameter ``name`` (one of :data:`SECTION_FIELDS`) in ``values``."""
        return float(values[self.sections[j].block.start + SECTION_FIELDS.index(name)])

    def values(self, robot: Robot) -> np.ndarray:
        """The parameter vector of ``robot`` (count,), read-only.

        Raises
        ------
        ValueError
            If ``robot`` has another layout (its NLPs have another structure).
        """
        layout = layout_of(robot)
        if layout != self.layout:
            raise ValueError(f"{robot.name}: layout {layout.name} differs from the NLP's {self.layout.name}")
        out = np.empty(self.count)
        out[0] = robot.reach
        for sec, sym, k_scale in zip(robot.sections, self.sections, curvature_scales(robot)):
            travel = (0.0, 1.0)
            if sec.actuator_min is not None or sec.actuator_max is not None:
                width = sec.length_max - sec.length_min
                lo = sec.actuator_min if sec.actuator_min is not None else sec.actuator_max - width
                hi = sec.actuator_max if sec.actuator_max is not None else sec.actuator_min + width
                travel = (lo, hi - lo)
            fields = (
                sec.length_min,
                sec.length_max - sec.length_min,
                k_scale,
                sec.radius,
                0.0 if sec.guides is None else float(sec.guides),
                sec.connector,
                sec.outer_radius,
                *travel,
            )
            out[sym.block] = [*fields, *sec.cos_psi, *sec.sin_psi]
        out.setflags(write=False)
        return out


def model_parameters(robot: Robot) -> tuple[ModelParameters, np.ndarray]:
    """The symbols of ``robot``'s layout and ``robot``'s values of them."""
    model = ModelParameters.of(layout_of(robot))
    return model, model.values(robot)
