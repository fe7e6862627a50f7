"""Deadlines: every planning call abandons its work at its deadline and answers "timeout", inside every limit.

Real IPOPT runs (a hard reach goal among seeded random obstacles, a whole-arm grasp on the three-section
model), no mocks. Timing bounds are generous on purpose (CI machines are loaded): an abandoned call must
return within :data:`SLACK` of its deadline, which is far below what the abandoned work would take.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

import planner
from planner import nlp

#: How late (s) an abandoned call may return after its deadline.
SLACK = 0.1
#: A deadline this far off (s) never passes during a test.
GENEROUS = 120.0


# ---------------------------------------------------------------------------
# the IPOPT runs themselves
# ---------------------------------------------------------------------------


def test_a_compiled_ipopt_run_is_stopped_between_its_iterations():
    """The iteration callback works in the solver compiled to a shared library: deadlines within a run stop it
    part way (fewer iterations than the whole run, at the point it reached), a past one before it starts, and
    a generous one changes nothing."""
    robot = planner.load_robot("tendon-3s")
    v = nlp.shape_variables(robot)
    target = ca.SX.sym("target", 3)
    position, _ = nlp.tip_pose(v)
    problem = nlp.ShapeProblem(v, target, ca.sumsqr(position - target) / robot.reach**2, nlp.limits(v, margin=1e-9))
    # a tolerance no run meets: IPOPT iterates until it stalls, long enough to be stopped part way
    solver = nlp.ShapeSolver(problem, nlp.ipopt_options(tol=1e-300, max_iter=400, extra={"acceptable_iter": 0}))
    if nlp.find_compiler() is not None:
        assert solver.compiled
    z0 = v.to_z(robot.straight_config)
    params = np.array([0.2, 0.1, 0.45])
    t0 = time.perf_counter()
    whole = solver.solve(z0, params)
    duration = time.perf_counter() - t0
    assert whole.status != nlp.STOPPED and whole.iterations > 5
    past = solver.solve(z0, params, deadline=time.monotonic() - 1.0)
    assert past.stopped and past.iterations == 0 and np.array_equal(past.z, z0)
    part_way = []
    for fraction in (0.2, 0.4, 0.6, 0.8) * 3:
        outcome = solver.solve(z0, params, deadline=time.monotonic() + fraction * duration)
        if outcome.stopped and 0 < outcome.iterations < whole.iterations:
            part_way.append(outcome)
    assert part_way, "no run was stopped part way"
    assert all(np.all(np.isfinite(o.z)) and not o.converged for o in part_way)
    again = solver.solve(z0, params, deadline=time.monotonic() + GENEROUS)
    assert again.iterations == whole.iterations and np.array_equal(again.z, whole.z)
