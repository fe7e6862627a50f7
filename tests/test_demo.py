"""``continuum demo``'s table, from rows made up here (no zenoh): the columns a user sees."""

from __future__ import annotations

from service import demo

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
