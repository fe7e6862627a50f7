"""Composable CasADi/IPOPT shape NLPs over ``(s, kx, ky)`` per section.

Build the symbolic robot once (:func:`shape_variables`), add the constraint
blocks the problem needs (:func:`length_box`, :func:`actuator_travel`,
:func:`bend_limit`, or all three with :func:`limits`), write an objective from
the pose expressions and costs (:func:`tip_pose`, :func:`tip_error_cost`,
:func:`least_motion_cost`), and solve it with :class:`ShapeSolver`::

    v = shape_variables(robot)
    p = casadi.SX.sym("p", 3)
    pos, tangent = tip_pose(v)
    problem = ShapeProblem(v, p, casadi.sumsqr(pos - p), limits(v, margin=1e-9))
    outcome = ShapeSolver(problem, ipopt_options()).solve(v.to_z(robot.straight_config), [0.1, 0.0, 0.7])
    config = v.to_config(outcome.z)

The reach planner (:mod:`planner.reach`) is assembled this way. The model's numbers are parameters of
the NLPs, not constants (:class:`ModelParameters`; the solvers append their values to the parameters a
problem is solved with): models of one :class:`Layout` generate the same C code (:func:`nlp_source`,
:func:`fast_sources`). Compiled solvers are kept in a disk cache (:func:`cache_directory`,
:func:`cache_entries`, :func:`clear_cache`), so a solver built again for the same code -- the same model,
or another of its layout -- loads its library instead of compiling it.
"""

from planner.nlp._barrier import FAST_CONVERGED, FAST_OUT_OF_ITERATIONS, MU_COLD, LeastSquaresProblem, bound_values
from planner.nlp._cache import (
    CACHE_ENV,
    CacheEntry,
    cache_counts,
    cache_directory,
    cache_entries,
    clear_cache,
    code_identity,
    library_key,
)
from planner.nlp._environment import (
    environment_parameters,
    environment_rows,
    environment_slots,
)
from planner.nlp._environment import parameter_count as environment_parameter_count
from planner.nlp._fast import FastSolver, fast_identity, fast_sources
from planner.nlp._model import (
    Layout,
    ModelParameters,
    SectionLayout,
    environment_counts,
    layout_of,
    model_parameters,
)
from planner.nlp._points import (
    SELF_ARC,
    TrunkSample,
    backbone_points,
    section_bases,
    self_clearance_rows,
    shortest_trunk_length,
    trunk_samples,
)
from planner.nlp._solver import (
    CONVERGED,
    POLISH_OPTIONS,
    STOPPED,
    ShapeProblem,
    ShapeSolver,
    SolveOutcome,
    find_compiler,
    ipopt_options,
    nlp_identity,
    nlp_oracle,
    nlp_source,
)
from planner.nlp._terms import (
    Constraints,
    actuator_travel,
    bend_limit,
    least_motion_cost,
    length_box,
    limits,
    tip_error_cost,
    tip_pose,
)
from planner.nlp._variables import ShapeVariables, canonical_config, shape_variables

__all__ = [
    "CACHE_ENV",
    "CONVERGED",
    "FAST_CONVERGED",
    "FAST_OUT_OF_ITERATIONS",
    "MU_COLD",
    "POLISH_OPTIONS",
    "SELF_ARC",
    "STOPPED",
    "CacheEntry",
    "Constraints",
    "FastSolver",
    "Layout",
    "LeastSquaresProblem",
    "ModelParameters",
    "SectionLayout",
    "ShapeProblem",
    "ShapeSolver",
    "ShapeVariables",
    "SolveOutcome",
    "TrunkSample",
    "actuator_travel",
    "backbone_points",
    "bend_limit",
    "bound_values",
    "cache_counts",
    "cache_directory",
    "cache_entries",
    "canonical_config",
    "clear_cache",
    "code_identity",
    "environment_counts",
    "environment_parameter_count",
    "environment_parameters",
    "environment_rows",
    "environment_slots",
    "fast_identity",
    "fast_sources",
    "find_compiler",
    "ipopt_options",
    "layout_of",
    "least_motion_cost",
    "length_box",
    "library_key",
    "limits",
    "model_parameters",
    "nlp_identity",
    "nlp_oracle",
    "nlp_source",
    "section_bases",
    "self_clearance_rows",
    "shape_variables",
    "shortest_trunk_length",
    "tip_error_cost",
    "tip_pose",
    "trunk_samples",
]
