"""planner.figures and the ``continuum plot`` command: every figure writes a PNG whose data series are what it
claims to plot, checked against the paper's printed equations and numbers (in cm), the rigid-disc oracle and
the artists matplotlib drew."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import planner
from oracles import backbone_oracle, disc_poses, environment_clearance_oracle, feasible_mask, random_environment
from planner import figures
from planner.errors import InvalidInputError
from service.cli.main import build_parser, main

CM = 0.01
PAPER = planner.load_model("paper-section").sections[0]
LMIN, LMAX, D = 25.0, 35.0, 1.0  # the paper's section, cm


@pytest.fixture
def drawn(monkeypatch):
    """Every matplotlib figure saved during the test, in order (to read back its artists)."""
    import matplotlib.figure  # (imported where used: collecting the suite stays fast)

    saved = []
    original = matplotlib.figure.Figure.savefig

    def savefig(self, *args, **kwargs):
        saved.append(self)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    return saved


def _png(path) -> None:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def _f(phi):
    """The paper's f(phi) of eq. (5)."""
    phi = np.asarray(phi, dtype=float)
    return np.stack([-np.sin(phi), np.sin(np.pi / 3 + phi), -np.cos(np.pi / 6 + phi)], axis=-1)


def _kappa_eq1(lengths):
    """Eq. (1): kappa = 2 sqrt(g) / (d (l1 + l2 + l3)), in the lengths' unit."""
    l1, l2, l3 = np.moveaxis(np.asarray(lengths, dtype=float), -1, 0)
    g = l1**2 + l2**2 + l3**2 - l1 * l2 - l2 * l3 - l1 * l3
    return 2 * np.sqrt(np.maximum(g, 0)) / (D * CM * (l1 + l2 + l3))


def _kappa_eq13(s_cm, phi):
    f = _f(phi)
    fmin, fmax = f.min(-1), f.max(-1)
    s_star = (fmax * LMIN - fmin * LMAX) / (fmax - fmin)  # eq. (10)
    return np.where(s_cm >= s_star, (LMAX - s_cm) / (s_cm * D * fmax), (LMIN - s_cm) / (s_cm * D * fmin))


def _lines(fig):
    return [line for ax in fig.axes for line in ax.get_lines()]


# ---------------------------------------------------------------------------
# the paper's figures
# ---------------------------------------------------------------------------


@pytest.mark.slow
def test_fig5_cube_funnel_and_corners(tmp_path, drawn):
    out = figures.fig5_length_cube(PAPER, tmp_path / "fig5.png")
    _png(out.path)
    s = out.series
    np.testing.assert_allclose(_kappa_eq1(s["isosurface"]), s["kappa_max"], rtol=1e-9)  # the kappa_max isosurface
    np.testing.assert_allclose(_kappa_eq1(s["kappa_max_corners"]) * CM, 0.2353, atol=1e-4)  # eq. (3), printed
    np.testing.assert_allclose(_kappa_eq1(s["kappa_2max_corners"]) * CM, 0.2105, atol=1e-4)  # eq. (4), printed
    assert np.all(_kappa_eq1(s["corners"]) <= s["kappa_max"] * (1 + 1e-12))  # no corner outside the funnel
    np.testing.assert_allclose(s["kappa_corners"], _kappa_eq1(s["corners"]), atol=1e-9)
    walk = s["edge_walk"]
    assert np.all(np.count_nonzero(np.abs(np.diff(walk, axis=0)) > 1e-12, axis=1) == 1)  # along cube edges
    assert len({tuple(p) for p in walk.round(12)}) == 6 and np.array_equal(walk[0], walk[-1])
    ax = drawn[-1].axes[0]
    line = next(x for x in ax.get_lines() if x.get_label().startswith("l1 = l2 = l3"))
    np.testing.assert_allclose(np.array(line.get_data_3d()).T, s["axis"])
    assert ax.get_xlabel() == "l1 [m]" and "Fig. 5" in ax.get_title()


@pytest.mark.slow
def test_fig6_is_eq_11_and_eq_13_with_the_printed_numbers(tmp_path, drawn):
    out = figures.fig6_kappa_max(PAPER, tmp_path / "fig6.png")
    _png(out.path)
    s = out.series
    f = _f(s["phi"])
    eq11 = (LMAX - LMIN) / (D * (f.max(-1) * LMIN - f.min(-1) * LMAX)) / CM
    np.testing.assert_allclose(s["kappa_max"], eq11, rtol=1e-12)
    assert abs(s["s_1"] / CM - 28.3) < 0.05 and abs(s["s_2"] / CM - 31.7) < 0.05  # eq. (10) at 30 and 90 deg
    for key, s_fixed in (("kappa_at_s_1", s["s_1"]), ("kappa_at_s_2", s["s_2"])):
        expected = np.maximum(_kappa_eq13(s_fixed / CM, s["phi"]), 0) / CM
        np.testing.assert_allclose(s[key], expected, rtol=1e-12, atol=1e-12)
    assert abs(s["kappa_max"].max() * CM - 0.235) < 5e-4
    lines = _lines(drawn[-1])
    for line, key in zip(lines, ("kappa_max", "kappa_at_s_1", "kappa_at_s_2")):
        np.testing.assert_allclose(line.get_xdata(), np.degrees(s["phi"]))
        np.testing.assert_allclose(line.get_ydata(), s[key])
    ax = drawn[-1].axes[0]
    assert ax.get_xlabel() == "bending direction phi [deg]" and ax.get_ylabel() == "curvature kappa [1/m]"
    assert len(ax.get_legend().get_texts()) == 3


@pytest.mark.slow
def test_fig7_is_eq_13_over_s_and_phi(tmp_path, drawn):
    out = figures.fig7_kappa_surface(PAPER, tmp_path / "fig7.png", n_phi=37, n_s=21)
    _png(out.path)
    s = out.series
    expected = _kappa_eq13(s["s"][None, :] / CM, s["phi"][:, None]) / CM
    np.testing.assert_allclose(s["kappa"], expected, rtol=1e-12, atol=1e-9)
    ax = drawn[-1].axes[0]
    assert ax.get_zlabel() == "kappa [1/m]" and len(ax.collections) == 1


@pytest.mark.slow
def test_fig8_trunks_are_the_disc_construction_of_eqs_10_to_13(tmp_path, drawn):
    out = figures.fig8_trunks(PAPER, tmp_path / "fig8.png", n_phi=13, points=30)
    _png(out.path)
    s = out.series
    np.testing.assert_allclose(np.degrees(s["phi"][[0, -1]]), [30.0, 150.0])
    f = _f(s["phi"])
    fmin, fmax = f.min(-1), f.max(-1)
    np.testing.assert_allclose(s["a_s"] / CM, (fmax * LMIN - fmin * LMAX) / (fmax - fmin), rtol=1e-12)  # eq. (10)
    np.testing.assert_allclose(s["a_kappa"] * CM, (LMAX - LMIN) / (D * (fmax * LMIN - fmin * LMAX)), rtol=1e-12)
    assert abs(math.degrees(s["a_s"][0] * s["a_kappa"][0]) - 382) < 0.5  # "almost a full 360 deg" (eq. 12)
    for case in "bc":
        np.testing.assert_allclose(
            s[f"{case}_kappa"], np.maximum(_kappa_eq13(s[f"{case}_s"] / CM, s["phi"]), 0) / CM, atol=1e-9
        )
    for case in "abc":
        for i in (0, 6, 12):
            _, p = disc_poses(float(s[f"{case}_s"][i]), float(s[f"{case}_kappa"][i]), float(s["phi"][i]), 29)
            np.testing.assert_allclose(s[f"{case}_backbone"][i], p, atol=1e-12)
    # the highlighted trunks at phi = 60 deg, read back from panel (d)
    assert abs(math.degrees(s["phi_drawn"]) - 60.0) < 1e-9
    panel = drawn[-1].axes[3]
    trunks = [x for x in panel.get_lines() if x.get_label().startswith("(")]
    assert len(trunks) == 3
    phi = float(s["phi_drawn"])
    s_a = (float(_f(phi).max()) * LMIN - float(_f(phi).min()) * LMAX) / (float(_f(phi).max()) - float(_f(phi).min()))
    _, p = disc_poses(s_a * CM, float(_kappa_eq13(s_a, phi)) / CM, phi, 29)
    np.testing.assert_allclose(np.array(trunks[0].get_data_3d()).T, p, atol=1e-9)


@pytest.mark.slow
def test_fig9_is_the_corrected_eq_14(tmp_path, drawn):
    out = figures.fig9_s_range(PAPER, tmp_path / "fig9.png", n_phi=25, n_kappa=11)
    _png(out.path)
    s = out.series
    f = _f(s["phi"])[:, None, :]
    kappa_cm = s["kappa"] * CM
    np.testing.assert_allclose(s["s_min"] / CM, LMIN / (1 + kappa_cm * D * f.min(-1)), rtol=1e-12)
    np.testing.assert_allclose(s["s_max"] / CM, LMAX / (1 + kappa_cm * D * f.max(-1)), rtol=1e-12)
    np.testing.assert_allclose(s["s_min"][:, -1], s["s_max"][:, -1], rtol=1e-9)  # they meet at kappa_max(phi)
    # printed: at 30 deg and kappa = 0.1 /cm, 26.3 <= s <= 31.8 cm (the printed inequality is reversed)
    f30 = _f(math.radians(30))
    assert round(LMIN / (1 + 0.1 * D * f30.min()), 1) == 26.3 and round(LMAX / (1 + 0.1 * D * f30.max()), 1) == 31.8
    ax = drawn[-1].axes[0]
    assert ax.get_zlabel() == "s [m]" and len(ax.collections) == 2


@pytest.mark.slow
def test_fig10_two_radii_with_the_printed_wrap_angles(tmp_path, drawn):
    out = figures.fig10_workspace(PAPER, tmp_path / "fig10.png", n_phi=7, n_s=9)
    _png(out.path)
    s = out.series
    np.testing.assert_allclose(s["radii"], [0.01, 0.0225])
    assert round(math.degrees(s["theta_max_0"])) == 382 and round(math.degrees(s["theta_max_1"])) == 170
    for i, d in enumerate((1.0, 2.25)):
        f = _f(s["phi"])[:, None, :]
        s_cm = s[f"s_{i}"][None, :] / CM
        s_star = (f.max(-1) * LMIN - f.min(-1) * LMAX) / (f.max(-1) - f.min(-1))
        eq13 = np.where(s_cm >= s_star, (LMAX - s_cm) / (s_cm * d * f.max(-1)), (LMIN - s_cm) / (s_cm * d * f.min(-1)))
        np.testing.assert_allclose(s[f"kappa_{i}"], eq13 / CM, rtol=1e-12, atol=1e-9)
        for a, b in ((0, 4), (3, 2), (6, 7)):
            _, p = disc_poses(float(s[f"s_{i}"][b]), float(s[f"kappa_{i}"][a, b]), float(s["phi"][a]), 4)
            np.testing.assert_allclose(s[f"points_{i}"][a, b], p[-1], atol=1e-12)
    assert len(drawn[-1].axes) == 2 and "d = 0.0225 m" in drawn[-1].axes[1].get_title()


def test_paper_figures_refuse_what_they_cannot_draw(tmp_path):
    four = planner.load_model("tendon-4c").sections[0]
    with pytest.raises(InvalidInputError, match="three actuator"):
        figures.fig5_length_cube(four, tmp_path / "x.png")
    with pytest.raises(InvalidInputError, match="Section"):
        figures.fig6_kappa_max(planner.load_model("paper-section"), tmp_path / "x.png")
    with pytest.raises(InvalidInputError, match="radii"):
        figures.fig10_workspace(PAPER, tmp_path / "x.png", radii=(0.01,))
    assert not (tmp_path / "x.png").exists()


# ---------------------------------------------------------------------------
# views of any robot
# ---------------------------------------------------------------------------


@pytest.mark.slow
def test_workspace_view_draws_the_sampled_tips_and_their_envelope(tmp_path, drawn):
    robot = planner.load_robot("air-octor")
    out = figures.workspace_view(
        robot, tmp_path / "ws.png", samples=20000, seed=4, environment=planner.Environment.none()
    )
    _png(out.path)
    s = out.series
    same = planner.workspace.sample_workspace(robot, 20000, np.random.default_rng(4))
    np.testing.assert_array_equal(s["points"], same.points)
    assert np.all(feasible_mask(robot.model, same.configs))
    assert np.all(s["clear"] == 1.0) and out.title == "air-octor: workspace from 20000 uniformly sampled shapes"
    assert s["envelope_rz"].sum() == 20000 and s["shadow_xy"].sum() == 20000
    assert {tuple(p) for p in s["scatter"]} <= {tuple(p) for p in s["points"]}
    images = [ax.get_images()[0] for ax in drawn[-1].axes if ax.get_images()]
    assert len(images) == 2
    np.testing.assert_array_equal(np.nan_to_num(images[0].get_array().filled(np.nan)), s["envelope_rz"].T)
    np.testing.assert_allclose(images[0].get_extent(), s["extent_rz"])


@pytest.mark.slow
def test_workspace_view_is_the_workspace_of_the_mount_plane(tmp_path, drawn):
    """By default the environment every planner of the robot uses (air-octor: the base plane as mount): the tips
    whose trunk crosses it (down to z = -0.6 m) are drawn grey, said in the legend, and left out of the
    envelope and the shadow. Which shapes cross is the planner's check, and the disc construction agrees."""
    robot = planner.load_robot("air-octor")
    out = figures.workspace_view(robot, tmp_path / "ws.png", samples=3000, seed=5)
    s = out.series
    same = planner.workspace.sample_workspace(robot, 3000, np.random.default_rng(5))
    np.testing.assert_array_equal(s["points"], same.points)
    clear = planner.clearance.least_clearances(robot, planner.Environment(), same.configs) >= 0.0
    np.testing.assert_array_equal(s["clear"] == 1.0, clear)
    kept = int(clear.sum())
    assert 0.3 * 3000 < kept < 0.6 * 3000  # more than half the sampled shapes go below the base plane
    assert same.points[~clear, 2].min() < -0.2 and same.points[clear, 2].min() > 0.0
    for k in np.random.default_rng(0).choice(3000, 40, replace=False):
        oracle = environment_clearance_oracle(robot.model, planner.Environment(), same.configs[k], 200)
        assert abs(oracle) < 2e-4 or (oracle > 0) == clear[k], (k, oracle)
    assert s["envelope_rz"].sum() == kept and s["shadow_xy"].sum() == kept
    z_edges = np.linspace(s["extent_rz"][2], s["extent_rz"][3], s["envelope_rz"].shape[1] + 1)
    assert s["envelope_rz"][:, z_edges[1:] <= 0.0].sum() == 0  # nothing under the mount
    assert out.title == f"air-octor: workspace from 3000 uniformly sampled shapes, {kept} clear of the mount plane"
    legend = [t.get_text() for t in drawn[-1].axes[0].get_legend().get_texts()]
    assert legend == [
        f"{kept} sampled tips clear of the mount plane",
        f"{3000 - kept} whose trunk crosses the mount plane: unreachable",
        "base",
    ]
    envelope_legend = [t.get_text() for t in drawn[-1].axes[1].get_legend().get_texts()]
    assert envelope_legend == ["reach", "mount plane"]


def test_clear_shapes_decides_as_the_least_clearance_does():
    robot = planner.load_robot("tendon-3s")
    rng = np.random.default_rng(3)
    configs = planner.workspace.sample_workspace(robot, 1500, rng).configs
    for environment in (planner.Environment(), random_environment(rng, robot, 3), planner.Environment.none()):
        mine = planner.clearance.clear_shapes(robot, environment, configs, chunk=400)
        np.testing.assert_array_equal(mine, planner.clearance.least_clearances(robot, environment, configs) >= 0)


@pytest.mark.slow
def test_backbone_view_is_the_disc_construction(tmp_path, drawn):
    robot = planner.load_robot("tendon-3s")
    config = np.array([[0.2, 4.0, 0.3], [0.18, 2.0, -2.0], [0.2, 4.0, 1.5]])
    out = figures.backbone_view(robot, config, tmp_path / "bb.png", points=25)
    _png(out.path)
    s = out.series
    points, _ = backbone_oracle(robot.model, config, points_per_section=25)
    np.testing.assert_allclose(s["tip"], points[-1], atol=1e-12)
    np.testing.assert_allclose(s["backbone"][:25], points[:25], atol=1e-12)  # the first section, point by point
    lines = [x for x in drawn[-1].axes[0].get_lines() if x.get_label().startswith("proximal")]
    np.testing.assert_allclose(np.array(lines[0].get_data_3d()).T, s["backbone"][:25])
    assert "inside every limit" in out.title
    bad = figures.backbone_view(robot, [[0.3, 0.0, 0.0]] * 3, tmp_path / "bad.png")
    assert "OUTSIDE THE LIMITS" in bad.title
    with pytest.raises(InvalidInputError, match="config"):
        figures.backbone_view(robot, [[0.2, 0.0, 0.0]], tmp_path / "x.png")


# ---------------------------------------------------------------------------
# the command, through the continuum parser
# ---------------------------------------------------------------------------


@pytest.fixture
def plot():
    parser = build_parser()

    def run(*argv):
        args = parser.parse_args(["plot", *argv])
        return args.func(args)

    return run


@pytest.mark.slow
@pytest.mark.parametrize("figure", [*figures.PAPER_FIGURES, "workspace"])
def test_plot_command_writes_every_figure(figure, plot, tmp_path, capsys):
    out = tmp_path / f"{figure}.png"
    extra = ["--samples", "5000"] if figure == "workspace" else []
    assert plot(figure, "-o", str(out), "--json", *extra) == 0
    payload = json.loads(capsys.readouterr().out)
    _png(out)
    assert payload["figure"] == figure and payload["path"] == str(out)
    assert payload["model"] == ("paper-section" if figure.startswith("fig") else "air-octor")
    assert payload["series"]


@pytest.mark.slow
def test_plot_command_backbone_and_refusals(plot, tmp_path, capsys):
    out = tmp_path / "bb.png"
    argv = ("backbone", "-o", str(out), "--model", "air-octor", "--config", ".3", "3", "30", "--config", ".4", "5")
    assert plot(*argv, "-60", "--deg") == 0
    assert f"wrote {out}" in capsys.readouterr().out
    _png(out)
    with pytest.raises(InvalidInputError, match="--config"):
        plot("backbone", "-o", str(out))
    with pytest.raises(InvalidInputError, match="--samples"):
        plot("fig6", "-o", str(out), "--samples", "10")
    with pytest.raises(InvalidInputError, match="--deg"):
        plot("fig6", "-o", str(out), "--deg")
    with pytest.raises(InvalidInputError, match="radii"):
        plot("fig6", "-o", str(out), "--radii", "0.01", "0.02")
    with pytest.raises(InvalidInputError, match="does not exist"):
        plot("fig6", "-o", str(tmp_path / "missing" / "x.png"))
    with pytest.raises(InvalidInputError, match="section"):
        plot("fig6", "-o", str(out), "--section", "7")
    with pytest.raises(InvalidInputError, match="samples"):
        plot("workspace", "-o", str(out), "--samples", "0")
    with pytest.raises(InvalidInputError, match="--environment: not used by fig6"):
        plot("fig6", "-o", str(out), "--environment", "none")
    with pytest.raises(SystemExit):
        plot("fig11", "-o", str(out))


@pytest.mark.slow
def test_plot_command_workspace_in_the_mount_plane_or_in_none(plot, tmp_path, capsys):
    out = tmp_path / "ws.png"
    assert plot("workspace", "-o", str(out), "--samples", "2000", "--seed", "5") == 0
    text = capsys.readouterr().out.strip()
    assert text.startswith(f"wrote {out}: air-octor: workspace from 2000 uniformly sampled shapes, ")
    assert text.endswith(" clear of the mount plane [air-octor]")
    assert plot("workspace", "-o", str(out), "--samples", "2000", "--seed", "5", "--environment", "none") == 0
    assert capsys.readouterr().out.strip() == (
        f"wrote {out}: air-octor: workspace from 2000 uniformly sampled shapes [air-octor]"
    )


def test_plot_command_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "fig6.png"
    assert main(["plot", "fig6", "-o", str(out), "--samples", "10"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--samples" in err[0]
    assert not out.exists()
