"""A shape NLP and its IPOPT solver (compiled to C when a compiler is found)."""

from __future__ import annotations

import logging
import os
import shutil
import signal
import subprocess
import tempfile
import threading
from dataclasses import dataclass

import casadi as ca
import numpy as np

from planner.nlp._terms import Constraints
from planner.nlp._variables import ShapeVariables

log = logging.getLogger(__name__)

#: IPOPT return statuses that count as converged.
CONVERGED = frozenset({"Solve_Succeeded", "Solved_To_Acceptable_Level"})

#: A warm start (primal and dual) from a converged point with a tiny barrier parameter and a
#: tight tolerance. An interior-point method keeps its iterates about sqrt(mu / curvature) away
#: from an active bound, which leaves goals on the workspace boundary (a fully extended trunk,
#: say) ~0.1 mm short at the main tolerance; a polish brings that to ~1e-6 m in a few iterations.
POLISH_OPTIONS = {
    "tol": 1e-12,
    "max_iter": 30,
    "mu_strategy": "monotone",
    "mu_init": 1e-11,
    "warm_start_init_point": "yes",
    "warm_start_bound_push": 1e-12,
    "warm_start_bound_frac": 1e-12,
    "warm_start_slack_bound_push": 1e-12,
    "warm_start_slack_bound_frac": 1e-12,
    "warm_start_mult_bound_push": 1e-12,
}

_NLP_FUNCTIONS = ("nlp_f", "nlp_g", "nlp_grad", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l")
_JIT_FLAGS = "-O1"


def ipopt_options(tol: float = 1e-6, max_iter: int = 100, extra: dict | None = None) -> dict:
    """IPOPT settings for the hand-scaled shape NLPs (measured on the shipped models).

    Exact Hessians (limited-memory BFGS needed 200+ iterations where the exact
    Hessian needs about 10); the adaptive barrier update with the probing oracle
    (halves the iterations of warm starts: the monotone update first pushes a
    start that nearly solves the problem away from its bounds); no bound
    relaxation (answers stay inside the tightened limits); no automatic scaling
    (the variables and constraints are scaled by hand).
    """
    return {
        "print_level": 0,
        "sb": "yes",
        "hessian_approximation": "exact",
        "bound_relax_factor": 0.0,
        "constr_viol_tol": 1e-10,
        "tol": tol,
        "max_iter": max_iter,
        "mu_strategy": "adaptive",
        "mu_oracle": "probing",
        "fast_step_computation": "yes",
        "nlp_scaling_method": "none",
        **(extra or {}),
    }


@dataclass(frozen=True, eq=False)
class ShapeProblem:
    """An NLP over :class:`ShapeVariables`: objective, parameters and constraint blocks.

    Attributes
    ----------
    variables : ShapeVariables
    parameters : casadi.SX
        Column of every parameter the objective and constraints use.
    objective : casadi.SX
        Scalar cost.
    constraints : Constraints
    """

    variables: ShapeVariables
    parameters: ca.SX
    objective: ca.SX
    constraints: Constraints

    def nlp(self) -> dict:
        """The CasADi NLP dictionary."""
        g = ca.vertcat(*self.constraints.g) if len(self.constraints) else ca.SX(0, 1)
        return {"x": self.variables.z, "p": self.parameters, "f": self.objective, "g": g}


@dataclass(frozen=True, eq=False)
class SolveOutcome:
    """One IPOPT run.

    Attributes
    ----------
    z : ndarray, shape (3 n,)
        Final point in solver coordinates (the initial guess if IPOPT failed outright).
    status : str
        IPOPT's return status (``"Exception"`` or ``"NonFinite"`` for a run that produced nothing).
    converged : bool
    iterations : int
    multipliers : tuple of (lam_x, lam_g) or None
        For a warm-started polish.
    """

    z: np.ndarray
    status: str
    converged: bool
    iterations: int
    multipliers: tuple | None


class ShapeSolver:
    """IPOPT for one :class:`ShapeProblem`, built once and reused; calls are serialised with a lock.

    Parameters
    ----------
    problem : ShapeProblem
    options : dict
        IPOPT options (:func:`ipopt_options`).
    polish : dict or None
        Options overriding ``options`` for warm-started polishing runs
        (:data:`POLISH_OPTIONS`); ``None``: no polishing solver.
    jit : bool or None
        Compile the NLP functions to C: ``True`` always (falls back to the CasADi
        virtual machine with a warning when compilation fails), ``False`` never,
        ``None`` when a C compiler is found. Compilation (about 1-2.5 s) happens
        in a temporary directory, never in the source tree.
    name : str
        Solver name (logs).
    """

    def __init__(
        self,
        problem: ShapeProblem,
        options: dict,
        *,
        polish: dict | None = None,
        jit: bool | None = None,
        name: str = "shape",
    ):
        self.problem = problem
        v = problem.variables
        self._bounds = {
            "lbx": ca.DM(v.lbx),
            "ubx": ca.DM(v.ubx),
            "lbg": ca.DM(np.array(problem.constraints.lower, dtype=float)),
            "ubg": ca.DM(np.array(problem.constraints.upper, dtype=float)),
        }
        base = {"print_time": False, "calc_lam_p": False, "calc_lam_x": False, "ipopt": dict(options)}
        all_opts = [base] + ([{**base, "ipopt": {**base["ipopt"], **polish}}] if polish is not None else [])
        nlp = problem.nlp()
        plain = [ca.nlpsol(f"{name}_{i}", "ipopt", nlp, {**opts, "expand": True}) for i, opts in enumerate(all_opts)]
        use_jit = find_compiler() is not None if jit is None else jit
        self.compiled = False
        if use_jit:
            try:
                plain = _compiled(plain[0], all_opts, name)
                self.compiled = True
            except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
                log.warning("%s: could not compile the NLP (%s); using the CasADi virtual machine", name, exc)
        self._solver = plain[0]
        self._polisher = plain[1] if len(plain) > 1 else None
        self._lock = threading.Lock()

    def solve(self, z0: np.ndarray, params: np.ndarray, warm: tuple | None = None) -> SolveOutcome:
        """One IPOPT run from ``z0`` (clipped into the variable box); with ``warm`` multipliers, a polish."""
        v = self.problem.variables
        z0 = np.clip(np.asarray(z0, dtype=float), v.lbx, v.ubx)
        args = {"x0": z0, "p": params, **self._bounds}
        solver = self._solver
        if warm is not None:
            if self._polisher is None:
                raise ValueError("this solver was built without polishing options")
            solver = self._polisher
            args.update(lam_x0=warm[0], lam_g0=warm[1])
        with self._lock:
            try:
                out = _interruptible(lambda: solver(**args))
                stats = solver.stats()
            except RuntimeError as exc:  # evaluation errors surface as RuntimeError
                log.warning("IPOPT raised %s", exc)
                return SolveOutcome(z0, "Exception", False, 0, None)
        z = np.asarray(out["x"], dtype=float).ravel()
        iterations = int(stats.get("iter_count", 0))
        if not np.all(np.isfinite(z)):
            return SolveOutcome(z0, "NonFinite", False, iterations, None)
        status = str(stats.get("return_status"))
        multipliers = (np.asarray(out["lam_x"]).ravel(), np.asarray(out["lam_g"]).ravel())
        return SolveOutcome(z, status, status in CONVERGED, iterations, multipliers)


def _interruptible(call):
    """Run ``call()`` so that Ctrl-C stops the program.

    CasADi turns a KeyboardInterrupt raised during a solve into a failed solve
    (``NonIpopt_Exception_Thrown``) and swallows it; on the main thread, with Python's
    default Ctrl-C handler in place, this notes the interrupt and raises it again once
    the solver has returned.
    """
    if threading.current_thread() is not threading.main_thread() or (
        signal.getsignal(signal.SIGINT) is not signal.default_int_handler
    ):
        return call()
    interrupted = []

    def handler(signum, frame):
        interrupted.append(signum)
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)
    try:
        result = call()
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if interrupted:
        raise KeyboardInterrupt
    return result


def find_compiler() -> str | None:
    """The C compiler used for NLP compilation: ``$CC``, gcc, cc or clang, or None."""
    for name in (os.environ.get("CC"), "gcc", "cc", "clang"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def _compiled(plain, all_opts: list[dict], name: str) -> list:
    """Compile the NLP functions of ``plain`` to C in a temporary directory; one solver per options dict."""
    compiler = find_compiler()
    if compiler is None:
        raise OSError("no C compiler found (set CC)")
    with tempfile.TemporaryDirectory(prefix="continuum-nlp-") as tmp:
        gen = ca.CodeGenerator("shape_nlp.c", {"with_header": False})
        gen.add(plain.oracle())
        for fname in _NLP_FUNCTIONS:
            gen.add(plain.get_function(fname))
        gen.generate(tmp + os.sep)
        lib = os.path.join(tmp, "shape_nlp.so")
        subprocess.run(
            [compiler, _JIT_FLAGS, "-shared", "-fPIC", os.path.join(tmp, "shape_nlp.c"), "-o", lib, "-lm"],
            check=True,
            capture_output=True,
            timeout=300,
        )
        # The library is loaded (dlopen) here, so the directory can go afterwards.
        return [ca.nlpsol(f"{name}_{i}", "ipopt", lib, opts) for i, opts in enumerate(all_opts)]
