"""MJCF export: every model loads in MuJoCo, and the discretised constant-curvature pose puts the guide discs
where the independent rigid-disc construction of ``tests/oracles.py`` puts them, with MuJoCo's tendon lengths
equal to the planner's tangled cable lengths.

Measured over 3000 random feasible shapes of each model, 10 links per intrinsic section: tendon models agree
to 1.4e-15 m (the exported chords are the planner's guide polygon, exactly). Intrinsic chambers are continuous
arcs. Posed on the planner's arc ("arc"), a 10-link chamber polygon is short by up to 1.8 mm (octarm) and
5.8 mm (paper-section, which bends up to 382 deg): the closed form ``s (1 - sinc(kappa s / 2n)) (1 + kappa d
cos(psi - phi))``, falling as 1/n^2 (1e-6 m would take about 420 and 760 links). Posed for the lengths
("lengths", the default, and what the simulated chambers settle to) every chamber is exact to 1e-15 m and the
discs sit on the arc of the same curvature with the longer trunk ``s' = (2n / kappa) asin(kappa s / 2n)``:
the tip is then up to 2.0 mm (octarm) and 5.6 mm (paper-section) off the planner's arc.
"""

from __future__ import annotations

import argparse
import math
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

import oracles
import planner
from planner import mjcf
from planner.sampling import random_feasible_configs
from service.cli import physics as cli_physics

ALL_MODELS = planner.available_models()
TENDON_MODELS = [name for name in ALL_MODELS if planner.load_model(name).sections[0].is_tendon]
INTRINSIC_MODELS = [name for name in ALL_MODELS if name not in TENDON_MODELS]
CONFIGS = 40  # random feasible shapes per model


@pytest.fixture(scope="module")
def exported(robots):
    """(robot, MjModel, MjData) per model, loaded from the default export."""
    out = {}
    for name, robot in robots.items():
        model = mjcf.build_model(robot)
        out[name] = (robot, model, mujoco.MjData(model))
    return out


def _configs(robot, seed=17, count=CONFIGS):
    return random_feasible_configs(robot, count, np.random.default_rng(seed))


def _oracle_discs(robot, config, counts):
    """World poses (R, p) of every disc of every section, chained through the connectors (oracles.disc_poses)."""
    base_R, base_p = np.eye(3), np.zeros(3)
    out = []
    for j, sec in enumerate(robot.sections):
        R, p = oracles.disc_poses(*config[j], counts[j])
        R_w, p_w = base_R @ R, base_p + p @ base_R.T
        out.append((R_w, p_w))
        base_R, base_p = R_w[-1], p_w[-1] + sec.connector * R_w[-1][:, 2]
    return out


@pytest.mark.parametrize("name", ALL_MODELS)
def test_every_model_exports_and_loads_from_a_file(name, robots, tmp_path):
    robot = robots[name]
    path = mjcf.write_mjcf(robot, tmp_path / f"{name}.xml")
    model = mujoco.MjModel.from_xml_path(str(path))
    links = mjcf.link_counts(robot)
    assert links == [s.guides if s.is_tendon else mjcf.MjcfOptions().links for s in robot.sections]
    assert model.nq == model.nv == model.njnt == 5 * sum(links)  # two two-axis joints and a slide per link
    assert model.ntendon == model.nu == robot.n_sections * robot.n_cables
    names = [model.tendon(i).name for i in range(model.ntendon)]
    assert names == [f"section{k + 1}.cable{m + 1}" for k in range(robot.n_sections) for m in range(robot.n_cables)]
    assert [model.actuator(i).name for i in range(model.nu)] == names
    assert all(model.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_TENDON for i in range(model.nu))
    # Tendon robots: a distal cable runs through every disc on its way (the tangle); intrinsic: own section only.
    sites = [model.tendon_num[i] for i in range(model.ntendon)]
    for k in range(robot.n_sections):
        if robot.is_tendon:  # the base hole, every disc on the way, a second hole after each connector
            expected = 1 + sum(links[: k + 1]) + sum(1 for j in range(1, k + 1) if robot.sections[j - 1].connector)
        else:
            expected = 1 + links[k]
        assert sites[k * robot.n_cables] == expected
    ET.fromstring(path.read_text(encoding="utf-8"))  # well-formed XML


def test_the_xml_is_deterministic_and_starts_straight_at_mid_length(robots):
    robot = robots["air-octor"]
    assert mjcf.to_mjcf(robot) == mjcf.to_mjcf(robot)
    model = mjcf.build_model(robot)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)  # qpos = 0: straight, every link at its mid-length chord
    np.testing.assert_allclose(mjcf.tendon_lengths(model, data, robot), robot.straight_cables, atol=1e-12)
    np.testing.assert_allclose(data.site("tip").xpos, planner.tip_position(robot, robot.straight_config), atol=1e-12)


@pytest.mark.parametrize("name", ALL_MODELS)
def test_tendon_lengths_equal_the_tangled_cable_lengths(name, exported):
    robot, model, data = exported[name]
    worst = 0.0
    for config in _configs(robot):
        mjcf.set_pose(model, data, robot, config)
        want = planner.tangle(robot, planner.section_lengths_from_configs(robot, config))
        worst = max(worst, np.abs(mjcf.tendon_lengths(model, data, robot) - want).max())
    assert worst < 1e-6, f"{name}: {worst:.3g} m"
    assert worst < 1e-12  # in fact to rounding: the chords are the planner's polygon (intrinsic: "lengths")


@pytest.mark.parametrize("name", TENDON_MODELS)
def test_discs_sit_on_the_arc_at_their_guides_and_cables_are_the_oracles_chords(name, exported):
    robot, model, data = exported[name]
    counts = mjcf.link_counts(robot)
    for config in _configs(robot, seed=5, count=10):
        mjcf.set_pose(model, data, robot, config)
        for j, (R_w, p_w) in enumerate(_oracle_discs(robot, config, counts)):
            for i in range(1, counts[j] + 1):  # disc 0 is the world or the previous end disc (+ connector)
                body = data.body(mjcf.disc_name(j, i))
                np.testing.assert_allclose(body.xpos, p_w[i], atol=1e-12)
                np.testing.assert_allclose(body.xmat.reshape(3, 3), R_w[i], atol=1e-12)  # perpendicular, no twist
        tangled, _ = oracles.geometric_cable_lengths(robot, config)
        np.testing.assert_allclose(mjcf.tendon_lengths(model, data, robot), tangled, atol=1e-12)
        T = planner.tip_transform(robot, config)
        np.testing.assert_allclose(data.site("tip").xpos, T[:3, 3], atol=1e-12)
        np.testing.assert_allclose(data.site("tip").xmat.reshape(3, 3), T[:3, :3], atol=1e-12)


def _stretched(robot, config, counts):
    """The same curvature with s' = (2n / kappa) asin(kappa s / 2n) on intrinsic sections (closed form)."""
    out = np.array(config, dtype=float)
    for j, n in enumerate(counts):
        s, kappa = out[j, 0], out[j, 1]
        if kappa > 0:
            out[j, 0] = 2 * n / kappa * math.asin(kappa * s / (2 * n))
    return out


@pytest.mark.parametrize("name", INTRINSIC_MODELS)
def test_intrinsic_poses_against_their_closed_forms(name, exported):
    robot, model, data = exported[name]
    counts = mjcf.link_counts(robot)
    short = 0.0
    for config in _configs(robot):
        want = planner.section_lengths_from_configs(robot, config)  # intrinsic: tangle is the identity
        # "lengths": exact chambers, discs on the arc of the same kappa and the longer trunk s'.
        mjcf.set_pose(model, data, robot, config, intrinsic="lengths")
        np.testing.assert_allclose(mjcf.tendon_lengths(model, data, robot), want, atol=1e-12)
        stretched = _stretched(robot, config, counts)
        for j, (_, p_w) in enumerate(_oracle_discs(robot, stretched, counts)):
            np.testing.assert_allclose(data.body(mjcf.disc_name(j, counts[j])).xpos, p_w[-1], atol=1e-12)
        np.testing.assert_allclose(data.site("tip").xpos, planner.tip_position(robot, stretched), atol=1e-12)
        # "arc": discs on the planner's arc, each chamber the chord polygon s sinc(kappa s / 2n) (1 + kappa d cos).
        mjcf.set_pose(model, data, robot, config, intrinsic="arc")
        np.testing.assert_allclose(data.site("tip").xpos, planner.tip_position(robot, config), atol=1e-12)
        for j, sec in enumerate(robot.sections):
            s, kappa, phi = config[j]
            x = kappa * s / (2 * counts[j])
            polygon = s * (math.sin(x) / x if x else 1.0) * (1 + kappa * sec.radius * np.cos(sec.psi - phi))
            np.testing.assert_allclose(mjcf.tendon_lengths(model, data, robot)[j], polygon, atol=1e-12)
        short = max(short, (want - mjcf.tendon_lengths(model, data, robot)).max())
    bound = {"octarm": 2e-3, "paper-section": 6e-3}[name]  # the module docstring's figures, 10 links
    assert 0 < short < bound


def test_more_links_shrink_the_arc_pose_error_as_one_over_n_squared(robots):
    robot = robots["octarm"]
    config = _configs(robot, seed=3, count=1)[0]
    want = planner.section_lengths_from_configs(robot, config)
    errors = []
    for links in (5, 10, 20):
        options = mjcf.MjcfOptions(links=links)
        model = mjcf.build_model(robot, options)
        data = mujoco.MjData(model)
        mjcf.set_pose(model, data, robot, config, options, intrinsic="arc")
        errors.append(np.abs(want - mjcf.tendon_lengths(model, data, robot)).max())
    np.testing.assert_allclose(np.array(errors[:-1]) / np.array(errors[1:]), 4.0, rtol=0.02)


def test_mj_forward_gives_the_same_tendon_lengths_as_set_pose(exported):
    robot, model, data = exported["tendon-3s"]
    config = _configs(robot, seed=9, count=1)[0]
    mjcf.set_pose(model, data, robot, config)
    lengths = mjcf.tendon_lengths(model, data, robot)
    mujoco.mj_forward(model, data)
    np.testing.assert_array_equal(mjcf.tendon_lengths(model, data, robot), lengths)


def test_mechanics_follow_the_design_rule(robots):
    robot = robots["air-octor"]
    mech = mjcf.section_mechanics(robot)
    sec = robot.sections[0]
    tension = mjcf.MjcfOptions().design_tension
    # the design tension's moment (tension * d / 2) bends a section to kappa_max
    np.testing.assert_allclose(mech["bending_stiffness"] * planner.kappa_max(sec), tension * sec.radius / 2)
    assert mech["backbone_force"][0] > mech["backbone_force"][1] > 0  # the proximal backbone carries every cable
    heavy = mjcf.section_mechanics(robot, mjcf.MjcfOptions(gravity=9.81))
    assert np.all(heavy["backbone_force"] > mech["backbone_force"])  # sized to hold the trunk up too
    assert not mjcf.section_mechanics(robots["octarm"])["backbone_force"].any()  # chambers push and pull


def test_bad_input_is_refused_with_one_line(robots):
    robot = robots["air-octor"]
    with pytest.raises(planner.InvalidInputError, match="links: must be an integer >= 1"):
        mjcf.MjcfOptions(links=0)
    with pytest.raises(planner.InvalidInputError, match="timestep"):
        mjcf.MjcfOptions(timestep=-1e-3)
    with pytest.raises(planner.InvalidInputError, match="intrinsic: must be one of"):
        mjcf.joint_positions(robot, robot.straight_config, intrinsic="exact")
    with pytest.raises(planner.InvalidInputError, match="config"):
        mjcf.joint_positions(robot, robot.straight_config[:1])
    with pytest.raises(planner.InvalidInputError, match="more than pi"):
        mjcf.joint_positions(robot, [[0.4, 100.0, 0.0], [0.4, 0.0, 0.0]])
    with pytest.raises(planner.InvalidInputError, match="too few links"):
        mjcf.joint_positions(robots["paper-section"], [[0.3, 80.0, 0.0]], mjcf.MjcfOptions(links=5))


# ---------------------------------------------------------------------------
# continuum export-mjcf
# ---------------------------------------------------------------------------


def _run(argv):
    parser = argparse.ArgumentParser(prog="continuum")
    cli_physics.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.func(args)


def test_export_mjcf_command_writes_a_loadable_file(tmp_path, capsys):
    out = tmp_path / "robot.xml"
    assert _run(["export-mjcf", "--model", "tendon-3s", "-o", str(out), "--gravity", "9.81", "--json"]) == 0
    payload = __import__("json").loads(capsys.readouterr().out)
    model = mujoco.MjModel.from_xml_path(str(out))
    assert payload["tendons"] == model.ntendon == 9 and payload["links"] == [10, 10, 10]
    np.testing.assert_allclose(model.opt.gravity, [0, 0, -9.81])
    assert _run(["export-mjcf", "--model", "octarm", "-o", str(out), "--links", "4"]) == 0
    assert "view it: python -m mujoco.viewer" in capsys.readouterr().out
    assert mujoco.MjModel.from_xml_path(str(out)).nq == 5 * 4 * 3


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--model", "no-such-robot"], "no-such-robot"),
        (["--links", "0"], "links: must be an integer >= 1"),
        (["--timestep", "0"], "timestep: must be > 0"),
        (["-o", "/no/such/dir/robot.xml"], "does not exist; nothing was written"),
    ],
)
def test_export_mjcf_refuses_bad_input_before_writing(argv, message, tmp_path):
    out = tmp_path / "robot.xml"
    argv = ["export-mjcf", *(argv if "-o" in argv else [*argv, "-o", str(out)])]
    with pytest.raises(planner.InvalidInputError, match=message) as info:
        _run(argv)
    assert "\n" not in str(info.value)
    assert not out.exists()
