"""Trajectories: limits of the tangled setpoints, exact end points, preemption, files, CLI.

Rates are checked with finite differences of the *sampled tangled setpoints*: ``k!`` times
the k-th divided difference (k = 1, 2, 3) over consecutive samples. For a C^2 signal with
piecewise-constant jerk (what Ruckig produces) this is a weighted mean of the true k-th
derivative (the Peano kernel is a non-negative B-spline), so it can never exceed the true
maximum: no slack is needed for sampling. The tolerance only covers Ruckig's own 1e-12
tolerances (relative slack 1e-9) and float round-off of the positions
(``2^k * 16 eps max|c| / h_min^k``).

The geometric reference for the cable setpoints builds every guide disc along every arc
with rotation matrices written here (``Rz(phi) Ry(-kappa u) Rz(-phi)``), puts each cable's
hole at radius d and angle psi (the common no-twist frame), and sums straight chords
between consecutive holes (rigid connectors are straight chords too).
"""

from __future__ import annotations

import json
import logging
import math

import numpy as np
import pytest
import ruckig

import planner
from oracles import arc_lengths, geometric_cable_lengths, random_inside
from planner import InvalidInputError, MotionState, Waypoints
from planner.goals import Goal, load_goals
from planner.safety import limit_violations
from planner.trajectory import (
    MotionLimits,
    PiecewiseCubic,
    TrajectoryError,
    line_limits,
    plan_trajectory,
    profile_pieces,
    rate_violations,
    solve_ruckig,
)
from planner.trajectory import _plan as plan_module
from planner.trajectory import limits_from_robot as limits_from_model
from planner.trajio import csv_columns, read_csv, write_csv, write_npz

ALL_MODELS = planner.available_models()
TENDON_MODELS = [n for n in ALL_MODELS if planner.load_model(n).is_tendon]
EPS = np.finfo(float).eps


@pytest.fixture(scope="module", params=ALL_MODELS)
def model(request):
    return planner.load_model(request.param)


def actuator_map(model):
    return planner.Robot(model).actuators


def by_lengths(model, lengths):
    """Waypoints given as per-section lengths."""
    return Waypoints.from_section_lengths(model, lengths)


def by_configs(model, configs):
    """Waypoints given as configurations."""
    return Waypoints.from_configs(model, configs)


def fd_rates(t, x):
    """k! times the k-th divided differences (k = 1, 2, 3) of samples x (K, D) at times t (K,)."""
    out = []
    dd = x.reshape(t.size, -1)
    for k in (1, 2, 3):
        dd = np.diff(dd, axis=0) / (t[k:] - t[:-k])[:, None]
        out.append(math.factorial(k) * dd)
    return out


def assert_rates_within(t, cables, limits, model):
    bounds = [np.asarray(b).ravel() for b in (limits.velocity, limits.acceleration, limits.jerk)]
    x = np.asarray(cables).reshape(t.size, -1)
    h_min = np.min(np.diff(t))
    delta = 16 * EPS * np.abs(x).max()
    for k, (estimate, bound) in enumerate(zip(fd_rates(t, x), bounds), start=1):
        slack = 1e-9 * bound + 2.0**k * delta / h_min**k
        worst = np.max(np.abs(estimate) - bound - slack)
        assert worst <= 0, f"derivative {k} exceeds its limit by {worst:.3g}"


def assert_valid(model, traj, first, last):
    """Every property a returned trajectory must have."""
    assert limit_violations(model, traj.cable_lengths) == []
    for name in (
        "t",
        "section_lengths",
        "config",
        "cable_lengths",
        "tip_position",
        "section_velocity",
        "section_acceleration",
        "cable_velocity",
        "cable_acceleration",
    ):
        assert np.all(np.isfinite(getattr(traj, name))), name
    K = traj.t.size
    n, N = model.n_sections, model.n_cables
    assert traj.section_lengths.shape == (K, n, N)
    assert traj.cable_lengths.shape == (K, n, N)
    assert traj.config.shape == (K, n, 3)
    assert traj.tip_position.shape == (K, 3)
    assert traj.t[0] == 0.0
    assert traj.t[-1] == traj.duration
    assert np.all(np.diff(traj.t) > 0)
    assert np.allclose(np.diff(traj.t)[:-1], 1.0 / traj.rate_hz, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(traj.section_lengths[0], first)
    np.testing.assert_array_equal(traj.section_lengths[-1], last)
    np.testing.assert_array_equal(traj.cable_lengths, planner.tangle(model, traj.section_lengths))
    np.testing.assert_allclose(traj.tip_position, planner.tip_position(model, traj.config), atol=1e-12)
    # every sample is a constant-curvature shape (a real constraint with more than 3 cables)
    # (1e-6 m: legs through moving states inherit Ruckig's ~1e-8 m end precision; rest-to-rest legs are exact)
    np.testing.assert_allclose(arc_lengths(model, traj.section_lengths), traj.section_lengths, rtol=0, atol=1e-6)
    assert_rates_within(traj.t, traj.cable_lengths, traj.limits, model)


# ---------------------------------------------------------------------------
# The tangle map and the profile evaluation
# ---------------------------------------------------------------------------


def test_tangle_is_affine_and_matches_the_actuator_map(model):
    rng = np.random.default_rng(1)
    amap = actuator_map(model)
    lengths = random_inside(model, rng, 20)
    np.testing.assert_allclose(amap.cables(lengths), planner.tangle(model, lengths), atol=1e-13)
    np.testing.assert_allclose(amap.sections(planner.tangle(model, lengths)), lengths, atol=1e-13)
    if not model.is_tendon:
        np.testing.assert_allclose(amap.matrix, np.eye(amap.matrix.shape[0]), atol=1e-12)
    else:
        assert not np.allclose(amap.matrix, np.eye(amap.matrix.shape[0]))


def test_profile_evaluation_matches_ruckig_at_time():
    """The vectorised sampler reproduces Ruckig's own at_time, brake pre-profiles included."""
    rng = np.random.default_rng(2)
    D = 5
    vmax, amax, jmax = np.full(D, 0.05), np.full(D, 0.25), np.full(D, 2.5)
    for trial in range(20):
        p0, p1 = rng.uniform(0.2, 0.4, D), rng.uniform(0.2, 0.4, D)
        v0 = rng.uniform(-0.08, 0.08, D)  # partly beyond the limit: brake pre-profiles
        a0 = rng.uniform(-0.3, 0.3, D)
        v1 = rng.uniform(-0.03, 0.03, D) if trial % 2 else np.zeros(D)
        traj = solve_ruckig(p0, v0, a0, p1, v1, np.zeros(D), vmax, amax, jmax)
        pieces = profile_pieces(traj, D)
        starts = np.maximum.accumulate(pieces[0], axis=1)
        profile = PiecewiseCubic(starts, *pieces[1:])
        times = np.linspace(0.0, traj.duration * (1 - 1e-12), 301)
        pos, vel, acc = profile.evaluate(times)
        ref = np.array([np.concatenate(traj.at_time(t)) for t in times])
        np.testing.assert_allclose(pos, ref[:, :D], atol=1e-14)
        np.testing.assert_allclose(vel, ref[:, D : 2 * D], atol=1e-14)
        np.testing.assert_allclose(acc, ref[:, 2 * D :], atol=1e-13)


def test_line_limits_make_phase_synchronisation_straight():
    rng = np.random.default_rng(3)
    D = 9
    for _ in range(50):
        p0, p1 = rng.uniform(0.1, 0.8, D), rng.uniform(0.1, 0.8, D)
        p1[rng.integers(D)] = p0[rng.integers(D)]
        lims = [rng.uniform(0.02, 0.1, D), rng.uniform(0.1, 0.5, D), rng.uniform(1, 5, D)]
        z = np.zeros(D)
        traj = solve_ruckig(p0, z, z, p1, z, z, *line_limits(p1 - p0, *lims))
        pts = np.array([traj.at_time(t)[0] for t in np.linspace(0, traj.duration, 40)]) - p0
        u = (p1 - p0) / np.linalg.norm(p1 - p0)
        assert np.abs(pts - np.outer(pts @ u, u)).max() < 1e-13
        for got, lim in zip(
            (np.array([traj.at_time(t)[k] for t in np.linspace(0, traj.duration, 200)]) for k in (1, 2)), lims
        ):
            assert np.all(np.abs(got) <= lim * (1 + 1e-9))


# ---------------------------------------------------------------------------
# Random waypoints on every model
# ---------------------------------------------------------------------------


def test_random_pairs_and_chains_stay_in_limits(model):
    rng = np.random.default_rng(10)
    for count in (2, 2, 2, 3, 5):
        waypoints = random_inside(model, rng, count)
        traj = plan_trajectory(model, by_lengths(model, waypoints))
        assert_valid(model, traj, waypoints[0], waypoints[-1])
        assert traj.retime_factor == 1.0
        assert np.all(traj.rest_at)
        np.testing.assert_allclose(arc_lengths(model, traj.section_lengths), traj.section_lengths, atol=1e-12)
        # every waypoint is passed at rest and exactly
        for w, tw in enumerate(traj.waypoint_times):
            state = traj.state_at(tw)
            np.testing.assert_allclose(state.section_lengths, waypoints[w], atol=1e-12)
            np.testing.assert_allclose(state.cable_velocity, 0.0, atol=1e-12)
        # some actuator runs at its velocity limit on every leg (time-optimal lines)
        assert np.max(np.abs(traj.cable_velocity) / traj.limits.velocity) > 0.5


def test_rest_to_rest_legs_are_straight_in_length_space(model):
    rng = np.random.default_rng(11)
    a, b = random_inside(model, rng, 2)
    traj = plan_trajectory(model, by_lengths(model, [a, b]))
    rel = (traj.section_lengths - a).reshape(traj.t.size, -1)
    u = (b - a).ravel() / np.linalg.norm(b - a)
    assert np.abs(rel - np.outer(rel @ u, u)).max() < 1e-12
    progress = rel @ u
    assert np.all(np.diff(progress) >= -1e-15)


def test_pass_through_chains_stay_in_limits(model):
    rng = np.random.default_rng(12)
    for trial in range(4):
        waypoints = random_inside(model, rng, 5)
        monotone = trial % 2 == 0
        if monotone and model.n_cables == 3:
            waypoints = np.sort(waypoints, axis=0)  # every actuator moves one way
        elif monotone:
            # more than 3 cables: only collinear waypoints keep a pass-through leg on the arcs
            tau = np.array([0.0, 0.2, 0.45, 0.7, 1.0])
            waypoints = waypoints[0] + tau[:, None, None] * (waypoints[1] - waypoints[0])
        rest = plan_trajectory(model, by_lengths(model, waypoints))
        traj = plan_trajectory(model, by_lengths(model, waypoints), pass_through=True)
        assert_valid(model, traj, waypoints[0], waypoints[-1])
        assert traj.rest_at[0] and traj.rest_at[-1]
        if monotone:  # no actuator reverses: every waypoint is passed with speed, and faster
            assert not np.any(traj.rest_at[1:-1])
            assert traj.duration < rest.duration - 0.1


def test_configurations_as_waypoints(model):
    rng = np.random.default_rng(13)
    lengths = random_inside(model, rng, 3)
    configs = np.stack(
        [np.stack([planner.config_from_lengths(s, row[j]) for j, s in enumerate(model.sections)]) for row in lengths]
    )
    traj = plan_trajectory(model, by_configs(model, configs))
    first = np.stack([planner.lengths_from_config(s, configs[0, j]) for j, s in enumerate(model.sections)])
    last = np.stack([planner.lengths_from_config(s, configs[-1, j]) for j, s in enumerate(model.sections)])
    assert_valid(model, traj, first, last)
    np.testing.assert_allclose(traj.config[-1], configs[-1], atol=1e-9)


def test_dwell_holds_still():
    model = planner.load_model("tendon-3s")
    rng = np.random.default_rng(14)
    waypoints = random_inside(model, rng, 3)
    traj = plan_trajectory(model, by_lengths(model, waypoints), dwell=[0.0, 0.4, 0.25], pass_through=True)
    assert_valid(model, traj, waypoints[0], waypoints[-1])
    assert np.all(traj.rest_at)
    t1 = traj.waypoint_times[1]
    hold = (traj.t > t1 + 1e-9) & (traj.t < t1 + 0.4 - 1e-9)
    assert hold.sum() >= 0.4 * traj.rate_hz - 2
    held = traj.section_lengths[hold]
    np.testing.assert_allclose(held, np.broadcast_to(waypoints[1], held.shape), atol=1e-12)
    assert traj.duration == pytest.approx(traj.waypoint_times[-1] + 0.25)


def test_dwell_at_the_start_and_state_at_any_time():
    model = planner.load_model("octarm")
    rng = np.random.default_rng(18)
    waypoints = random_inside(model, rng, 2)
    traj = plan_trajectory(model, by_lengths(model, waypoints), dwell=[0.3, 0.0])
    assert_valid(model, traj, waypoints[0], waypoints[-1])
    assert traj.waypoint_times[0] == 0.0 and traj.waypoint_times[1] == traj.duration
    np.testing.assert_array_equal(traj.cable_velocity[traj.t < 0.3], 0.0)
    for t in rng.uniform(-0.1, traj.duration + 0.1, 20):
        state = traj.state_at(t)
        k = int(np.clip(np.searchsorted(traj.t, t), 1, traj.n_samples - 1))
        # between samples the exact state lies within what the neighbouring samples allow
        lo = np.minimum(traj.section_lengths[k - 1], traj.section_lengths[k]) - 1e-12
        hi = np.maximum(traj.section_lengths[k - 1], traj.section_lengths[k]) + 1e-12
        if 0 < t < traj.duration:
            assert np.all((state.section_lengths >= lo) & (state.section_lengths <= hi))
        np.testing.assert_allclose(state.cable_lengths, planner.tangle(model, state.section_lengths), atol=1e-13)
    np.testing.assert_array_equal(traj.state_at(-1.0).section_lengths, waypoints[0])
    np.testing.assert_array_equal(traj.state_at(1e9).section_lengths, waypoints[-1])
    with pytest.raises(InvalidInputError, match="time"):
        traj.state_at(float("nan"))


def test_a_start_that_cannot_stop_in_time_is_an_outcome():
    model = planner.load_model("paper-section")
    here = np.array([[0.349, 0.30, 0.30]])
    goal = np.array([[0.30, 0.30, 0.30]])
    with pytest.raises(TrajectoryError, match="too fast to stop") as info:
        plan_trajectory(model, by_lengths(model, [goal]), start=MotionState(here, [[0.09, 0.0, 0.0]], np.zeros((1, 3))))
    assert info.value.status == "limits"


def test_rate_and_single_point():
    model = planner.load_model("paper-section")
    a = model.straight_config()
    traj = plan_trajectory(model, by_configs(model, [a]), rate_hz=1000)
    assert traj.t.tolist() == [0.0] and traj.duration == 0.0
    b = a.copy()
    b[0, 1] = 2.0
    fast = plan_trajectory(model, by_configs(model, [a, b]), rate_hz=1000)
    slow = plan_trajectory(model, by_configs(model, [a, b]), rate_hz=100)
    assert fast.duration == slow.duration
    assert fast.n_samples > 9 * slow.n_samples


# ---------------------------------------------------------------------------
# Tangled limits and overrides
# ---------------------------------------------------------------------------


def test_tangled_rates_are_what_is_limited():
    """A tendon robot's section-length rates may exceed the actuator limits; the cable rates may not.

    Bending the proximal section while the distal cables hold still: the distal section's own
    lengths must then change as fast as the proximal cables move through it.
    """
    model = planner.load_model("air-octor")
    a = np.full((2, 3), 0.385)
    b = a.copy()
    row = actuator_map(model).matrix[3, :3]  # how distal cable 1 runs through the proximal section
    b[0] = a[0] + 0.02 * np.sign(row)
    b[1] = a[1] - (planner.tangle(model, b)[1] - planner.tangle(model, a)[1])  # distal cables do not move
    assert limit_violations(model, planner.tangle(model, b)) == []
    traj = plan_trajectory(model, by_lengths(model, [a, b]))
    assert_valid(model, traj, a, b)
    np.testing.assert_allclose(traj.cable_lengths[:, 1], np.broadcast_to(traj.cable_lengths[0, 1], (traj.t.size, 3)))
    vmax = traj.limits.velocity
    assert np.max(np.abs(traj.cable_velocity) / vmax) == pytest.approx(1.0, abs=1e-9)
    assert np.max(np.abs(traj.section_velocity[:, 1]) / vmax[1]) > 1.1


def test_limits_override_tightens():
    model = planner.load_model("air-octor")
    rng = np.random.default_rng(16)
    a, b = random_inside(model, rng, 2)
    base = plan_trajectory(model, by_lengths(model, [a, b]))
    slow = MotionLimits(velocity=0.02, acceleration=[0.1, 0.2], jerk=limits_from_model(model).jerk * 0.5)
    traj = plan_trajectory(model, by_lengths(model, [a, b]), limits=slow)
    assert traj.duration > base.duration
    assert_valid(model, traj, a, b)
    np.testing.assert_array_equal(traj.limits.velocity, np.full((2, 3), 0.02))
    np.testing.assert_array_equal(traj.limits.acceleration, [[0.1] * 3, [0.2] * 3])
    with pytest.raises(InvalidInputError, match="may only tighten"):
        plan_trajectory(model, by_lengths(model, [a, b]), limits=MotionLimits(1.0, 0.1, 1.0))
    with pytest.raises(InvalidInputError, match="per-section"):
        plan_trajectory(model, by_lengths(model, [a, b]), limits=MotionLimits([0.01, 0.01, 0.01], 0.1, 1.0))


def test_rate_violations_detects_too_fast_setpoints():
    model = planner.load_model("tendon-4c")
    rng = np.random.default_rng(17)
    a, b = random_inside(model, rng, 2)
    traj = plan_trajectory(model, by_lengths(model, [a, b]))
    assert rate_violations(traj.t, traj.cable_lengths, traj.limits, model) == []
    problems = rate_violations(traj.t * 0.9, traj.cable_lengths, traj.limits, model)
    assert problems and "exceeds limit" in problems[0]


def test_retiming_path(monkeypatch):
    """Should the sampled check ever fail, the plan is repeated with time-stretched limits."""
    model = planner.load_model("tendon-3s")
    rng = np.random.default_rng(19)
    waypoints = random_inside(model, rng, 3)
    calls = []
    real = plan_module.rate_violations

    def flaky(*args):
        calls.append(1)
        return ["pretend violation"] if len(calls) <= 2 else real(*args)

    base = plan_trajectory(model, by_lengths(model, waypoints), pass_through=True)
    monkeypatch.setattr(plan_module, "rate_violations", flaky)
    traj = plan_trajectory(model, by_lengths(model, waypoints), pass_through=True)
    assert traj.retime_factor == pytest.approx(0.97**2)
    assert traj.duration > base.duration
    assert_valid(model, traj, waypoints[0], waypoints[-1])
    monkeypatch.setattr(plan_module, "rate_violations", lambda *args: ["always"])
    with pytest.raises(TrajectoryError, match="always") as info:
        plan_trajectory(model, by_lengths(model, waypoints))
    assert info.value.status == "rates"


# ---------------------------------------------------------------------------
# Preemption: starting from a moving state
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["paper-section", "tendon-3s", "air-octor", "tendon-4c"])
def test_preemption_continues_smoothly(name):
    model = planner.load_model(name)
    rng = np.random.default_rng(20)
    for _ in range(5):
        a, b, c = random_inside(model, rng, 3)
        first = plan_trajectory(model, by_lengths(model, [a, b]))
        k = int(rng.integers(1, first.n_samples - 1))
        v = first.section_velocity[k]
        acc = first.section_acceleration[k]
        second = plan_trajectory(model, by_lengths(model, [c]), start=MotionState(first.section_lengths[k], v, acc))
        assert_valid(model, second, first.section_lengths[k], c)
        np.testing.assert_array_equal(second.section_velocity[0], v)
        np.testing.assert_array_equal(second.section_acceleration[0], acc)
        # the exact state at sample k equals the sampled one
        state = first.state_at(first.t[k])
        np.testing.assert_allclose(state.section_lengths, first.section_lengths[k], atol=1e-13)
        np.testing.assert_allclose(state.section_velocity, v, atol=1e-13)
        # the spliced stream (old samples up to k, then the new trajectory) is within the rate limits
        t = np.concatenate([first.t[: k + 1], first.t[k] + second.t[1:]])
        cables = np.concatenate([first.cable_lengths[: k + 1], second.cable_lengths[1:]])
        assert_rates_within(t, cables, first.limits, model)
        # and the first new sample continues the old motion: x1 = x0 + v h + a h^2/2 + O(j h^3)
        h = second.t[1]
        c0, v0, a0 = second.cable_lengths[0], second.cable_velocity[0], second.cable_acceleration[0]
        jmax = second.limits.jerk
        assert np.all(np.abs(second.cable_lengths[1] - (c0 + v0 * h + 0.5 * a0 * h * h)) <= jmax * h**3 / 6 + 1e-15)


@pytest.mark.slow
def test_moving_starts_either_stay_in_limits_or_report(caplog):
    """Random moving starts: inside every limit, or a TrajectoryError('limits'); braking first is exercised."""
    model = planner.load_model("tendon-3s")
    amap = actuator_map(model)
    limits = limits_from_model(model)
    rng = np.random.default_rng(21)
    outcomes = {"ok": 0, "limits": 0}
    with caplog.at_level(logging.INFO, logger="planner.trajectory"):
        for _ in range(120):
            a, c = random_inside(model, rng, 2)
            v = amap.section_rates(rng.uniform(-1, 1, a.shape) * limits.velocity)
            acc = amap.section_rates(rng.uniform(-0.5, 0.5, a.shape) * limits.acceleration)
            try:
                traj = plan_trajectory(model, by_lengths(model, [c]), start=MotionState(a, v, acc))
            except TrajectoryError as exc:
                assert exc.status == "limits"
                assert "too fast to stop" in str(exc)
                outcomes["limits"] += 1
                continue
            except InvalidInputError as exc:
                assert "beyond the limit" in str(exc)
                continue
            assert_valid(model, traj, a, c)
            outcomes["ok"] += 1
    assert outcomes["ok"] > 50
    assert any("fixing legs" in r.getMessage() for r in caplog.records), "the brake-first fix never ran"


def test_moving_start_with_a_single_waypoint_returns_to_it():
    model = planner.load_model("paper-section")
    rng = np.random.default_rng(22)
    a, b = random_inside(model, rng, 2)
    first = plan_trajectory(model, by_lengths(model, [a, b]))
    k = first.n_samples // 3
    here = first.section_lengths[k]
    traj = plan_trajectory(
        model,
        by_lengths(model, [here]),
        start=MotionState(here, first.section_velocity[k], first.section_acceleration[k]),
    )
    assert traj.duration > 0
    assert_valid(model, traj, here, here)


# ---------------------------------------------------------------------------
# Independent geometric cable paths
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", TENDON_MODELS)
def test_cable_setpoints_equal_geometric_paths(name):
    model = planner.load_model(name)
    assert len({s.radius for s in model.sections}) == 1  # connector chords are axial only then
    rng = np.random.default_rng(30)
    waypoints = random_inside(model, rng, 3)
    traj = plan_trajectory(model, by_lengths(model, waypoints), pass_through=True)
    for k in np.linspace(0, traj.n_samples - 1, 15).round().astype(int):
        np.testing.assert_allclose(
            traj.cable_lengths[k], geometric_cable_lengths(model, traj.config[k])[0], rtol=0, atol=1e-12
        )


# ---------------------------------------------------------------------------
# Bad input
# ---------------------------------------------------------------------------


def test_bad_input_raises_invalid_input_error():
    model = planner.load_model("tendon-3s")
    a = model.straight_config()
    b = a.copy()
    b[:, 1] = 1.0
    lengths = np.stack([planner.lengths_from_config(s, a[j]) for j, s in enumerate(model.sections)])
    waypoint_cases = [
        (lambda: by_configs(model, np.zeros((2, 3, 4))), "waypoints"),
        (lambda: by_configs(model, [[a[0]]]), "waypoints"),
        (lambda: by_configs(model, [a, np.full_like(a, np.nan)]), "finite"),
        (lambda: by_configs(model, [a, b * [10, 1, 1]]), r"waypoints\[1\]: outside"),
        (lambda: by_lengths(model, [lengths, lengths * 2]), "outside"),
        (lambda: by_lengths(model, np.zeros((3, 3))), "> 0"),
    ]
    for make, pattern in waypoint_cases:
        with pytest.raises(InvalidInputError, match=pattern):
            make()
    wp = by_configs(model, [a, b])
    zero = np.zeros((3, 3))
    cases = [
        (dict(rate_hz=0.0), "rate_hz"),
        (dict(rate_hz=True), "rate_hz"),
        (dict(dwell=[0.1]), "dwell"),
        (dict(dwell=[0.0, -1.0]), "dwell"),
        (dict(start=a), "start: expected a planner.MotionState"),
        (dict(start=MotionState.at_rest(lengths[:2])), "start"),
        (dict(start=MotionState(lengths, np.full((3, 3), 0.5), zero)), "start.section_velocity"),
        (dict(start=MotionState(lengths, zero, np.full((3, 3), 10.0))), "start.section_acceleration"),
        (dict(limits="fast"), "limits"),
        (dict(pass_through=1), "pass_through"),
    ]
    for kwargs, pattern in cases:
        with pytest.raises(InvalidInputError, match=pattern):
            plan_trajectory(model, wp, **kwargs)
    with pytest.raises(InvalidInputError, match=r"start\.section_velocity"):
        MotionState(lengths, np.zeros((3, 2)), zero)
    # accelerating at the velocity limit: cannot be continued with finite jerk
    v = np.zeros((3, 3))
    v[0, 0] = 0.0499
    acc = np.zeros((3, 3))
    acc[0, 0] = 0.2
    amap = actuator_map(model)
    with pytest.raises(InvalidInputError, match="velocity reaches"):
        plan_trajectory(model, wp, start=MotionState(lengths, amap.section_rates(v), amap.section_rates(acc)))
    with pytest.raises(InvalidInputError, match=r"limits\.velocity"):
        MotionLimits(velocity=-1.0, acceleration=1.0, jerk=1.0)
    with pytest.raises(InvalidInputError, match="robot"):
        plan_trajectory("tendon-3s", wp)
    with pytest.raises(InvalidInputError, match="built for robot 'tendon-3s', not 'air-octor'"):
        plan_trajectory(planner.load_model("air-octor"), wp)


def test_bare_arrays_are_never_read_as_waypoints():
    """Three cables per section: lengths and configurations have the same shape; nothing is guessed."""
    model = planner.load_model("air-octor")
    lengths = random_inside(model, np.random.default_rng(42), 2)
    assert lengths.shape[1:] == (model.n_sections, 3)  # the shape a configuration has too
    for bare in (lengths, lengths.tolist(), model.straight_config()):
        with pytest.raises(InvalidInputError, match=r"Waypoints\.from_configs.*Waypoints\.from_section_lengths"):
            plan_trajectory(model, bare)
    # said what they are, they mean what they are
    traj = plan_trajectory(model, by_lengths(model, lengths))
    np.testing.assert_array_equal(traj.section_lengths[-1], lengths[-1])
    # the same numbers read as (s, kappa, phi) are a feasible shape too, with its tip somewhere else entirely:
    # exactly the silent wrong result that typed waypoints rule out
    misread = plan_trajectory(model, by_configs(model, lengths))
    assert np.linalg.norm(misread.tip_position[-1] - traj.tip_position[-1]) > 0.05


def test_four_cable_lengths_must_be_arcs():
    model = planner.load_model("tendon-4c")
    rng = np.random.default_rng(41)
    a, b = random_inside(model, rng, 2)
    bad = b.copy()
    bad[0] += [1e-4, -1e-4, 1e-4, -1e-4]  # l1 + l3 != l2 + l4
    with pytest.raises(InvalidInputError, match=r"waypoints\[1\]: .*constant-curvature arc"):
        by_lengths(model, [a, bad])
    with pytest.raises(InvalidInputError, match=r"start\.section_velocity"):
        plan_trajectory(
            model,
            by_lengths(model, [b]),
            start=MotionState(a, np.full((2, 4), 1e-3) * [1, -1, 1, -1], np.zeros((2, 4))),
        )
    # pass-through legs that would leave the arcs fall back to rest points
    chain = random_inside(model, rng, 4)
    traj = plan_trajectory(model, by_lengths(model, chain), pass_through=True)
    assert_valid(model, traj, chain[0], chain[-1])


# ---------------------------------------------------------------------------
# Files
# ---------------------------------------------------------------------------


def test_csv_round_trip(tmp_path, model):
    rng = np.random.default_rng(50)
    waypoints = random_inside(model, rng, 3)
    traj = plan_trajectory(model, by_lengths(model, waypoints), rate_hz=200)
    path = write_csv(tmp_path / "traj.csv", model, traj)
    header = path.read_text().splitlines()[0].split(",")
    assert header == csv_columns(model)
    assert header[0] == "t [s]" and header[-1] == "tip.z [m]"
    assert all(col.endswith("]") for col in header)
    assert len(header) == 2 + 3 * model.n_sections + 2 * model.n_sections * model.n_cables + 3
    assert header[1] == "goal [number]"
    table = read_csv(path, model)
    for name in ("t", "config", "section_lengths", "cable_lengths", "tip_position"):
        np.testing.assert_array_equal(getattr(table, name), getattr(traj, name))
    # shortest round-trip numbers: no field has more digits than it needs
    for line in path.read_text().splitlines()[1:50]:
        fields = line.split(",")
        assert fields[1] == str(int(fields[1]))  # the goal number is an integer
        for field in fields[:1] + fields[2:]:
            assert repr(float(field)) == field, field
    # the goal column: 1 up to and at the first waypoint's arrival, then the waypoint being approached
    for w, arrival in enumerate(traj.waypoint_times):
        k = int(np.searchsorted(traj.t, arrival, side="right")) - 1  # the last sample not after the arrival
        assert table.goal[k] == w + 1, (w, k)
        if k + 1 < traj.n_samples and w + 1 < len(waypoints):
            assert table.goal[k + 1] == w + 2  # no dwell: right after it, on the way to the next
    assert table.goal[0] == 1 and table.goal[-1] == len(waypoints) and np.all(np.diff(table.goal) >= 0)
    other = next(planner.load_model(m) for m in ALL_MODELS if m != model.name)
    if csv_columns(other) != csv_columns(model):
        with pytest.raises(InvalidInputError, match="header"):
            read_csv(path, other)
    with pytest.raises(InvalidInputError, match="planned for"):
        write_csv(tmp_path / "x.csv", other, traj)


def test_npz_holds_every_array(tmp_path):
    model = planner.load_model("air-octor")
    rng = np.random.default_rng(51)
    traj = plan_trajectory(model, by_lengths(model, random_inside(model, rng, 2)))
    path = write_npz(tmp_path / "traj.npz", model, traj)
    with np.load(path) as data:
        np.testing.assert_array_equal(data["cable_lengths"], traj.cable_lengths)
        np.testing.assert_array_equal(data["section_velocity"], traj.section_velocity)
        np.testing.assert_array_equal(data["limits_jerk"], traj.limits.jerk)
        assert str(data["model"]) == "air-octor"
        assert float(data["duration"]) == traj.duration


# ---------------------------------------------------------------------------
# Goals files and the CLI
# ---------------------------------------------------------------------------


GOALS = """
description = "test"
model = "tendon-3s"

[[goals]]
name = "a"
position = [-0.10, 0.13, 0.60]
dwell = 0.1

[[goals]]
position = [0.0, 0.0, 0.62]
"""

UNREACHABLE = """
[[goals]]
position = [-0.10, 0.13, 0.60]

[[goals]]
name = "far away"
position = [1.5, 0.0, 0.2]
"""


def test_load_goals(tmp_path):
    path = tmp_path / "goals.toml"
    path.write_text(GOALS)
    goals = load_goals(path)
    assert goals.model == "tendon-3s"
    assert [g.label(i) for i, g in enumerate(goals.goals)] == ["a", "goal 2"]
    assert goals.goals[0] == Goal(planner.TipGoal((-0.10, 0.13, 0.60)), dwell=0.1, name="a")
    path.write_text("[[goals]]\nposition = [0, 0, 1]\ndirection = [0, 0, 2]\n")
    assert load_goals(path).goals[0].target.direction == (0.0, 0.0, 1.0)


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("", "goals: missing"),
        ("goals = []", "goals: must be"),
        ("[[goals]]\ndwell = 1", r"goals\[0\]\.position: missing"),
        ("[[goals]]\nposition = [0, 0]", r"goals\[0\]\.position: must be an array of 3"),
        ("[[goals]]\nposition = [0, 0, 'a']", r"goals\[0\]\.position"),
        ("[[goals]]\nposition = [0, 0, inf]", r"goals\[0\]\.position: every component must be finite"),
        ("[[goals]]\nposition = [0, 0, 1]\ndirection = [0, 0, 0]", r"goals\[0\]\.direction: must be a non-zero"),
        ("[[goals]]\nposition = [0, 0, 1]\ndwell = -1", r"goals\[0\]\.dwell"),
        ("[[goals]]\nposition = [0, 0, 1]\nkind = 'grasp'", r"goals\[0\]\.kind: 'grasp' goals are not waypoints"),
        ("[[goals]]\nposition = [0, 0, 1]\nkind = 'wave'", r"goals\[0\]\.kind: must be one of"),
        ("[[goals]]\nposition = [0, 0, 1]\nspeed = 1", r"goals\[0\]\.speed: unknown key"),
        ("speed = 1\n[[goals]]\nposition = [0, 0, 1]", "speed: unknown key"),
        ("[[goals]\nposition = [0, 0, 1]", "not valid TOML"),
    ],
)
def test_bad_goals_files_name_file_and_field(tmp_path, text, field):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InvalidInputError, match=field) as info:
        load_goals(path)
    assert str(path) in str(info.value)


def test_goals_for_another_model_are_refused(tmp_path):
    path = tmp_path / "goals.toml"
    path.write_text(GOALS)
    with pytest.raises(InvalidInputError, match="not 'air-octor'"):
        load_goals(path).goals_for(planner.load_robot("air-octor"))
    assert len(load_goals(path).goals_for(planner.load_robot("tendon-3s"))) == 2


def _own_model(folder):
    """A user's own robot, ``snake3``, in ``folder/snake3.toml`` (the tendon-3s trunk under another name)."""
    text = planner.modelfile.resolve_model_path("tendon-3s").read_text()
    path = folder / "snake3.toml"
    path.write_text(text.replace('name = "tendon-3s"', 'name = "snake3"', 1))
    return path


def test_a_goals_file_names_a_model_file_relative_to_its_own_directory(tmp_path):
    (tmp_path / "robots").mkdir()
    model_path = _own_model(tmp_path / "robots")
    (tmp_path / "goals").mkdir()
    path = tmp_path / "goals" / "goals.toml"
    path.write_text(GOALS.replace('model = "tendon-3s"', 'model = "../robots/snake3.toml"'))
    goals = load_goals(path)
    assert goals.model == "../robots/snake3.toml"
    assert goals.model_file.resolve() == model_path.resolve()
    assert goals.model_ref == str(tmp_path / "goals" / "../robots/snake3.toml")
    robot = planner.load_robot(goals.model_ref)
    assert robot.name == "snake3"
    assert len(goals.goals_for(robot)) == 2
    assert len(goals.goals_for(planner.load_robot(str(model_path)))) == 2  # the same file by another path
    with pytest.raises(InvalidInputError) as info:
        goals.goals_for(planner.load_robot("tendon-3s"))
    assert str(info.value) == (
        f"{path}: model: the goals are for model 'snake3' (the model file {goals.model_ref}), not 'tendon-3s'"
    )
    path.write_text(GOALS.replace('model = "tendon-3s"', f"model = '{model_path}'"))  # absolute
    assert load_goals(path).model_file == model_path


def test_a_goals_file_naming_no_model_says_what_a_model_can_be(tmp_path):
    _own_model(tmp_path)
    path = tmp_path / "goals.toml"
    path.write_text(GOALS.replace('model = "tendon-3s"', 'model = "snake3"'))
    with pytest.raises(InvalidInputError) as info:
        load_goals(path)
    shipped = ", ".join(planner.available_models())
    assert str(info.value) == (
        f"{path}: model: 'snake3' is neither a shipped model ({shipped}) nor a model file (no file "
        f"{tmp_path / 'snake3'}) (did you mean 'snake3.toml'?); name a shipped model, or a model file by its path "
        "(relative to the goals file's directory, or absolute)"
    )
    path.write_text(GOALS.replace('model = "tendon-3s"', 'model = "robots/snake4.toml"'))
    with pytest.raises(InvalidInputError) as info:
        load_goals(path)
    assert str(info.value) == (
        f"{path}: model: 'robots/snake4.toml' is neither a shipped model ({shipped}) nor a model file (no file "
        f"{tmp_path / 'robots' / 'snake4.toml'}); name a shipped model, or a model file by its path "
        "(relative to the goals file's directory, or absolute)"
    )


def test_a_shipped_name_in_a_goals_file_is_the_shipped_model_even_beside_a_file_of_that_name(tmp_path):
    (tmp_path / "tendon-3s").write_text("not a model")
    path = tmp_path / "goals.toml"
    path.write_text(GOALS)
    goals = load_goals(path)
    assert goals.model_file is None and goals.model_ref == "tendon-3s"


@pytest.mark.slow
def test_cli_trajectory_plans_for_the_model_file_the_goals_file_names(tmp_path, capsys, monkeypatch):
    from service.cli.main import main

    _own_model(tmp_path)
    goals = tmp_path / "goals.toml"
    goals.write_text(GOALS.replace('model = "tendon-3s"', 'model = "snake3.toml"'))
    monkeypatch.chdir(tmp_path.parent)  # the model file is found beside the goals file, not in the working directory
    csv_path = tmp_path / "traj.csv"
    rc = main(["trajectory", "--goals", str(goals), "--rate", "250", "-o", str(csv_path)])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert out.splitlines()[0] == "model snake3: all 2 goals reached"
    table = read_csv(csv_path, planner.load_model(str(tmp_path / "snake3.toml")))
    np.testing.assert_allclose(table.tip_position[-1], [0.0, 0.0, 0.62], atol=2e-4)
    goals.write_text(GOALS.replace('model = "tendon-3s"', 'model = "snake3"'))
    rc = main(["trajectory", "--goals", str(goals), "-o", str(tmp_path / "other.csv")])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith(f"continuum trajectory: error: {goals}: model: 'snake3' is neither a shipped model (")
    assert not (tmp_path / "other.csv").exists()


@pytest.mark.slow
def test_cli_trajectory_writes_csv_and_png(tmp_path, capsys):
    from service.cli.main import main

    model = planner.load_model("tendon-3s")
    goals = tmp_path / "goals.toml"
    goals.write_text(GOALS)
    csv_path, png_path, npz_path = tmp_path / "traj.csv", tmp_path / "traj.png", tmp_path / "traj.npz"
    argv = ["trajectory", "--model", "tendon-3s", "--goals", str(goals), "--rate", "250", "-o", str(csv_path)]
    rc = main([*argv, "--plot", str(png_path), "--npz", str(npz_path)])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "all 2 goals reached" in out
    assert png_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = read_csv(csv_path, model)
    assert limit_violations(model, table.cable_lengths) == []
    assert np.diff(table.t)[0] == pytest.approx(1 / 250)
    np.testing.assert_allclose(table.tip_position[-1], [0.0, 0.0, 0.62], atol=2e-4)
    with np.load(npz_path) as data:
        np.testing.assert_array_equal(data["cable_lengths"], table.cable_lengths)


@pytest.mark.slow
def test_cli_unreachable_goal_writes_nothing(tmp_path, capsys):
    from service.cli.main import main

    goals = tmp_path / "goals.toml"
    goals.write_text(UNREACHABLE)
    csv_path = tmp_path / "traj.csv"
    argv = ["trajectory", "--model", "tendon-3s", "--goals", str(goals), "-o", str(csv_path)]
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 1
    assert "far away" in err and "unreachable" in err and "nothing written" in err
    assert not csv_path.exists()
    assert list(tmp_path.iterdir()) == [goals]
    rc = main([*argv, "--allow-partial"])
    assert rc == 0
    table = read_csv(csv_path, planner.load_model("tendon-3s"))
    np.testing.assert_allclose(table.tip_position[-1], [-0.10, 0.13, 0.60], atol=2e-4)


def test_cli_bad_goals_file_exits_2(tmp_path, capsys):
    from service.cli.main import main

    goals = tmp_path / "goals.toml"
    goals.write_text("[[goals]]\nposition = [0, 0]\n")
    rc = main(["trajectory", "--model", "tendon-3s", "--goals", str(goals), "-o", str(tmp_path / "t.csv")])
    assert rc == 2
    assert "goals[0].position" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("name", ["air-octor", "tendon-3s"])
def test_shipped_examples_are_reachable(name):
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "examples" / f"{name}-goals.toml"
    model = planner.load_robot(name)
    plan = planner.plan_motion(model, None, load_goals(path).goals_for(model), rate_hz=100)
    assert plan.status == "solved", plan.message
    assert limit_violations(model, plan.trajectory.cable_lengths) == []


def test_ruckig_is_the_community_edition():
    """The design relies on chaining segments: intermediate waypoints are not available."""
    assert ruckig.Ruckig(3).max_number_of_waypoints == 0


def test_ruckig_is_the_pinned_minor_version():
    """The vectorised sampler reads Ruckig's internal profile layout (profiles[0][d].brake, .t, .p, ...):
    the dependency is pinned to the minor version it was checked against, and this fails loudly when a
    different one is installed (then rerun test_profile_evaluation_matches_ruckig_at_time and re-pin)."""
    from importlib.metadata import version

    major, minor = (int(x) for x in version("ruckig").split(".")[:2])
    assert (major, minor) == (0, 19), f"ruckig {version('ruckig')} installed; the profile layout is checked for 0.19"
    prof = solve_ruckig(*(np.zeros(2),) * 3, np.ones(2), *(np.zeros(2),) * 2, *(np.ones(2),) * 3).profiles[0][0]
    for name in ("t", "p", "v", "a", "j"):
        assert len(getattr(prof, name)) in (7, 8), name
    assert hasattr(prof.brake, "duration") and len(prof.brake.t) == 2


def test_cli_trajectory_checks_its_output_paths_before_planning(tmp_path, capsys):
    from service.cli.main import main

    goals = tmp_path / "goals.toml"
    goals.write_text(GOALS)
    for bad in (["-o", str(tmp_path / "missing" / "r.csv")], ["-o", str(tmp_path / "r.csv"), "--plot", str(tmp_path)]):
        rc = main(["trajectory", "--goals", str(goals), *bad])
        err = capsys.readouterr().err
        assert rc == 2 and len(err.strip().splitlines()) == 1, err
        assert "output:" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["goals.toml"]  # nothing written


@pytest.mark.slow
def test_cli_trajectory_uses_the_goals_files_model_and_refuses_another(tmp_path, capsys):
    from service.cli.main import main

    goals = tmp_path / "goals.toml"
    goals.write_text(GOALS)  # model = "tendon-3s"
    rc = main(["trajectory", "--goals", str(goals), "-o", str(tmp_path / "a.csv"), "--json"])
    assert rc == 0
    assert json.loads(capsys.readouterr().out)["model"] == "tendon-3s"
    rc = main(["trajectory", "--model", "air-octor", "--goals", str(goals), "-o", str(tmp_path / "b.csv")])
    assert rc == 2 and "the goals are for model 'tendon-3s', not 'air-octor'" in capsys.readouterr().err


@pytest.mark.slow
def test_cli_pass_through_on_dwelling_goals_says_it_does_nothing(tmp_path, capsys):
    from service.cli.main import main

    goals = tmp_path / "goals.toml"
    goals.write_text(GOALS)  # the first goal dwells, the second is the last
    rc = main(["trajectory", "--goals", str(goals), "-o", str(tmp_path / "a.csv"), "--pass-through"])
    assert rc == 0
    assert "--pass-through does nothing here" in capsys.readouterr().err
