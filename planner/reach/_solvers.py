"""The solvers of a reach planner: one IPOPT solver per obstacle-slot layout, and the compiled fast path."""

from __future__ import annotations

import logging
import threading
import time

import numpy as np

from planner.environment import Environment
from planner.nlp import (
    MU_COLD,
    POLISH_OPTIONS,
    FastSolver,
    ShapeSolver,
    environment_slots,
    ipopt_options,
    layout_of,
)
from planner.reach._problem import reach_least_squares, reach_problem
from planner.reach._types import ReachOptions

log = logging.getLogger("planner.reach")

#: Fast-path iterations for a goal proved out of reach (Newton steps; typically 60-110).
FAR_ITERATIONS = 200
#: A start on a limit is moved this far (and then farther) towards the interior anchor for the fast path.
INWARD = (1e-6, 1e-3, 0.1, 0.5, 1.0)


class ReachSolvers:
    """The solvers of one reach planner, by obstacle-slot layout, and its fast path.

    Parameters
    ----------
    robot : Robot
    options : ReachOptions

    Attributes
    ----------
    robot : Robot
    options : ReachOptions
    problem : planner.nlp.ShapeProblem
        The reach NLP without environment rows.
    variables : planner.nlp.ShapeVariables
        Its variables (scaling, bounds, coordinates).
    fast : planner.nlp.FastSolver or None
        The barrier Gauss-Newton fast path (``None`` when ``options.fast`` is false); its compiler runs in
        the background from the constructor on (:meth:`wait`).
    anchor : ndarray, shape (3 n,)
        The straight mid-length pose in solver coordinates: strictly inside every limit.
    builds : int
        How many IPOPT solvers were built (the one without environment rows included).

    Notes
    -----
    The solver without environment rows (slots ``None``) is built, and compiled when ``options.jit`` asks,
    in the constructor; the solver of any other layout on first need (:meth:`solver_for`), without C
    compilation (environment rows make compilation take minutes) and without a polishing solver (only the
    base solver's answers are polished: half the build, 0.06-0.15 s). :meth:`solver_for` may be called from
    several threads: a layout's solver is built once, under a lock, and every caller gets that one.
    """

    def __init__(self, robot, options: ReachOptions):
        self.robot = robot
        self.options = options
        self.builds = 0
        self._lock = threading.Lock()
        self.fast = None
        if options.fast:  # its compiler runs while the IPOPT solvers are built
            self.fast = FastSolver(
                reach_least_squares(robot, options),
                max_iter=options.fast_max_iter,
                jit=options.jit,
                name=f"fast_{layout_of(robot).name}",
            )
        self.problem = reach_problem(robot, options)
        self.variables = self.problem.variables
        self.anchor = self.variables.to_z(robot.straight_config)
        self._solvers: dict = {None: self._build(self.problem, options.jit, None)}

    def __getitem__(self, slots: tuple[int, int] | None) -> ShapeSolver:
        """The solver built for obstacle slots ``slots`` (``None``: no environment rows).

        Raises
        ------
        KeyError
            When none was built for them yet.
        """
        return self._solvers[slots]

    @property
    def base(self) -> ShapeSolver:
        """The solver of the reach NLP without environment rows."""
        return self._solvers[None]

    def wait(self) -> None:
        """Wait for the fast path's compiler (if any) to finish."""
        if self.fast is not None:
            self.fast.wait()

    def _build(self, problem, jit, slots) -> ShapeSolver:
        suffix = "" if slots is None else f"_env_{slots[0]}_{slots[1]}"
        solver = ShapeSolver(
            problem,
            ipopt_options(self.options.tol, self.options.max_iter, dict(self.options.ipopt_options)),
            polish=POLISH_OPTIONS if slots is None else None,  # (only the base solver's answers are polished)
            jit=jit,
            name=f"reach_{self.variables.model.layout.name}{suffix}",
        )
        self.builds += 1
        return solver

    def solver_for(self, environment: Environment) -> tuple[ShapeSolver | None, tuple[int, int] | None]:
        """The solver whose obstacle slots fit ``environment`` (built on first need, without C compilation);
        ``(None, None)`` for an environment with nothing to keep clear of.

        Safe to call from several threads: a layout's solver is built once, and every caller gets it.
        """
        slots = environment_slots(environment)
        if slots is None:
            return None, None
        solver = self._solvers.get(slots)  # (no lock once built: a solve needs no wait on another's build)
        if solver is None:
            with self._lock:
                solver = self._solvers.get(slots)
                if solver is None:
                    t0 = time.perf_counter()
                    solver = self._build(reach_problem(self.robot, self.options, slots), False, slots)
                    self._solvers[slots] = solver
                    log.info("built the reach solver for %s obstacle slots in %.2f s", slots, time.perf_counter() - t0)
        return solver, slots

    def solve_fast(self, z0, params, mu: float = MU_COLD, *, far: bool = False, max_iter: int | None = None):
        """The fast path from ``z0`` with parameters ``params``; a start on a limit (the fast path needs one
        strictly inside) is moved towards :attr:`anchor` first. ``far``: a goal proved out of reach (Newton
        steps, more iterations: the residual stays large). ``max_iter``: instead of the solver's own."""
        fast, anchor = self.fast, self.anchor
        z0 = np.clip(np.asarray(z0, dtype=float), self.variables.lbx, self.variables.ubx)
        kwargs = {"exact": True, "max_iter": FAR_ITERATIONS} if far else {}
        if max_iter is not None:
            kwargs["max_iter"] = max_iter
        outcome = fast.solve(z0, params, mu, **kwargs)
        for inward in INWARD:
            if outcome.status != "Fast_Infeasible_Start":
                break
            outcome = fast.solve(z0 + inward * (anchor - z0), params, MU_COLD, **kwargs)
        return outcome
