"""The barrier Gauss-Newton iteration of :class:`planner.nlp.FastSolver` as CasADi functions (see
:mod:`planner.nlp._fast` for the method).

The functions take one parameter column: the problem's own parameters, the model's
(:class:`planner.nlp.ModelParameters`) and the finite bounds of the variable box and the rows
(:func:`bound_values`), so the generated code holds no number of the model.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from planner.nlp._terms import Constraints
from planner.nlp._variables import ShapeVariables

#: Stop codes of the last state entry, and the status strings they are reported as.
RUNNING, REACHED, STATIONARY, STALLED = 0, 1, 2, 3
STATUS = {RUNNING: "Fast_Iteration_Limit", REACHED: "Fast_Reached", STATIONARY: "Fast_Stationary"}
STATUS[STALLED] = "Fast_Stalled"
#: Stops that count as converged (a goal met, or a stationary point of the smallest barrier).
FAST_CONVERGED = frozenset({STATUS[REACHED], STATUS[STATIONARY]})
#: The stop of a solve that was still running when its iterations ran out.
FAST_OUT_OF_ITERATIONS = STATUS[RUNNING]

#: Barrier parameter of a cold solve, and the smallest (scaled objective units).
MU_COLD = 1e-2
MU_MIN = 1e-13
#: The barrier falls when the barrier gradient's largest entry is within this many times mu ...
MU_GAP = 10.0
#: ... by this factor, or to mu^1.5 when that is smaller.
MU_FACTOR = 0.2
#: Stationary: mu at most this (times the objective, when that is below 1; at least MU_MIN) and the barrier
#: gradient's largest entry at most STATIONARY_GRADIENT. The barrier then costs at most about (rows) mu of
#: the objective: for a goal half the robot's reach out of reach, under a micrometre of tip distance per
#: metre of reach.
MU_STATIONARY = 1e-8
STATIONARY_GRADIENT = 1e-7
#: Step lengths tried per iteration: alpha, alpha / 2, ... (this many).
BACKTRACKS = 4
#: No step accepted while the damping grows past this: stalled; stationary instead (at the precision of the
#: objective) when the barrier gradient is at most STALL_GRADIENT and mu at most MU_STATIONARY.
STALL_DAMPING = 1e10
STALL_GRADIENT = 1e-5
#: A start with a slack below this starts with mu scaled down by slack / SLACK_REFERENCE: a large barrier
#: would first push it off the limit it is near, which a start already near the goal must not be.
SLACK_REFERENCE = 0.01
#: Starting damping.
DELTA_INIT = 1e-6


@dataclass(frozen=True, eq=False)
class LeastSquaresProblem:
    """A shape problem ``min |residuals|^2`` subject to constraint rows, with a stop test.

    Attributes
    ----------
    variables : ShapeVariables
    parameters : casadi.SX
        Column of the problem's own parameters (goal, start, ...); the solver appends the model's
        (``variables.parameters``) and the finite bounds (:func:`bound_values`) at every solve.
    residuals : casadi.SX
        Column of residuals (scaled, O(1)).
    constraints : Constraints
        Rows ``lower <= g <= upper``; the variable box comes from ``variables``.
    done : casadi.SX
        Scalar, nonzero where the point already meets the goal (checked before every step).
    curved : int or None
        The Newton step takes the curvature of the first ``curved`` residuals only (the rest, nearly
        linear or weighted down, get Gauss-Newton's): less code. ``None``: all of them.
    """

    variables: ShapeVariables
    parameters: ca.SX
    residuals: ca.SX
    constraints: Constraints
    done: ca.SX
    curved: int | None = None


def _bound_count(problem: LeastSquaresProblem) -> int:
    """Number of finite bounds of the variable box and the rows: one slack, and one parameter, each."""
    cons = problem.constraints
    return 2 * problem.variables.z.shape[0] + sum(np.isfinite(b) for b in (*cons.lower, *cons.upper))


def bound_values(problem: LeastSquaresProblem) -> np.ndarray:
    """The finite bounds of the variable box and the rows (in the order of the slacks), shape (m,): the last
    parameters of the fast path (which of the bounds are finite is part of the layout)."""
    v, cons = problem.variables, problem.constraints
    out = [b for lo, hi in zip(v.lbx, v.ubx) for b in (lo, hi)]
    for lo, hi in zip(cons.lower, cons.upper):
        out += [b for b in (lo, hi) if np.isfinite(b)]
    return np.array(out, dtype=float)


@dataclass(frozen=True, eq=False)
class _Inputs:
    """The parameter column of the generated functions -- the problem's own, the model's, the finite
    bounds -- and every one-sided slack ``c >= 0`` of the variable box and the rows over it."""

    p: ca.SX
    slacks: ca.SX

    @classmethod
    def of(cls, problem: LeastSquaresProblem) -> _Inputs:
        v, z, cons = problem.variables, problem.variables.z, problem.constraints
        bounds = ca.SX.sym("bounds", _bound_count(problem))
        cs, at = [], 0
        for i in range(z.shape[0]):
            cs += [z[i] - bounds[at], bounds[at + 1] - z[i]]
            at += 2
        for g, lo, hi in zip(cons.g, cons.lower, cons.upper):
            if np.isfinite(lo):
                cs.append(g - bounds[at])
                at += 1
            if np.isfinite(hi):
                cs.append(bounds[at] - g)
                at += 1
        return cls(ca.vertcat(problem.parameters, v.parameters, bounds), ca.vertcat(*cs))


def iteration_functions(problem: LeastSquaresProblem) -> tuple[ca.Function, ca.Function, ca.Function]:
    """The iterations ``(state, p) -> state`` (Gauss-Newton, exact) and the start test ``(z, p) -> min slack``,
    ``p`` the whole parameter column of :class:`_Inputs`."""
    inputs = _Inputs.of(problem)
    merit = _merit(problem, inputs)
    return (*(_iteration(problem, inputs, exact, merit) for exact in (False, True)), _start_test(problem, inputs))


def _start_test(problem: LeastSquaresProblem, inputs: _Inputs) -> ca.Function:
    return ca.Function("fast_slack", [problem.variables.z, inputs.p], [ca.mmin(inputs.slacks)])


def _merit(problem: LeastSquaresProblem, inputs: _Inputs) -> ca.Function:
    """``(z, p, mu) -> (phi, least slack)``: the barrier merit at a trial point (called per backtrack, so its
    code is generated once, not once per trial)."""
    z, p, r = problem.variables.z, inputs.p, problem.residuals
    c = inputs.slacks
    mu = ca.SX.sym("mu")
    phi = ca.dot(r, r) - mu * ca.sum1(ca.log(ca.fmax(c, 1e-300)))
    return ca.Function("fast_merit", [z, p, mu], [phi, ca.mmin(c)])


def _direction(problem: LeastSquaresProblem, inputs: _Inputs, exact: bool) -> ca.Function:
    """``(state, p) -> (dz, alpha, slope, phi, gnorm, stop)``: the step, its fraction-to-boundary length, the
    slope and merit there, and the stop test at the current point."""
    z, p, r = problem.variables.z, inputs.p, problem.residuals
    c = inputs.slacks
    nz = z.shape[0]
    mu, delta, stop = ca.SX.sym("mu"), ca.SX.sym("delta"), ca.SX.sym("stop")
    J, Jc = ca.jacobian(r, z), ca.jacobian(c, z)
    inv = 1.0 / c
    phi = ca.dot(r, r) - mu * ca.sum1(ca.log(c))
    grad = 2.0 * (J.T @ r) - mu * (Jc.T @ inv)
    barrier = mu * (Jc.T @ ca.diag(inv * inv) @ Jc) + delta * ca.SX.eye(nz)
    # Gauss-Newton (robust, and quadratic near a solution with zero residual) or Newton with the residuals'
    # own curvature too (Gauss-Newton converges only linearly where the residual stays large: a goal out of reach)
    if exact:
        k = r.shape[0] if problem.curved is None else problem.curved
        rest = J[k:, :]
        curvature = ca.hessian(ca.dot(r[:k], r[:k]), z)[0] + 2.0 * (rest.T @ rest)
    else:
        curvature = 2.0 * (J.T @ J)
    gnorm = ca.mmax(ca.fabs(grad))
    reached = problem.done != 0
    stalled = delta > STALL_DAMPING
    # no step lowers phi any more (at the precision of phi) with a small gradient at the smallest barriers
    floor = ca.logic_and(stalled, gnorm <= STALL_GRADIENT)
    # (a small residual needs a smaller barrier: near a goal on a limit the barrier's offset is sqrt(mu))
    small_mu = mu <= ca.fmax(MU_MIN, MU_STATIONARY * ca.fmin(1.0, ca.dot(r, r)))
    stationary = ca.logic_and(small_mu, ca.logic_or(gnorm <= STATIONARY_GRADIENT, floor))
    new_stop = ca.if_else(
        stop != 0,
        stop,
        ca.if_else(reached, REACHED, ca.if_else(stationary, STATIONARY, ca.if_else(stalled, STALLED, RUNNING))),
    )
    dz = -ca.solve(curvature + barrier, grad)
    shrink = Jc @ dz
    alpha = ca.SX(1.0)
    for i in range(c.shape[0]):
        alpha = ca.fmin(alpha, ca.if_else(shrink[i] < 0, -0.99 * c[i] / shrink[i], 1.0))
    state = ca.vertcat(z, mu, delta, stop)
    name = "fast_direction_exact" if exact else "fast_direction_gauss_newton"
    return ca.Function(name, [state, p], [dz, alpha, ca.dot(grad, dz), phi, gnorm, new_stop])


def _iteration(problem: LeastSquaresProblem, inputs: _Inputs, exact: bool, merit: ca.Function) -> ca.Function:
    """One iteration ``(state, p) -> state``; ``exact``: with the residuals' curvature in the Hessian.

    Written in MX over two SX functions (the step, and the merit at a trial point), so the generated code
    holds each once."""
    nz = problem.variables.z.shape[0]
    state, p = ca.MX.sym("state", nz + 3), ca.MX.sym("p", inputs.p.shape[0])
    z, mu, delta = state[:nz], state[nz], state[nz + 1]
    dz, alpha, slope, phi, gnorm, new_stop = _direction(problem, inputs, exact)(state, p)
    # the first of alpha, alpha / 2, ... that keeps every slack positive and lowers phi (Armijo), alpha the
    # fraction-to-boundary step length
    z_new, taken, first = z, ca.MX(0), ca.MX(0)
    for k in reversed(range(BACKTRACKS)):
        trial = alpha * 0.5**k
        zt = z + trial * dz
        phit, least = merit(zt, p, mu)
        ok = ca.logic_and(ca.logic_and(least > 0, phit <= phi + 1e-4 * trial * slope), slope < 0)
        z_new = ca.if_else(ok, zt, z_new)
        taken = ca.logic_or(taken, ok)
        first = ok if k == 0 else first
    accept = ca.logic_and(new_stop == RUNNING, taken)
    z_new = ca.if_else(accept, z_new, z)
    shrink_delta = ca.if_else(first, ca.fmax(delta / 3.0, 1e-12), delta)
    delta_new = ca.if_else(new_stop != RUNNING, delta, ca.if_else(accept, shrink_delta, delta * 4.0))
    mu_new = ca.if_else(gnorm <= MU_GAP * mu, ca.fmax(MU_MIN, ca.fmin(MU_FACTOR * mu, mu**1.5)), mu)
    mu_new = ca.if_else(new_stop != RUNNING, mu, mu_new)
    name = "fast_exact" if exact else "fast_gauss_newton"
    return ca.Function(name, [state, p], [ca.vertcat(z_new, mu_new, delta_new, new_stop)])
