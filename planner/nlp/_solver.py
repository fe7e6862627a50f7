"""A shape NLP and its IPOPT solver (compiled to C when a compiler is found)."""

from __future__ import annotations

import json
import logging
import os
import shutil
import signal
import subprocess
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from planner.nlp._cache import LibraryBuild, code_identity, library_key
from planner.nlp._terms import Constraints
from planner.nlp._variables import ShapeVariables

log = logging.getLogger(__name__)

#: IPOPT return statuses that count as converged.
CONVERGED = frozenset({"Solve_Succeeded", "Solved_To_Acceptable_Level"})
#: The status of a run stopped at its deadline (IPOPT's own, when the iteration callback asks it to stop; also
#: given to a run not started because its deadline had passed).
STOPPED = "User_Requested_Stop"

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
_GENERATOR_OPTIONS = {"with_header": False}
#: The CasADi options of every shape NLP solver besides IPOPT's own and the deadline callback. The code
#: generated from a solver's functions depends on them, so they are part of its cache identity too.
_NLPSOL_OPTIONS = {"print_time": False, "calc_lam_p": False, "calc_lam_x": False}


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
        Column of the problem's own parameters (goal, start, ...). The NLP's parameter vector is this
        followed by the model's (``variables.parameters``), which the solver appends at every solve.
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
        p = ca.vertcat(self.parameters, self.variables.parameters)
        return {"x": self.variables.z, "p": p, "f": self.objective, "g": g}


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

    @property
    def stopped(self) -> bool:
        """The run was stopped (or not started) because its deadline passed."""
        return self.status == STOPPED


class _Deadline:
    """The deadline of the current solve of one :class:`ShapeSolver` (``time.monotonic()`` seconds or
    ``None``), set and cleared under the solver's lock."""

    __slots__ = ("value",)

    def __init__(self):
        self.value: float | None = None


class _StopAtDeadline(ca.Callback):
    """IPOPT's iteration callback: asks it to stop (returns 1) once the current solve's deadline has passed.

    It reads no input (``eval_buffer``, the copy-free interface: no matrices are built), only the clock and
    the deadline the solver holds for the current solve."""

    def __init__(self, name: str, sparsity_in: list, deadline: _Deadline):
        ca.Callback.__init__(self)
        self._sparsity_in = sparsity_in
        self._deadline = deadline
        self.construct(name, {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "stop"

    def get_sparsity_in(self, i):
        return self._sparsity_in[i]

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, 1)

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        deadline = self._deadline.value
        res[0].cast("d")[0] = 1.0 if deadline is not None and time.monotonic() >= deadline else 0.0
        return 0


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
        in the compiled-code cache (:func:`planner.nlp.cache_directory`), never in the source tree; a
        library compiled before for byte-identical code is loaded from there instead.
    name : str
        Solver name (logs; the generated code does not depend on it).

    Notes
    -----
    Every run may be given a deadline (:meth:`solve`): IPOPT's iteration callback (a
    :class:`casadi.Callback`, compiled solvers included) reads the deadline the solver holds for the current
    run and stops IPOPT at the first iteration after it. It costs about 15-20 us per iteration, against
    0.2-2 ms for an iteration of the shape NLPs.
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
        self._deadline = _Deadline()
        sparsity = [
            ca.Sparsity.dense(n, 1)
            for n in (v.z.shape[0], 1, len(problem.constraints), v.z.shape[0], len(problem.constraints))
        ]
        sparsity.append(ca.Sparsity.dense(problem.parameters.shape[0] + v.model.count, 1))
        # (kept here: CasADi holds only a reference to the callback)
        self._stop = _StopAtDeadline(f"{name}_deadline", sparsity, self._deadline)
        base = {
            **_NLPSOL_OPTIONS,
            "iteration_callback": self._stop,
            "ipopt": dict(options),
        }
        all_opts = [base] + ([{**base, "ipopt": {**base["ipopt"], **polish}}] if polish is not None else [])
        nlp = problem.nlp()
        use_jit = find_compiler() is not None if jit is None else jit
        self.compiled = False

        def interpreted(i: int):
            return ca.nlpsol(f"{name}_{i}", "ipopt", nlp, {**all_opts[i], "expand": True})

        def build() -> list:
            # (compiled: no uncompiled solver is built unless the code is generated, about 0.1-0.2 s each)
            if use_jit:
                try:
                    compiled = _compiled(problem, all_opts, name)
                    self.compiled = True
                    return compiled
                except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
                    log.warning("%s: could not compile the NLP (%s); using the CasADi virtual machine", name, exc)
            return [interpreted(i) for i in range(len(all_opts))]

        # (CasADi calls the deadline callback while it builds: a Ctrl-C raised in there would be swallowed)
        plain = _interruptible(build)
        self._solver = plain[0]
        self._polisher = plain[1] if len(plain) > 1 else None
        self._lock = threading.Lock()

    def solve(
        self, z0: np.ndarray, params: np.ndarray, warm: tuple | None = None, *, deadline: float | None = None
    ) -> SolveOutcome:
        """One IPOPT run from ``z0`` (clipped into the variable box); with ``warm`` multipliers, a polish.

        ``params``: the problem's own parameters; the model's values are appended here
        (:meth:`ShapeVariables.with_model`).

        ``deadline``: an instant on :func:`time.monotonic` (s) at which the run is stopped, between two of
        its iterations (status :data:`STOPPED`, the point it had reached, not converged); a deadline already
        past when the run would start returns ``z0`` at once.
        """
        v = self.problem.variables
        z0 = np.clip(np.asarray(z0, dtype=float), v.lbx, v.ubx)
        args = {"x0": z0, "p": v.with_model(params), **self._bounds}
        solver = self._solver
        if warm is not None:
            if self._polisher is None:
                raise ValueError("this solver was built without polishing options")
            solver = self._polisher
            args.update(lam_x0=warm[0], lam_g0=warm[1])
        with self._lock:
            if deadline is not None and time.monotonic() >= deadline:
                return SolveOutcome(z0, STOPPED, False, 0, None)
            self._deadline.value = deadline
            try:
                out = _interruptible(lambda: solver(**args))
                stats = solver.stats()
            except RuntimeError as exc:  # evaluation errors surface as RuntimeError
                log.warning("IPOPT raised %s", exc)
                return SolveOutcome(z0, "Exception", False, 0, None)
            finally:
                self._deadline.value = None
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
    (``NonIpopt_Exception_Thrown``), and one raised while it builds a solver (it calls the Python
    iteration callback then) into an error, and swallows it; on the main thread, with Python's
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


def nlp_generator(plain) -> ca.CodeGenerator:
    """The C code of the NLP functions IPOPT calls, for a solver ``plain`` built over SX (``expand``)."""
    gen = ca.CodeGenerator("shape_nlp.c", _GENERATOR_OPTIONS)
    gen.add(plain.oracle())
    for fname in _NLP_FUNCTIONS:
        gen.add(plain.get_function(fname))
    return gen


def nlp_source(problem: ShapeProblem) -> str:
    """The C source a compiled :class:`ShapeSolver` of ``problem`` is built from (identical for every model
    of one layout; see :mod:`planner.nlp._model`)."""
    return nlp_generator(_plain(problem)).dump()


def nlp_identity(problem: ShapeProblem) -> list[str]:
    """What the compiled-code cache keys the C code of ``problem``'s NLP by (:func:`planner.nlp.code_identity`):
    equal exactly when :func:`nlp_source` is, and milliseconds to compute where the source takes seconds."""
    built = json.dumps({**_NLPSOL_OPTIONS, "expand": True}, sort_keys=True)
    texts = f"nlpsol ipopt {built}, {_GENERATOR_OPTIONS}: {', '.join(_NLP_FUNCTIONS)}"
    return code_identity([nlp_oracle(problem)], texts)


def nlp_oracle(problem: ShapeProblem) -> ca.Function:
    """``problem``'s NLP as the function ``nlp: (x, p) -> (f, g)`` that IPOPT's solver over it is built around
    (its ``oracle()``, the same serialized bytes: a test checks it), without building that solver."""
    nlp = problem.nlp()
    return ca.Function("nlp", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]], ["x", "p"], ["f", "g"])


def _plain(problem: ShapeProblem):
    """``problem``'s NLP as the uncompiled solver a :class:`ShapeSolver` compiles (its options but IPOPT's)."""
    return ca.nlpsol("shape", "ipopt", problem.nlp(), {**_NLPSOL_OPTIONS, "expand": True})


def _compiled(problem: ShapeProblem, all_opts: list[dict], name: str) -> list:
    """The NLP functions of ``problem`` compiled to C (or loaded from the compiled-code cache, :mod:`._cache`);
    one solver per options dict."""
    compiler = find_compiler()
    if compiler is None:
        raise OSError("no C compiler found (set CC)")
    # (file names relative to the build directory: the library does not depend on where it was built)
    command = [compiler, _JIT_FLAGS, "-shared", "-fPIC", "shape_nlp.c", "-o", "shape_nlp.so", "-lm"]

    def start(directory: Path):
        source = nlp_source(problem)  # (only when it is compiled: seconds for the larger NLPs)
        (directory / "shape_nlp.c").write_text(source, encoding="utf-8")
        subprocess.run(command, check=True, capture_output=True, timeout=300, cwd=directory)
        return lambda: directory / "shape_nlp.so"

    def load(lib: Path) -> list:
        return [ca.nlpsol(f"{name}_{i}", "ipopt", str(lib), opts) for i, opts in enumerate(all_opts)]

    key = library_key(nlp_identity(problem), compiler, [command])
    return LibraryBuild(key, name, compiler, start, load).finish()
