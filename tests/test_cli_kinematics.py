"""The ``continuum`` command line: fk, ik-lengths, tangle, untangle, models; text and --json output;
exit status 2 with a one-line message on bad input. Expected numbers come from closed forms and the
paper's printed Air-Octor example, not from re-running the library."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import planner
import planner.modelfile
from service.cli.main import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def run_json(capsys, *argv):
    code, out, err = run(capsys, *argv, "--json")
    assert code == 0, err
    return json.loads(out)


# ---------------------------------------------------------------------------
# fk
# ---------------------------------------------------------------------------


def test_fk_straight_robot_text_and_json(capsys):
    code, out, err = run(capsys, "fk", "--model", "air-octor", "--config", "0.3", "0", "0", "--config", "0.4", "0", "1")
    assert code == 0 and err == ""
    assert "model air-octor" in out and "proximal" in out and "distal" in out
    assert "0.73" in out  # tip z = 0.3 + 0.03 connector + 0.4
    assert "tangled" in out and "untangled" in out
    data = run_json(capsys, "fk", "--model", "air-octor", "--config", "0.3", "0", "0", "--config", "0.4", "0", "1")
    assert data["model"] == "air-octor"
    np.testing.assert_allclose(data["tip_position"], [0, 0, 0.73], atol=1e-15)
    np.testing.assert_allclose(data["tip_direction"], [0, 0, 1], atol=1e-15)
    T = np.array(data["tip_transform"])
    np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-15)
    # straight: every cable is as long as its section; distal cables also cross section 1 and the connector
    np.testing.assert_allclose(data["section_lengths"], [[0.3] * 3, [0.4] * 3], rtol=1e-15)
    np.testing.assert_allclose(data["cable_lengths"], [[0.3] * 3, [0.73] * 3], rtol=1e-15)


def test_fk_quarter_circle_and_degrees(capsys):
    s = 0.3
    r = 2 * s / math.pi
    data = run_json(capsys, "fk", "--model", "paper-section", "--config", str(s), str(1 / r), "90", "--deg")
    # eq. (15) at phi = 90 deg, kappa s = pi/2: the arc bends toward -y
    np.testing.assert_allclose(data["tip_position"], [0, -r, r], atol=1e-12)
    np.testing.assert_allclose(data["tip_direction"], [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(data["config"][0][2], math.pi / 2, rtol=1e-15)  # reported in rad
    rad = run_json(capsys, "fk", "--model", "paper-section", "--config", str(s), str(1 / r), str(math.pi / 2))
    np.testing.assert_allclose(rad["tip_transform"], data["tip_transform"], atol=1e-15)
    # intrinsic: eq. (5) lengths, cable 1 at -90 deg is on the outside for phi = -90 deg ... here phi = +90
    d = 0.01
    np.testing.assert_allclose(
        data["section_lengths"][0],
        [
            s * (1 - d / r),
            s * (1 + d / r * math.sin(math.pi / 3 + math.pi / 2)),
            s * (1 - d / r * math.cos(math.pi / 6 + math.pi / 2)),
        ],
        rtol=1e-12,
    )
    np.testing.assert_array_equal(data["cable_lengths"], data["section_lengths"])  # intrinsic: no tangling
    code, out, _ = run(capsys, "fk", "--model", "paper-section", "--config", str(s), str(1 / r), "90", "--deg")
    assert code == 0 and "90.000" in out and "theta" in out


def test_fk_shows_phi_canonical_and_says_what_was_given(capsys):
    """phi = 4 rad is 229.183 deg, outside the documented (-180, 180] deg: shown as 229.183 - 360 deg."""
    argv = ["fk", "--model", "air-octor", "--config", "0.3", "2", "4", "--config", "0.3", "1", "-3.141592653589793"]
    code, out, err = run(capsys, *argv)
    assert code == 0 and err == ""
    lines = out.splitlines()
    assert lines[2].split() == ["proximal", "0.30000", "2.00000", "-130.817", "34.377"]
    assert lines[3].split() == ["distal", "0.30000", "1.00000", "180.000", "17.189"]  # -pi is pi
    assert (
        lines[4] == "phi of proximal: given 4 rad = 229.183 deg, shown as -130.817 deg (the same shape, in (-180, 180])"
    )
    assert lines[5] == (
        "phi of distal: given -3.14159 rad = -180.000 deg, shown as 180.000 deg (the same shape, in (-180, 180])"
    )
    data = run_json(capsys, *argv)
    np.testing.assert_allclose([row[2] for row in data["config"]], [4 - 2 * math.pi, math.pi], rtol=1e-15)
    canonical = run_json(
        capsys,
        "fk",
        "--model",
        "air-octor",
        "--config",
        "0.3",
        "2",
        str(4 - 2 * math.pi),
        "--config",
        "0.3",
        "1",
        str(math.pi),
    )
    np.testing.assert_allclose(data["tip_transform"], canonical["tip_transform"], atol=1e-12)  # the same shape
    code, out, _ = run(
        capsys, "fk", "--model", "air-octor", "--config", "0.3", "2", "400", "--config", "0.3", "1", "90", "--deg"
    )
    assert "phi of proximal: given 400 deg, shown as 40.000 deg (the same shape, in (-180, 180])" in out
    assert "phi of distal" not in out  # 90 deg is canonical already


# ---------------------------------------------------------------------------
# ik-lengths, untangle, tangle with the paper's numbers
# ---------------------------------------------------------------------------

PAPER_TANGLED = [["0.358", "0.309", "0.409"], ["0.910", "0.692", "0.635"]]


def _lengths_args(rows):
    out = []
    for row in rows:
        out += ["--lengths", *row]
    return out


def test_ik_lengths_paper_proximal(capsys):
    """Paper Sec. III: (35.8, 30.9, 40.9) cm -> phi = 179 deg, kappa = 0.0358 /cm, s = 35.9 cm."""
    data = run_json(
        capsys, "ik-lengths", "--model", "air-octor", *_lengths_args([PAPER_TANGLED[0], ["0.532", "0.413", "0.306"]])
    )
    (s1, k1, p1), (s2, k2, p2) = data["config"]
    assert abs(math.degrees(p1) - 179) <= 0.5 and abs(k1 / 100 - 0.0358) <= 0.00005 and abs(s1 * 100 - 35.9) <= 0.05
    # the printed distal configuration from the printed (53.2, 41.3, 30.6) cm: -122 deg, 0.0696 /cm, 41.9 cm
    assert abs(math.degrees(p2) + 122) <= 0.5 and abs(k2 / 100 - 0.0696) <= 0.00005 and abs(s2 * 100 - 41.9) <= 0.05
    code, out, _ = run(
        capsys, "ik-lengths", "--model", "air-octor", *_lengths_args([PAPER_TANGLED[0], ["0.532", "0.413", "0.306"]])
    )
    assert code == 0 and "179.3" in out and "0.359" in out


def test_ik_lengths_equal_lengths_are_straight(capsys):
    data = run_json(capsys, "ik-lengths", "--model", "tendon-4c", *_lengths_args([["0.15"] * 4, ["0.13"] * 4]))
    np.testing.assert_array_equal(data["config"], [[0.15, 0.0, 0.0], [0.13, 0.0, 0.0]])


def test_untangle_and_tangle_paper_example(capsys):
    """The physically consistent untangle of the paper's tangled lengths: (47.2, 35.4, 24.6) cm (the
    printed (53.2, 41.3, 30.6) add the 3 cm connector instead of subtracting it), and back."""
    data = run_json(capsys, "untangle", "--model", "air-octor", *_lengths_args(PAPER_TANGLED))
    np.testing.assert_allclose(data["section_lengths"][0], [0.358, 0.309, 0.409], rtol=1e-15)
    for got, printed in zip(data["section_lengths"][1], [47.2, 35.4, 24.6]):
        assert abs(got * 100 - printed) <= 0.05
    _, k1, p1 = data["config"][0]
    assert abs(math.degrees(p1) - 179) <= 0.5 and abs(k1 / 100 - 0.0358) <= 0.00005
    np.testing.assert_allclose(data["cable_lengths"], np.array(PAPER_TANGLED, dtype=float), rtol=1e-15)
    code, out, _ = run(capsys, "untangle", "--model", "air-octor", *_lengths_args(PAPER_TANGLED))
    assert code == 0 and "0.47167" in out and "untangled" in out

    rows = [[repr(v) for v in row] for row in data["section_lengths"]]
    back = run_json(capsys, "tangle", "--model", "air-octor", *_lengths_args(rows))
    np.testing.assert_allclose(back["cable_lengths"], np.array(PAPER_TANGLED, dtype=float), rtol=1e-13)
    code, out, _ = run(capsys, "tangle", "--model", "air-octor", *_lengths_args(rows))
    assert code == 0 and "0.91000" in out and "0.63500" in out


def test_tangle_straight_tendon_3s(capsys):
    """Straight sections: cable k crosses every proximal section and connector, l = sum of lengths."""
    data = run_json(capsys, "tangle", "--model", "tendon-3s", *_lengths_args([["0.2"] * 3, ["0.18"] * 3, ["0.22"] * 3]))
    np.testing.assert_allclose(data["cable_lengths"], [[0.2] * 3, [0.39] * 3, [0.62] * 3], rtol=1e-15)


# ---------------------------------------------------------------------------
# models
# ---------------------------------------------------------------------------


def test_models_text_and_json(capsys):
    code, out, err = run(capsys, "models")
    assert code == 0 and err == ""
    lines = out.strip().splitlines()
    assert len(lines) == len(planner.available_models())
    for name, line in zip(planner.available_models(), lines):
        assert line.split()[0] == name
    assert any("tendon-4c" in line and "4 cables" in line for line in lines)
    data = run_json(capsys, "models")
    rows = {r["name"]: r for r in data["models"]}
    assert set(rows) == set(planner.available_models())
    air = rows["air-octor"]
    assert (air["sections"], air["cables"], air["actuation"]) == (2, 3, "tendon")
    assert (rows["octarm"]["sections"], rows["octarm"]["actuation"]) == (3, "intrinsic")
    assert rows["tendon-4c"]["cables"] == 4


def test_model_from_a_file_path(capsys, tmp_path):
    path = tmp_path / "one.toml"
    path.write_text(
        'name = "one"\n[[sections]]\nactuation = "intrinsic"\nradius = 0.02\ncable_angles_deg = [0.0, 120.0, 240.0]\n'
        "length_min = 0.1\nlength_max = 0.2\nvelocity_max = 1.0\nacceleration_max = 1.0\njerk_max = 1.0\n"
    )
    data = run_json(capsys, "fk", "--model", str(path), "--config", "0.15", "0", "0")
    assert data["model"] == "one"
    np.testing.assert_allclose(data["tip_position"], [0, 0, 0.15], atol=1e-15)


# ---------------------------------------------------------------------------
# bad input: exit 2, one line on stderr saying what was wrong
# ---------------------------------------------------------------------------


BAD = [
    (["fk", "--config", "0.3", "0", "0"], ["config", "2 sections", "got 1"]),
    (["fk"], ["config", "one --config per section"]),
    (["fk", "--config", "0.3", "-1", "0", "--config", "0.3", "0", "0"], ["kappa", ">= 0"]),
    (["fk", "--config", "0", "1", "0", "--config", "0.3", "0", "0"], ["s must be > 0"]),
    (["fk", "--config", "nan", "1", "0", "--config", "0.3", "0", "0"], ["finite"]),
    (["fk", "--config", "0.3", "inf", "0", "--config", "0.3", "0", "0"], ["finite"]),
    (
        [
            "fk",
            "--model",
            "octarm",
            "--config",
            "0.3",
            "60",
            "1.57",
            "--config",
            "0.3",
            "0",
            "0",
            "--config",
            "0.3",
            "0",
            "0",
        ],
        ["length <= 0"],
    ),
    (["fk", "--model", "no-such-robot", "--config", "0.3", "0", "0"], ["no-such-robot", "no such model"]),
    (
        ["fk", "--config", "0.36", "3.58", "178.8", "--config", "0.42", "6.96", "-2.13"],
        ["178.8 rad is more than a full turn", "looks like degrees? give --deg"],
    ),
    (["ik-lengths", "--lengths", "0.3", "0.3", "--lengths", "0.3", "0.3", "0.3"], ["lengths", "3 numbers"]),
    (["ik-lengths", "--lengths", "0.3", "-0.3", "0.3", "--lengths", "0.3", "0.3", "0.3"], ["lengths", "> 0"]),
    (["ik-lengths", "--lengths", "0.01", "2.0", "2.0", "--lengths", "0.3", "0.3", "0.3"], ["lengths", "too large"]),
    (["ik-lengths"], ["lengths", "per section"]),
    (["tangle", "--lengths", "0.3", "0.3", "0.3"], ["lengths", "2 sections"]),
    (["tangle", "--lengths", "0.3", "0.3", "0", "--lengths", "0.3", "0.3", "0.3"], ["section_lengths", "> 0"]),
    (
        ["untangle", "--lengths", "0.3", "0.3", "0.3", "--lengths", "0.3", "0.3", "0.3"],
        ["take more cable than was measured"],
    ),
    (
        ["untangle", "--model", "tendon-4c", "--lengths", "0.15", "0.15", "0.15", "--lengths", "0.3", "0.3", "0.3"],
        ["4 numbers"],
    ),
]


@pytest.mark.parametrize(("argv", "words"), BAD, ids=[" ".join(a[:3]) for a, _ in BAD])
def test_bad_input_exits_2_with_one_line(capsys, argv, words):
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"continuum {argv[0]}: error: ")
    for w in words:
        assert w in lines[0], (w, lines[0])


def test_argparse_errors_exit_2(capsys):
    for argv in (
        ["fk", "--config", "a", "b", "c"],
        ["fk", "--config", "0.3", "1"],
        ["no-such-command"],
        ["fk", "--bogus"],
    ):
        with pytest.raises(SystemExit) as info:
            main(argv)
        assert info.value.code == 2
        _, err = capsys.readouterr()
        assert "error:" in err


def test_no_command_prints_help_and_exits_2(capsys):
    code, out, _ = run(capsys)
    assert code == 2
    assert "usage: continuum" in out and "fk" in out and "untangle" in out


def test_degrees_with_deg_and_radians_without_give_the_same_shape(capsys):
    deg = run_json(capsys, "fk", "--config", "0.36", "3.58", "178.8", "--config", "0.42", "6.96", "-122", "--deg")
    rad = run_json(
        capsys,
        "fk",
        "--config",
        "0.36",
        "3.58",
        str(math.radians(178.8)),
        "--config",
        "0.42",
        "6.96",
        str(math.radians(-122)),
    )
    np.testing.assert_allclose(deg["tip_transform"], rad["tip_transform"], atol=1e-15)


def test_lengths_outside_their_box_are_said_so(capsys):
    code, out, err = run(capsys, "tangle", "--lengths", "0.3", "0.3", "0.6", "--lengths", "0.3", "0.3", "0.3")
    assert code == 0 and "cable lengths at the actuators" in out
    assert "warning" in err and "section 1 length 3" in err and "> limit 0.55 m" in err
    code, out, err = run(capsys, "tangle", "--lengths", "0.3", "0.3", "0.3", "--lengths", "0.3", "0.3", "0.3")
    assert code == 0 and err == ""
    code, _, err = run(capsys, "untangle", "--lengths", ".358", ".309", ".409", "--lengths", "1.3", "1.2", "1.2")
    assert code == 0 and "section 2 actuator 1" in err and "> limit 1.15 m" in err


def test_version_and_every_printing_command_takes_json(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"continuum {planner.__version__}"
    for argv in (["models"], ["limits"], ["check-model", "octarm"]):
        data = run_json(capsys, *argv)
        assert isinstance(data, dict), argv


def test_check_model_prints_the_derived_limits_and_warns_on_slips(capsys, tmp_path):
    code, out, err = run(capsys, "check-model", "air-octor")
    assert code == 0, err
    assert "kappa_max" in out and "tangled lengths at the actuators" in out and "rate limits" in out
    assert "no warnings" in out
    text = (planner.modelfile.models_dir() / "air-octor.toml").read_text().replace("radius = 0.045", "radius = 45")
    mm = tmp_path / "mm.toml"
    mm.write_text(text)
    code, out, _ = run(capsys, "check-model", str(mm))
    assert code == 1 and "[defaults].radius = 45" in out and "looks like mm (0.045 m)" in out
    # everywhere else the file is refused unless --force
    code, _, err = run(capsys, "fk", "--model", str(mm), "--config", "0.3", "0", "0", "--config", "0.3", "0", "0")
    assert code == 2 and "looks like mm" in err and "--force" in err
    code, _, _ = run(
        capsys, "fk", "--model", str(mm), "--force", "--config", "0.3", "0", "0", "--config", "0.3", "0", "0"
    )
    assert code == 0
    empty = tmp_path / "empty.toml"
    empty.write_text(
        text.replace("radius = 45", "radius = 0.045").replace("actuator_min = 0.45", "actuator_min = 1.11")
    )
    code, _, err = run(capsys, "check-model", str(empty))
    assert code == 2 and "rest pose" in err


def test_check_model_names_a_section_in_millimetres_not_the_travel_it_breaks(capsys, tmp_path):
    text = (planner.modelfile.models_dir() / "air-octor.toml").read_text()
    mm = tmp_path / "mm.toml"
    mm.write_text(text.replace('name = "proximal"\n', 'name = "proximal"\nlength_min = 220\nlength_max = 550\n'))
    code, out, err = run(capsys, "check-model", str(mm))
    assert code == 2 and out == ""
    assert err == (
        "continuum check-model: error: section 1 (proximal) length_min = 220 is outside the plausible range "
        "0.005..5 m of a continuum robot: looks like mm (0.22 m) or cm (2.2 m); lengths are in metres (also out of "
        "range: section 1 (proximal) length_max = 550); fix that first (it probably causes this: model air-octor: "
        "section 2 (distal): the feasible set is empty: its actuator travel [0.45, 1.15] m lies outside every "
        "tangled length its cables can have with the sections inside their length boxes ([110.2, 660.6] m); fix "
        "actuator_min/actuator_max)\n"
    )
    # every other command refuses the file, naming the field as the file has it
    code, _, err = run(capsys, "fk", "--model", str(mm), "--config", "0.3", "0", "0", "--config", "0.3", "0", "0")
    assert code == 2 and err == (
        f"continuum fk: error: {mm}: sections[0].length_min = 220 is outside the plausible range 0.005..5 m of a "
        "continuum robot: looks like mm (0.22 m) or cm (2.2 m); lengths are in metres (also out of range: "
        "sections[0].length_max = 550) (pass --force / allow_implausible=True to load it anyway)\n"
    )


@pytest.mark.slow
def test_check_model_prints_the_reach_the_actuator_travel_allows(capsys, tmp_path):
    """The template with 0.355 m sections and a 0.03 m connector reaches 0.74 m at length_max, but the distal
    cables' travel (at most 0.70 m at the actuators) stops the straight tip at 0.70 m: that is printed."""
    text = (planner.modelfile.models_dir() / "TEMPLATE.toml").read_text()
    text = text.replace("length_max = 0.55 ", "length_max = 0.355").replace(
        "actuator_max = 1.15 ", "actuator_max = 0.70 "
    )
    capped = tmp_path / "capped.toml"
    capped.write_text(text)
    code, out, err = run(capsys, "check-model", str(capped))
    assert code == 0, err
    assert out.splitlines()[0] == (
        f"model my-robot ({capped}): 2 tendon sections, 3 cables each; reach 0.7 m (the actuator travel limits "
        "stop the straight tip there; 0.74 m with every section at length_max)"
    )
    data = run_json(capsys, "check-model", str(capped))
    # independently: the tallest of a grid of straight shapes that planner.limit_violations accepts
    robot = planner.load_robot(str(capped))
    step = 0.0025
    grid = np.arange(robot.length_min[0], robot.length_max[0] + 1e-12, step)
    heights = []
    for s1 in grid:
        for s2 in grid:
            config = np.array([[s1, 0.0, 0.0], [s2, 0.0, 0.0]])
            heights.append((float(planner.tip_position(robot, config)[2]), config))
    heights.sort(key=lambda item: -item[0])
    tallest = next(
        h
        for h, c in heights
        if not planner.limit_violations(robot, planner.tangle(robot, planner.section_lengths_from_configs(robot, c)))
    )
    assert tallest == pytest.approx(0.70, abs=1e-9)  # the grid holds shapes on the cap
    assert data["reach"] == pytest.approx(tallest, abs=1e-12) and data["reach_at_length_max"] == pytest.approx(0.74)
    tip = planner.tip_position(robot, np.column_stack([data["reach_section_lengths"], [0.0, 0.0], [0.0, 0.0]]))
    assert tip[2] == pytest.approx(0.70, abs=1e-12)
    # and a shipped model without a binding travel limit keeps its length_max reach, said plainly
    code, out, _ = run(capsys, "check-model", "tendon-3s")
    assert code == 0 and out.splitlines()[0].endswith("3 tendon sections, 3 cables each; reach 0.77 m")
