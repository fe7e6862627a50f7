"""Per-tick tracking (planner.Tracker): jerk-limited from any state, inside every box, onto moving targets.

Oracles: finite differences of the stream for the rates, an offline Ruckig solve for the arrival time,
the independent feasibility judge of tests/oracles.py for the boxes, closed-form motion for moving targets.
"""

from __future__ import annotations

import numpy as np
import pytest
import ruckig

import planner
from oracles import feasible_mask, sample_configs
from planner.robot import as_robot

MODELS = ["tendon-3s", "octarm", "air-octor", "tendon-4c"]
RATE = 500.0


def _robot(name):
    return as_robot(planner.load_robot(name))


def _lengths(robot, configs):
    return planner.section_lengths_from_configs(robot, configs)


def _rates_within(robot, cables, rate=RATE, slack=1e-6):
    """Finite-difference velocity, acceleration and jerk of a stream (K, n, N) over the robot's limits."""
    vmax, amax, jmax = planner.limits_from_robot(robot).flat(robot)
    x = cables.reshape(len(cables), -1)
    worst = []
    for _k, limit in enumerate((vmax, amax, jmax), start=1):
        x = np.diff(x, axis=0) * rate
        worst.append(float(np.max(np.abs(x) / limit)) if len(x) else 0.0)
    assert max(worst) <= 1.0 + slack, f"rates over the limits: v {worst[0]:.4f} a {worst[1]:.4f} j {worst[2]:.4f}"
    return worst


def _inside(robot, cables):
    assert planner.limit_violations(robot, cables) == []
    configs = planner.configs_from_section_lengths(robot, planner.untangle(robot, cables))
    # (a trunk sliding along a boundary is on it to rounding: the gate's 1e-9 m)
    assert feasible_mask(robot.model, configs, tolerance=1e-9).all()


@pytest.mark.slow
@pytest.mark.parametrize("name", MODELS)
def test_random_targets_switched_at_random_ticks_keep_every_limit(name):
    """Adversarial target streams: a new shape every 1 to 400 ticks, some moving with random velocities; every
    sample inside every box (and on its arcs), every finite-difference rate within its limit."""
    robot = _robot(name)
    coords = planner.TrackingCoordinates.of(robot)
    rng = np.random.default_rng(7)
    shapes = _lengths(robot, sample_configs(robot.model, rng, 30))
    tracker = planner.Tracker(coords, planner.MotionState.at_rest(shapes[0]), rate_hz=RATE)
    vmax = planner.limits_from_robot(robot).velocity
    stream, statuses = [], set()
    while len(stream) < 6000:
        lengths = shapes[rng.integers(len(shapes))]
        velocity = None
        if rng.random() < 0.4:
            velocity = rng.normal(size=lengths.shape) * vmax * rng.uniform(0.1, 2.0)
        target = planner.TrackTarget.from_section_lengths(coords, lengths, velocity)
        for _ in range(int(rng.integers(1, 400))):
            step = tracker.step(target)
            stream.append(step.cable_lengths)
            statuses.add(step.status)
    stream = np.array(stream)
    _inside(robot, stream)
    _rates_within(robot, stream)
    assert planner.TrackStatus.TRACKING in statuses


@pytest.mark.parametrize("name", ["tendon-3s", "air-octor"])
def test_a_fixed_target_is_reached_at_rest_in_ruckig_time(name):
    """From rest to a shape: exactly there, at rest, after as many ticks as an offline Ruckig solve takes (in the
    tracker's limits, phase-synchronised: a straight line)."""
    robot = _robot(name)
    coords = planner.TrackingCoordinates.of(robot)
    rng = np.random.default_rng(3)
    a, b = _lengths(robot, sample_configs(robot.model, rng, 2))
    tracker = planner.Tracker(coords, planner.MotionState.at_rest(a), rate_hz=RATE)
    target = planner.TrackTarget.from_section_lengths(coords, b)
    D = robot.n_sections * robot.n_cables
    inp = ruckig.InputParameter(D)
    inp.current_position = planner.tangle(robot, a).ravel()
    inp.target_position = planner.tangle(robot, b).ravel()
    _, inp.max_acceleration, inp.max_jerk = planner.limits_from_robot(robot).flat(robot)
    inp.max_velocity = coords.tracking_velocity
    inp.synchronization = ruckig.Synchronization.Phase
    offline = ruckig.Trajectory(D)
    ruckig.Ruckig(D).calculate(inp, offline)
    ticks = 0
    while tracker.step(target).status != planner.TrackStatus.ARRIVED:
        ticks += 1
        assert ticks < 10 * offline.duration * RATE
    assert abs(ticks + 1 - offline.duration * RATE) <= 2
    p, v, acc = tracker.cable_state()
    np.testing.assert_allclose(p, planner.tangle(robot, b), atol=1e-9)
    assert np.abs(v).max() < 1e-9 and np.abs(acc).max() < 1e-9


@pytest.mark.slow
def test_a_target_moving_at_constant_speed_is_caught_and_followed_at_its_speed():
    """A target sliding along a line between two shapes at 30 % of the velocity limit: after the catch-up
    the commanded state moves with it (same velocity, position within a micrometre of the closed form)."""
    robot = _robot("tendon-3s")
    coords = planner.TrackingCoordinates.of(robot)
    rng = np.random.default_rng(11)
    a, b = _lengths(robot, sample_configs(robot.model, rng, 2))
    ca, cb = planner.tangle(robot, a), planner.tangle(robot, b)
    vmax = float(planner.limits_from_robot(robot).velocity.min())
    duration = float(np.abs(cb - ca).max()) / (0.3 * vmax)
    sections = (b - a) / duration  # per-section rates of the straight line (the tangle is affine)
    tracker = planner.Tracker(coords, planner.MotionState.at_rest(a), rate_hz=RATE)
    errors = []
    for k in range(1, int(duration * RATE)):
        t = k / RATE
        target = planner.TrackTarget.from_section_lengths(coords, a + sections * t, sections)
        step = tracker.step(target)
        errors.append((np.abs(step.cable_lengths - target.cable_lengths.reshape(ca.shape)).max(), t))
    late = [e for e, t in errors if t > 0.5 * duration]
    assert max(late) < 1e-6
    np.testing.assert_allclose(step.cable_velocity * duration, cb - ca, atol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["tendon-3s", "octarm", "tendon-4c"])
def test_a_target_on_the_boundary_pushed_outwards_never_leaves_the_box_and_says_which_limit(name):
    """The most bent shape, with a velocity pointing further out at full speed: the trunk brakes at the boundary
    instead of overshooting it (LIMITED, naming the limit) and stays inside every box."""
    robot = _robot(name)
    coords = planner.TrackingCoordinates.of(robot)
    section = robot.sections[0]
    phi = 0.4
    kappa = float(planner.kappa_max_at(section, phi)) * (1 - 1e-9)
    s = float(np.mean(planner.s_range(section, kappa, phi)))
    config = np.array(robot.straight_config, dtype=float)
    config[0] = [s, kappa, phi]
    edge = _lengths(robot, config)
    bent = _lengths(robot, np.array([config[0] * [1, 1.02, 1], *list(config[1:])]))
    outwards = (bent - edge) * 50.0
    tracker = planner.Tracker(coords, planner.MotionState.at_rest(robot.straight_lengths), rate_hz=RATE)
    target = planner.TrackTarget.from_section_lengths(coords, edge, outwards)
    stream, limits = [], set()
    for _ in range(3000):
        step = tracker.step(target)
        stream.append(step.cable_lengths)
        if step.status == planner.TrackStatus.LIMITED:
            limits.add(step.limit)
    stream = np.array(stream)
    _inside(robot, stream)
    _rates_within(robot, stream)
    assert limits and all(isinstance(x, str) and "section" in x for x in limits)


def test_braking_comes_to_rest_inside_the_limits_where_it_said():
    robot = _robot("octarm")
    coords = planner.TrackingCoordinates.of(robot)
    rng = np.random.default_rng(5)
    a, b = _lengths(robot, sample_configs(robot.model, rng, 2))
    tracker = planner.Tracker(coords, planner.MotionState.at_rest(a), rate_hz=RATE)
    target = planner.TrackTarget.from_section_lengths(coords, b)
    for _ in range(150):
        tracker.step(target)
    assert tracker.moving
    rest = tracker.rest_position()
    stream = []
    for _ in range(5000):
        step = tracker.step(None)
        stream.append(step.cable_lengths)
        if step.status == planner.TrackStatus.AT_REST:
            break
    assert step.status == planner.TrackStatus.AT_REST and not tracker.moving
    np.testing.assert_allclose(step.cable_lengths, rest, atol=1e-9)
    _inside(robot, np.array(stream))
    _rates_within(robot, np.array(stream))


def test_a_start_that_cannot_stop_inside_and_a_bad_target_are_refused():
    robot = _robot("tendon-3s")
    coords = planner.TrackingCoordinates.of(robot)
    lengths = np.array(robot.straight_lengths, dtype=float)
    lengths[0, 0] = robot.length_max[0] - 1e-6  # a hair inside, moving outwards at full speed
    velocity = np.zeros_like(lengths)
    velocity[0, 0] = 0.04
    start = planner.MotionState(lengths, velocity, np.zeros_like(lengths))
    with pytest.raises(planner.InvalidInputError, match="braking from it would leave a box"):
        planner.Tracker(coords, start, rate_hz=RATE)
    with pytest.raises(planner.InvalidInputError, match="target"):
        planner.TrackTarget.from_section_lengths(coords, lengths + 1.0)
    tracker = planner.Tracker(coords, planner.MotionState.at_rest(robot.straight_lengths), rate_hz=RATE)
    with pytest.raises(planner.InvalidInputError, match="TrackTarget"):
        tracker.step(robot.straight_lengths)


def test_a_target_velocity_beyond_the_limits_is_scaled_into_them_and_says_so():
    robot = _robot("tendon-3s")
    coords = planner.TrackingCoordinates.of(robot)
    vmax = planner.limits_from_robot(robot).velocity
    target = planner.TrackTarget.from_section_lengths(coords, robot.straight_lengths, 3.0 * vmax)
    assert target.speed_scale < 1.0
    assert np.abs(target.cable_velocity).max() <= planner.trajectory.TARGET_SPEED_SHARE * vmax.max() + 1e-12


@pytest.mark.parametrize("name", ["tendon-3s", "octarm", "tendon-4c"])
def test_a_trunk_at_rest_on_a_boundary_moves_away_from_it(name):
    """At rest on the most bent shape (on a box's boundary), a target elsewhere is reached: the braking check
    never locks the trunk onto the boundary it is on."""
    robot = _robot(name)
    coords = planner.TrackingCoordinates.of(robot)
    section = robot.sections[0]
    config = np.array(robot.straight_config, dtype=float)
    phi = 1.1
    kappa = float(planner.kappa_max_at(section, phi)) * (1 - 1e-9)
    config[0] = [float(planner.s_range(section, kappa, phi)[1]) - 1e-9, kappa, phi]
    tracker = planner.Tracker(coords, planner.MotionState.at_rest(_lengths(robot, config)), rate_hz=RATE)
    target = planner.TrackTarget.from_section_lengths(coords, robot.straight_lengths)
    for _ in range(int(20 * RATE)):
        if tracker.step(target).status == planner.TrackStatus.ARRIVED:
            break
    assert tracker.status == planner.TrackStatus.ARRIVED


def _section_on_a_face(robot, j, rng):
    """Section lengths with cable 1 of section ``j`` on its lower length limit (the others inside)."""
    lengths = np.array(robot.straight_lengths, dtype=float)
    low, high = robot.length_min[j], robot.length_max[j]
    lengths[j] = rng.uniform(low + 0.3 * (high - low), high - 0.3 * (high - low), robot.n_cables)
    lengths[j, 0] = low
    return lengths


def test_a_trunk_slides_along_a_boundary_it_rests_on_to_a_target_on_it():
    """Section 2 of tendon-3s (whose lengths are differences of the tangled coordinates: the box is not aligned
    with them) with a cable on its lower limit, to another shape with the same cable there: reached along the
    face, never off it (the brake a trunk keeps is linear in its state: it brakes along the face it slides on)."""
    robot = _robot("tendon-3s")
    coords = planner.TrackingCoordinates.of(robot)
    rng = np.random.default_rng(21)
    for _ in range(4):
        a, b = _section_on_a_face(robot, 1, rng), _section_on_a_face(robot, 1, rng)
        tracker = planner.Tracker(coords, planner.MotionState.at_rest(a), rate_hz=RATE)
        target = planner.TrackTarget.from_section_lengths(coords, b)
        stream = []
        for _ in range(int(10 * RATE)):
            step = tracker.step(target)
            stream.append(step.cable_lengths)
            if step.status == planner.TrackStatus.ARRIVED:
                break
        assert step.status == planner.TrackStatus.ARRIVED, step.limit
        stream = np.array(stream)
        _inside(robot, stream)
        _rates_within(robot, stream)
        on_face = planner.untangle(robot, stream)[:, 1, 0] - robot.length_min[1]
        assert np.abs(on_face).max() < 1e-9


@pytest.mark.slow
def test_a_target_moving_along_a_boundary_is_followed_along_it():
    """The same face, a target sliding along it at a fifth of the speed limit: the trunk follows (it does not
    stall at the face) and never leaves the box."""
    robot = _robot("tendon-3s")
    coords = planner.TrackingCoordinates.of(robot)
    rng = np.random.default_rng(22)
    a, b = _section_on_a_face(robot, 1, rng), _section_on_a_face(robot, 1, rng)
    tangled = planner.tangle(robot, b) - planner.tangle(robot, a)
    vmax = float(planner.limits_from_robot(robot).velocity.min())
    duration = float(np.abs(tangled).max()) / (0.2 * vmax)
    rates = (b - a) / duration
    tracker = planner.Tracker(coords, planner.MotionState.at_rest(a), rate_hz=RATE)
    stream, lag = [], []
    for k in range(1, int(duration * RATE)):
        target = planner.TrackTarget.from_section_lengths(coords, a + rates * k / RATE, rates)
        step = tracker.step(target)
        stream.append(step.cable_lengths)
        lag.append(np.abs(step.cable_lengths - target.cable_lengths.reshape(step.cable_lengths.shape)).max())
    stream = np.array(stream)
    _inside(robot, stream)
    _rates_within(robot, stream)
    assert max(lag[len(lag) // 2 :]) < 1e-6  # caught up and moving with it


@pytest.mark.slow
def test_the_cubic_brake_keeps_every_limit_and_comes_to_rest_where_its_closed_form_says():
    """Seeded random states: the brake's velocity, acceleration and jerk (finite differences of its positions)
    within the limits, at rest at its end, and its positions the integral of its velocity (trapezoid rule);
    a brake that exists from a state exists from every later state of it."""
    from planner.trajectory import brake_duration, brake_state

    rng = np.random.default_rng(8)
    vmax, amax, jmax = np.full(4, 0.05), np.full(4, 0.25), np.full(4, 2.5)
    dt, found = 2e-4, 0  # (finite differences of positions exact to 1e-15 m: the jerk within 1e-4 of its value)
    for _ in range(60):
        v0 = rng.uniform(-1, 1, 4) * vmax * 0.9
        a0 = rng.uniform(-1, 1, 4) * amax * rng.uniform(0, 1)
        T = brake_duration(v0, a0, vmax, amax, jmax)
        if not np.isfinite(T):
            continue
        found += 1
        t = np.arange(0.0, T + 3 * dt, dt)
        states = [brake_state(v0, a0, T, x) for x in t]
        p, v = np.array([x[0] for x in states]), np.array([x[1] for x in states])
        np.testing.assert_allclose(v[0], v0, atol=1e-15)
        np.testing.assert_allclose(brake_state(v0, a0, T, 0.0)[2], a0, atol=1e-12)
        assert np.all(v[-3:] == 0.0)
        integral = np.concatenate([[np.zeros(4)], np.cumsum(0.5 * (v[1:] + v[:-1]) * dt, axis=0)])
        np.testing.assert_allclose(p, integral, atol=1e-9)
        for k, limit in enumerate((vmax, amax, jmax), start=1):
            d = np.diff(p, n=k, axis=0) / dt**k
            assert np.all(np.abs(d) <= limit * 1.01 + 1e-9), (k, np.abs(d).max(axis=0) / limit)
        mid = brake_state(v0, a0, T, 0.5 * T)
        assert np.isfinite(brake_duration(mid[1], mid[2], vmax, amax, jmax))
    assert found > 40


def test_a_coordinate_braking_on_its_own_stays_within_the_reach_bound():
    """Seeded random states: every coordinate of Ruckig's unsynchronised velocity-interface brake (sampled at 1 ms)
    stays within reach_of_brakes of where it starts, and the bound is not loose by more than a factor of 4."""
    from planner.trajectory._continuations import RuckigBrake, reach_of_brakes

    rng = np.random.default_rng(12)
    amax, jmax = np.full(5, 0.25), np.full(5, 2.5)
    ratios = []
    for _ in range(100):
        v = rng.uniform(-1, 1, 5) * 0.05
        a = rng.uniform(-1, 1, 5) * 0.25
        brake = RuckigBrake(np.zeros(5), v, a, amax, jmax)
        moved = np.array([brake.state_at(t)[0] for t in np.arange(0.0, brake.duration + 1e-3, 1e-3)])
        bound = reach_of_brakes(v, a, amax, jmax)
        assert np.all(np.abs(moved).max(axis=0) <= bound + 1e-12)
        ratios.append(np.max(np.abs(moved).max(axis=0) / bound))
    assert np.median(ratios) > 0.25


@pytest.mark.parametrize("name", ["air-octor", "tendon-3s", "octarm", "tendon-4c"])
def test_the_states_of_planned_trajectories_are_taken_over_and_braked_inside_every_limit(name):
    """A stop takes a running trajectory over with a tracker (planner.Tracker.reset from a sample's state): with
    three cables every state of a random move can be, or nearly, and from every one taken the brake to rest stays
    inside every box at every tick, within every rate limit (finite differences across the takeover), and lasts
    what time_to_rest said. States near a boundary, where the cheap bound of the brakes' reach is too coarse,
    are decided by the brake's exact extremes; a move that peaks at its velocity limit is no faster than it."""
    robot = _robot(name)
    coords = planner.TrackingCoordinates.of(robot)
    tracker = planner.Tracker(coords, planner.MotionState.at_rest(robot.straight_lengths), rate_hz=RATE)
    rng = np.random.default_rng(sum(map(ord, name)))
    shapes = _lengths(robot, sample_configs(robot.model, rng, 200))
    taken = 0
    for a, b in zip(shapes[0::2], shapes[1::2], strict=True):
        traj = planner.plan_trajectory(robot, planner.Waypoints.from_section_lengths(robot, [a, b]), rate_hz=RATE)
        i = int(rng.integers(2, traj.n_samples - 2))
        try:
            tracker.reset(traj.state_at_sample(i))
        except planner.InvalidInputError:
            continue
        taken += 1
        expected = tracker.time_to_rest()
        stream = [traj.cable_lengths[i - 2], traj.cable_lengths[i - 1], traj.cable_lengths[i]]
        for _ in range(20000):
            step = tracker.step(None)
            stream.append(step.cable_lengths)
            if step.status == planner.TrackStatus.AT_REST:
                break
        assert step.status == planner.TrackStatus.AT_REST
        assert abs((len(stream) - 3) - expected * RATE) <= 1.0
        stream = np.array(stream)
        _inside(robot, stream)
        _rates_within(robot, stream[:-1])  # (the last tick ends off the jerk grid)
    # (three cables: 100 of 100 on each model; with the cheap bound alone and no rounding allowance at the velocity
    # limit it was 99, 95 and 92. Four cables: 90, and 0 before the cubic brake was also judged in the actuators'
    # own limits; the rest are states at the end of an acceleration to full speed, which only a brake that
    # first takes the acceleration down keeps within the velocity limit: per-coordinate Ruckig brakes do, but
    # they would leave the arcs)
    assert taken >= (99 if robot.n_cables == 3 else 85), f"only {taken} of 100 states could be taken over"
