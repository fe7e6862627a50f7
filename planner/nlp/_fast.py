"""A compiled barrier Gauss-Newton solver for small least-squares shape problems.

The reach problem has 6-12 variables and a few dozen smooth inequality rows. IPOPT
solves it in 7-10 iterations, but each costs about 0.2 ms of its own machinery; the
arithmetic of one Newton-type step is a few microseconds. :class:`FastSolver` runs
the whole iteration in C: a primal log-barrier method whose Hessian is the
Gauss-Newton one of the residuals plus the barrier's own, damped
Levenberg-Marquardt style, with a fraction-to-boundary step rule that keeps every
iterate strictly inside every row. It is a fast path, not a replacement: a solve it
does not finish is reported as not converged, and the caller runs IPOPT.

Iteration (``phi = |r|^2 - mu sum log c``, ``c`` every slack of the bounds and rows)::

    H  = 2 J'J + mu Jc' diag(1/c^2) Jc + delta I        g = 2 J'r - mu Jc' (1/c)
    dz = -H^-1 g;  alpha = min(1, 0.99 c_i / -(Jc dz)_i over the rows the step shrinks)
    accept z + alpha dz if every slack stays positive and phi falls (Armijo): delta / 3,
    else delta * 4;  mu -> max(mu_min, min(mu / 5, mu^1.5)) once |g|_inf <= 10 mu

It stops when the problem's ``done`` expression holds (the goal is met: a
least-squares problem with a zero-residual solution needs no tighter barrier), at a
stationary point of the smallest barrier (a converged answer that does not meet the
goal: the closest the limits allow, locally), when no step is accepted any more, or
after ``max_iter`` iterations. Convergence for a solution with zero residual is
quadratic; for one with a large residual (an unreachable goal) linear.
"""

from __future__ import annotations

import ctypes
import logging
import os
import subprocess
import tempfile
import threading
from dataclasses import dataclass

import casadi as ca
import numpy as np

from planner.nlp._solver import SolveOutcome, find_compiler
from planner.nlp._terms import Constraints
from planner.nlp._variables import ShapeVariables

log = logging.getLogger(__name__)

#: Stop codes of the last state entry, and the status strings they are reported as.
RUNNING, REACHED, STATIONARY, STALLED = 0, 1, 2, 3
STATUS = {RUNNING: "Fast_Iteration_Limit", REACHED: "Fast_Reached", STATIONARY: "Fast_Stationary"}
STATUS[STALLED] = "Fast_Stalled"
#: Stops that count as converged (a goal met, or a stationary point of the smallest barrier).
FAST_CONVERGED = frozenset({STATUS[REACHED], STATUS[STATIONARY]})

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
#: C compiler optimisation (-O1 compiles in about half the time of -O2 and runs within 10 % of it).
_FAST_FLAGS = "-O1"


@dataclass(frozen=True, eq=False)
class LeastSquaresProblem:
    """A shape problem ``min |residuals|^2`` subject to constraint rows, with a stop test.

    Attributes
    ----------
    variables : ShapeVariables
    parameters : casadi.SX
        Column of every parameter the residuals, rows and stop test use.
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


def _slacks(problem: LeastSquaresProblem) -> ca.SX:
    """Every one-sided slack ``c >= 0`` of the variable box and the rows."""
    v, z = problem.variables, problem.variables.z
    cs = []
    for i in range(z.shape[0]):
        cs += [z[i] - float(v.lbx[i]), float(v.ubx[i]) - z[i]]
    cons = problem.constraints
    for g, lo, hi in zip(cons.g, cons.lower, cons.upper):
        if np.isfinite(lo):
            cs.append(g - lo)
        if np.isfinite(hi):
            cs.append(hi - g)
    return ca.vertcat(*cs)


def _functions(problem: LeastSquaresProblem) -> tuple[ca.Function, ca.Function, ca.Function]:
    """The iterations ``(state, p) -> state`` (Gauss-Newton, exact) and the start test ``(z, p) -> min slack``."""
    merit = _merit(problem)
    return (*(_iteration(problem, exact, merit) for exact in (False, True)), _start_test(problem))


def _start_test(problem: LeastSquaresProblem) -> ca.Function:
    return ca.Function("fast_slack", [problem.variables.z, problem.parameters], [ca.mmin(_slacks(problem))])


def _merit(problem: LeastSquaresProblem) -> ca.Function:
    """``(z, p, mu) -> (phi, least slack)``: the barrier merit at a trial point (called per backtrack, so its
    code is generated once, not once per trial)."""
    z, p, r = problem.variables.z, problem.parameters, problem.residuals
    c = _slacks(problem)
    mu = ca.SX.sym("mu")
    phi = ca.dot(r, r) - mu * ca.sum1(ca.log(ca.fmax(c, 1e-300)))
    return ca.Function("fast_merit", [z, p, mu], [phi, ca.mmin(c)])


def _direction(problem: LeastSquaresProblem, exact: bool) -> ca.Function:
    """``(state, p) -> (dz, alpha, slope, phi, gnorm, stop)``: the step, its fraction-to-boundary length, the
    slope and merit there, and the stop test at the current point."""
    z, p, r = problem.variables.z, problem.parameters, problem.residuals
    c = _slacks(problem)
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


def _iteration(problem: LeastSquaresProblem, exact: bool, merit: ca.Function) -> ca.Function:
    """One iteration ``(state, p) -> state``; ``exact``: with the residuals' curvature in the Hessian.

    Written in MX over two SX functions (the step, and the merit at a trial point), so the generated code
    holds each once."""
    nz = problem.variables.z.shape[0]
    state, p = ca.MX.sym("state", nz + 3), ca.MX.sym("p", problem.parameters.shape[0])
    z, mu, delta = state[:nz], state[nz], state[nz + 1]
    dz, alpha, slope, phi, gnorm, new_stop = _direction(problem, exact)(state, p)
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


_NEWTON_DECLARATION = """
int fast_exact(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
"""

_DRIVER = """
int fast_solve(const casadi_real* state0, const casadi_real* p, casadi_real* state, int max_iter, int exact) {
  const casadi_real* arg[%(arg)d];
  casadi_real* res[%(res)d];
  casadi_int iw[%(iw)d];
  casadi_real w[%(w)d];
  casadi_real a[%(ns)d], b[%(ns)d], least;
  int i, k;
  arg[0] = state0; arg[1] = p; res[0] = &least;
  if (fast_slack(arg, res, iw, w, 0)) return -2;
  if (!(least > 0)) return -1;
  for (i = 0; i < %(ns)d; ++i) a[i] = state0[i];
  if (least < %(slack_ref)r) a[%(ns)d - 3] *= least / %(slack_ref)r;
  for (k = 0; k < max_iter; ++k) {
    arg[0] = a; arg[1] = p; res[0] = b;
    if ((exact ? fast_exact : fast_gauss_newton)(arg, res, iw, w, 0)) return -2;
    for (i = 0; i < %(ns)d; ++i) a[i] = b[i];
    if (a[%(ns)d - 1] != 0) { ++k; break; }
  }
  for (i = 0; i < %(ns)d; ++i) state[i] = a[i];
  return k;
}
"""


class FastSolver:
    """The barrier Gauss-Newton iteration of a :class:`LeastSquaresProblem`, compiled to C.

    Parameters
    ----------
    problem : LeastSquaresProblem
    max_iter : int
        Iterations per solve.
    jit : bool or None
        ``True``/``None``: compile with the C compiler (:func:`find_compiler`); without one, or with
        ``False``, the iteration runs in CasADi's virtual machine, one call per iteration (correct, but
        about 60 us per iteration instead of 4).
    name : str
        Library name (logs).

    Notes
    -----
    The compiler runs in the background from the constructor on (about 1-2 s); :meth:`wait`, or the first
    solve, finishes it. Thread-safe once compiled: the compiled solve keeps its work arrays on the C stack.
    """

    def __init__(self, problem: LeastSquaresProblem, *, max_iter: int = 60, jit: bool | None = None, name="fast"):
        self.problem = problem
        self.max_iter = int(max_iter)
        self._nz = problem.variables.z.shape[0]
        *self._steps, self._slack = _functions(problem)
        self._name = name
        self._lib = self._build = None
        self._build_lock = threading.Lock()
        use_jit = find_compiler() is not None if jit is None else jit
        if use_jit:
            try:
                self._build = _Build([*self._steps, self._slack], name)
            except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
                self._fell_back(exc)

    def _fell_back(self, exc) -> None:
        log.warning("%s: could not compile the fast solver (%s); using the CasADi virtual machine", self._name, exc)

    def wait(self) -> None:
        """Finish the compilation the constructor started (the first solve does it otherwise)."""
        with self._build_lock:
            build, self._build = self._build, None
            if build is not None:
                try:
                    self._lib = build.finish()
                except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
                    self._fell_back(exc)

    @property
    def compiled(self) -> bool:
        """The iteration runs as compiled C (after :meth:`wait`)."""
        self.wait()
        return self._lib is not None

    def solve(
        self, z0: np.ndarray, params: np.ndarray, mu: float = MU_COLD, *, exact: bool = False, max_iter=None
    ) -> SolveOutcome:
        """One run from ``z0`` (which must be strictly inside every row) with barrier parameter ``mu``.

        ``exact``: Newton steps with the residuals' curvature instead of Gauss-Newton (for large residuals:
        a goal out of reach). ``max_iter``: instead of the solver's.

        Returns
        -------
        SolveOutcome
            Status ``"Fast_Reached"`` or ``"Fast_Stationary"`` (converged), ``"Fast_Stalled"``,
            ``"Fast_Iteration_Limit"``, ``"Fast_Infeasible_Start"`` (``z0`` not strictly inside) or
            ``"Fast_Exception"``; never multipliers.
        """
        nz = self._nz
        max_iter = self.max_iter if max_iter is None else int(max_iter)
        state0 = np.empty(nz + 3)
        state0[:nz] = z0
        state0[nz:] = (mu, DELTA_INIT, RUNNING)
        params = np.ascontiguousarray(params, dtype=float)
        if self._build is not None:
            self.wait()
        if self._lib is not None:
            state = np.empty(nz + 3)
            dp = ctypes.POINTER(ctypes.c_double)
            ptr = [a.ctypes.data_as(dp) for a in (state0, params, state)]
            k = self._lib.fast_solve(*ptr, max_iter, int(exact))
        else:
            state, k = self._solve_vm(state0, params, self._steps[int(exact)], max_iter)
        if k == -1:
            return SolveOutcome(state0[:nz].copy(), "Fast_Infeasible_Start", False, 0, None)
        if k < 0 or not np.all(np.isfinite(state)):
            return SolveOutcome(state0[:nz].copy(), "Fast_Exception", False, max(k, 0), None)
        status = STATUS[int(state[-1])]
        return SolveOutcome(state[:nz], status, status in FAST_CONVERGED, int(k), None)

    def _solve_vm(self, state: np.ndarray, params: np.ndarray, step, max_iter: int) -> tuple[np.ndarray, int]:
        least = float(self._slack(state[: self._nz], params))
        if not least > 0:
            return state, -1
        state = state.copy()
        state[-3] *= min(1.0, least / SLACK_REFERENCE)
        for k in range(max_iter):
            state = np.asarray(step(state, params), dtype=float).ravel()
            if state[-1] != RUNNING:
                return state, k + 1
        return state, max_iter


class _Build:
    """The C compilation of a fast solver, started at once and finished by :meth:`finish`, so that the caller
    can build other things (the IPOPT solver) while the compiler runs.

    ``(Gauss-Newton iteration, Newton iteration, start test)`` and the driver go into one library; the
    Newton iteration (about twice the code, used only for goals out of reach) is its own translation unit,
    compiled in parallel with the rest."""

    def __init__(self, functions: list[ca.Function], name: str):
        compiler = find_compiler()
        if compiler is None:
            raise OSError("no C compiler found (set CC)")
        sizes = {
            "arg": max(f.sz_arg() for f in functions),
            "res": max(f.sz_res() for f in functions),
            "iw": max(max(f.sz_iw() for f in functions), 1),
            "w": max(max(f.sz_w() for f in functions), 1),
            "ns": functions[0].size1_out(0),
            "slack_ref": SLACK_REFERENCE,
        }
        gauss_newton, newton, start_test = functions
        self._compiler, self._name = compiler, name
        self._tmp = tempfile.TemporaryDirectory(prefix="continuum-fast-")
        tmp = self._tmp.name
        units = []
        for unit, members in (("fast_main", [gauss_newton, start_test]), ("fast_newton", [newton])):
            gen = ca.CodeGenerator(f"{unit}.c", {"with_header": False})
            for function in members:
                gen.add(function)
            gen.generate(tmp + os.sep)
            units.append(os.path.join(tmp, f"{unit}.c"))
        with open(units[0], "a", encoding="utf-8") as fh:
            fh.write(_NEWTON_DECLARATION + _DRIVER % sizes)
        self._objects = [source[:-2] + ".o" for source in units]
        self._jobs = [
            subprocess.Popen(
                [compiler, _FAST_FLAGS, "-fPIC", "-c", source, "-o", obj],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
            )
            for source, obj in zip(units, self._objects)
        ]

    def finish(self):
        """Wait for the compiler, link and load the library (the sources go)."""
        try:
            for job in self._jobs:
                _, err = job.communicate(timeout=300)
                if job.returncode:
                    raise subprocess.CalledProcessError(job.returncode, job.args, stderr=err)
            lib_path = os.path.join(self._tmp.name, f"{self._name}.so")
            subprocess.run(
                [self._compiler, "-shared", *self._objects, "-o", lib_path, "-lm"],
                check=True,
                capture_output=True,
                timeout=300,
            )
            lib = ctypes.CDLL(lib_path)  # loaded now, so the directory can go
        finally:
            for job in self._jobs:
                if job.poll() is None:
                    job.kill()
            self._tmp.cleanup()
        lib.fast_solve.restype = ctypes.c_int
        dp = ctypes.POINTER(ctypes.c_double)
        lib.fast_solve.argtypes = [dp, dp, dp, ctypes.c_int, ctypes.c_int]
        return lib
