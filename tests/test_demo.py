"""``continuum demo``'s table and plot, from rows and recordings made up here (no zenoh): the columns a user
sees, and every goal marked where the move to it arrives, said in the legend."""

from __future__ import annotations

import numpy as np
import pytest

import planner
from planner import plots
from service.cli import demo


@pytest.fixture
def drawn(monkeypatch):
    """Every matplotlib figure saved during the test."""
    import matplotlib.figure  # (imported where used: collecting the suite stays fast)

    saved = []
    original = matplotlib.figure.Figure.savefig

    def savefig(self, *args, **kwargs):
        saved.append(self)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    return saved


ROWS = [
    {"goal": 1, "position": [-0.5215, -0.198, 0.3317], "status": "solved", "solve_time": 0.00328, "duration": 2.3},
    {"goal": 2, "position": [0.4682, -0.2921, 0.091], "status": "unreachable", "solve_time": None, "duration": None},
]


def test_the_table_shows_no_tip_error_of_the_pd_simulator(capsys):
    """The PD simulator measures what it was commanded: its "tip error" (0.0004 mm) said nothing; not shown."""
    demo._print_table(ROWS)
    assert capsys.readouterr().out.splitlines() == [
        "",
        "goal     x [m]    y [m]    z [m]  status      solve [ms] motion [s]",
        "   1   -0.5215  -0.1980   0.3317  solved            3.28       2.30",
        "   2    0.4682  -0.2921   0.0910  unreachable          -          -",
    ]


def test_the_table_shows_the_simulated_tips_error_with_mujoco(capsys):
    demo._print_table([{**ROWS[0], "sim_tip_error": 0.00123}])
    assert capsys.readouterr().out.splitlines() == [
        "",
        "goal     x [m]    y [m]    z [m]  status      solve [ms] motion [s] sim tip error [mm]",
        "   1   -0.5215  -0.1980   0.3317  solved            3.28       2.30              1.230",
        "sim tip error: distance from the goal to the simulated (MuJoCo) trunk's tip",
    ]


def _time_axes(fig):
    """The figure's time axes (not the 3-D view, not its colour bar)."""
    return [ax for ax in fig.axes if ax.name != "3d" and ax.get_label() != "<colorbar>"]


def _goal_marks(ax):
    """The times of the goal marks on a time axis: its vertical dotted lines."""
    return [
        line.get_xdata()[0]
        for line in ax.get_lines()
        if line.get_linestyle() == ":" and line.get_xdata()[0] == line.get_xdata()[1]
    ]


@pytest.mark.slow
def test_the_demo_plot_marks_each_goal_where_its_move_arrives(tmp_path, drawn):
    model = planner.load_robot("air-octor")
    configs = demo.demo_configs(model)[:2]
    cables = [planner.tangle(model, planner.section_lengths_from_configs(model, c)) for c in configs]
    rest = np.asarray(model.straight_cables)
    # goal-1: 0.0 .. 1.0 s, at rest until goal-2: 2.0 .. 3.5 s (each its setpoints at 100 Hz)
    setpoint_t, setpoints, trajectory = [], [], []
    for name, (t0, t1), a, b in (("goal-1", (0.0, 1.0), rest, cables[0]), ("goal-2", (2.0, 3.5), cables[0], cables[1])):
        for t in np.linspace(t0, t1, round((t1 - t0) * 100) + 1):
            setpoint_t.append(10.0 + t)  # the plot's clock starts at the first setpoint
            setpoints.append(a + (b - a) * (t - t0) / (t1 - t0))
            trajectory.append(name)
    state_t = list(np.arange(10.0, 13.6, 0.01))
    state = [setpoints[int(np.searchsorted(setpoint_t, t, side="right")) - 1] for t in state_t]
    recorded = {"setpoint_t": setpoint_t, "setpoints": setpoints, "trajectory": trajectory}
    recorded.update(state_t=state_t, state=state)
    goals = [planner.tip_position(model, c) for c in configs]
    demo.plot_demo(tmp_path / "demo.png", model, goals, recorded)
    assert (tmp_path / "demo.png").stat().st_size > 0
    time_axes = _time_axes(drawn[-1])
    assert len(time_axes) == model.n_sections + 1
    for ax in time_axes:
        np.testing.assert_allclose(_goal_marks(ax), [1.0, 3.5], atol=1e-9)  # arrivals, not the starts 0 and 2
        assert [t.get_text() for t in ax.texts] == ["1", "2"]
        legend = [t.get_text() for t in ax.get_legend().get_texts()]
        assert legend.count(plots.GOAL_MARK_LABEL) == 1
    assert plots.GOAL_MARK_LABEL == "goal reached (the move to it arrives; numbered as in the table)"


@pytest.mark.slow
def test_the_trajectory_plot_marks_each_goal_where_its_move_arrives(tmp_path, drawn):
    model = planner.load_robot("tendon-3s")
    motion = planner.MotionPlanner(model, rate_hz=100.0, jit=False)
    goals = [planner.Goal(planner.TipGoal(p), dwell=d) for p, d in (((0.1, 0.05, 0.6), 0.5), ((-0.1, 0.1, 0.55), 0.0))]
    plan = motion.plan(None, goals)
    assert plan.status == "solved" and plan.via == 0
    traj = plan.trajectory
    plots.plot_trajectory(tmp_path / "traj.png", model, traj, goals=goals)
    time_axes = _time_axes(drawn[-1])
    assert len(time_axes) == 3
    arrivals = np.asarray(traj.waypoint_times)
    assert arrivals[1] - arrivals[0] > 0.5  # the first goal's dwell is after its mark
    for ax in time_axes:
        np.testing.assert_allclose(_goal_marks(ax), arrivals, atol=1e-12)
        assert [t.get_text() for t in ax.texts] == ["1", "2"]
        assert [t.get_text() for t in ax.get_legend().get_texts()].count(plots.GOAL_MARK_LABEL) == 1
    for goal, t in zip(goals, arrivals):  # the tip is at the goal at its mark
        k = int(np.argmin(np.abs(traj.t - t)))
        assert np.linalg.norm(traj.tip_position[k] - goal.target.position) < 1e-3
    # a waypoint that is no goal (as the shapes a route around obstacles adds) is not numbered as one
    plots.plot_trajectory(tmp_path / "via.png", model, traj, goals=goals[1:])
    for ax in _time_axes(drawn[-1]):
        np.testing.assert_allclose(_goal_marks(ax), arrivals[1:], atol=1e-12)
        assert [t.get_text() for t in ax.texts] == ["1"]
