"""Model files: every shipped model loads with the documented values; every bad file is refused with
an InvalidInputError whose message names the file and the offending field."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

import planner
from planner import InvalidInputError, Section, load_model, model_from_dict
from planner.modelfile import models_dir

ALL_MODELS = planner.available_models()

GOOD = """\
name = "tmp-robot"
description = "test model"

[defaults]
actuation = "tendon"
radius = 0.02
guides = 6
length_min = 0.15
length_max = 0.25
velocity_max = 0.05
acceleration_max = 0.25
jerk_max = 2.5

[[sections]]
name = "proximal"
cable_angles_deg = [-90.0, 30.0, 150.0]
connector = 0.01

[[sections]]
name = "distal"
cable_angles_deg = [-150.0, -30.0, 90.0]
actuator_min = 0.3
actuator_max = 0.5
"""


def write(tmp_path, text, name="robot.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_shipped_model_list():
    assert set(ALL_MODELS) >= {"air-octor", "octarm", "paper-section", "tendon-3s", "tendon-4c"}
    assert ALL_MODELS == sorted(ALL_MODELS)
    assert all((models_dir() / f"{n}.toml").is_file() for n in ALL_MODELS)


@pytest.mark.parametrize("name", ALL_MODELS)
def test_every_shipped_model_loads(name):
    model = load_model(name)
    assert model.name == name
    assert model.source.endswith(f"{name}.toml")
    assert model.n_sections == len(model.sections) >= 1
    assert model.n_cables >= 3
    for sec in model.sections:
        assert sec.n_cables == model.n_cables
        assert 0 < sec.length_min < sec.length_max
        assert sec.radius > 0 and sec.connector >= 0
        assert sec.is_tendon == (sec.guides is not None)
        gaps = np.diff(np.sort(np.mod(sec.psi, 2 * np.pi)))
        np.testing.assert_allclose(gaps, 2 * np.pi / sec.n_cables, atol=1e-9)
    np.testing.assert_array_equal(model.length_min, [s.length_min for s in model.sections])
    np.testing.assert_array_equal(model.length_max, [s.length_max for s in model.sections])
    straight = model.straight_config()
    assert straight.shape == (model.n_sections, 3)
    np.testing.assert_allclose(straight[:, 0], (model.length_min + model.length_max) / 2)
    np.testing.assert_array_equal(straight[:, 1:], 0.0)
    # loading by path gives an equal model
    assert load_model(models_dir() / f"{name}.toml") == model


def test_air_octor_values_from_the_paper():
    """Sec. III: d = 4.5 cm, n = 8, 3 cm connector, distal cables rotated -60 deg."""
    m = load_model("air-octor")
    assert m.is_tendon and m.n_sections == 2 and m.n_cables == 3
    prox, dist = m.sections
    assert (prox.radius, prox.guides, prox.connector) == (0.045, 8, 0.03)
    assert (dist.radius, dist.guides) == (0.045, 8)
    np.testing.assert_allclose(np.degrees(prox.psi), [-90, 30, 150])
    np.testing.assert_allclose(np.degrees(dist.psi), [-150, -30, 90])
    # the paper's example fits the length box
    for lengths in ([35.8, 30.9, 40.9], [47.2, 35.4, 24.6]):
        assert all(prox.length_min <= v / 100 <= prox.length_max for v in lengths)


def test_other_shipped_values():
    p = load_model("paper-section")
    assert (p.n_sections, p.sections[0].radius, p.sections[0].length_min, p.sections[0].length_max) == (
        1,
        0.01,
        0.25,
        0.35,
    )
    assert not p.is_tendon and p.sections[0].guides is None
    t4 = load_model("tendon-4c")
    assert t4.n_cables == 4
    np.testing.assert_allclose(np.degrees(t4.sections[1].psi) - np.degrees(t4.sections[0].psi), 45)
    t3 = load_model("tendon-3s")
    np.testing.assert_allclose(np.diff(np.degrees([s.psi[0] for s in t3.sections])), [-40, -40])
    assert [s.connector for s in t3.sections] == [0.01, 0.01, 0.0]
    o = load_model("octarm")
    assert not o.is_tendon and o.n_sections == 3
    assert o.sections[2].connector == 0.0 and o.sections[0].connector == 0.015


def test_good_temp_file_loads_and_merges_defaults(tmp_path):
    path = write(tmp_path, GOOD)
    m = load_model(path)
    assert m.name == "tmp-robot" and m.description == "test model" and m.source == str(path)
    assert [s.name for s in m.sections] == ["proximal", "distal"]
    assert all(s.radius == 0.02 and s.guides == 6 for s in m.sections)
    assert m.sections[0].connector == 0.01 and m.sections[1].connector == 0.0
    assert (m.sections[0].actuator_min, m.sections[1].actuator_min) == (None, 0.3)
    np.testing.assert_allclose(m.sections[1].psi, np.radians([-150, -30, 90]))
    # radians work too; a section may override a default
    text = GOOD.replace(
        "cable_angles_deg = [-90.0, 30.0, 150.0]",
        f"cable_angles = [{-math.pi / 2}, {math.pi / 6}, {5 * math.pi / 6}]\nradius = 0.03",
    )
    m2 = load_model(write(tmp_path, text, "r2.toml"))
    np.testing.assert_allclose(m2.sections[0].psi, m.sections[0].psi)
    assert m2.sections[0].radius == 0.03 and m2.sections[1].radius == 0.02
    # the default section name
    m3 = load_model(write(tmp_path, GOOD.replace('name = "distal"\n', ""), "r3.toml"))
    assert m3.sections[1].name == "section 2"
    # the trunk radius: the cable radius unless given
    assert m.sections[0].trunk_radius is None and m.sections[0].outer_radius == 0.02
    m4 = load_model(
        write(tmp_path, GOOD.replace('name = "distal"\n', 'name = "distal"\ntrunk_radius = 0.05\n'), "r4.toml")
    )
    assert m4.sections[1].outer_radius == 0.05 and m4.sections[0].outer_radius == 0.02
    for bad in ("0", "-0.01", '"thick"'):
        with pytest.raises(InvalidInputError, match="trunk_radius"):
            load_model(
                write(
                    tmp_path, GOOD.replace('name = "distal"\n', f'name = "distal"\ntrunk_radius = {bad}\n'), "r5.toml"
                )
            )


def _drop_line(text, start):
    lines = text.splitlines(keepends=True)
    hits = [i for i, line in enumerate(lines) if line.startswith(start)]
    assert hits, start
    del lines[hits[0]]
    return "".join(lines)


BAD_CASES = [
    # (description, transform of GOOD, words that must appear besides the file name)
    ("missing top name", lambda t: _drop_line(t, 'name = "tmp-robot"'), ["name", "missing"]),
    ("missing sections", lambda t: t[: t.index("[[sections]]")], ["sections", "missing"]),
    ("missing radius", lambda t: _drop_line(t, "radius"), ["sections[0].radius", "missing"]),
    ("missing actuation", lambda t: _drop_line(t, "actuation"), ["sections[0].actuation", "missing"]),
    ("missing jerk", lambda t: _drop_line(t, "jerk_max"), ["jerk_max", "missing"]),
    (
        "missing cable angles",
        lambda t: t.replace("cable_angles_deg = [-150.0, -30.0, 90.0]\n", ""),
        ["sections[1].cable_angles"],
    ),
    (
        "both angle keys",
        lambda t: t.replace("connector = 0.01", "connector = 0.01\ncable_angles = [0.0, 2.0, 4.0]"),
        ["sections[0].cable_angles", "exactly one"],
    ),
    ("radius string", lambda t: t.replace("radius = 0.02", 'radius = "big"'), ["radius", "number", "str"]),
    ("radius bool", lambda t: t.replace("radius = 0.02", "radius = true"), ["radius", "number"]),
    ("name not string", lambda t: t.replace('name = "tmp-robot"', "name = 5"), ["name", "string"]),
    ("bad model name", lambda t: t.replace('name = "tmp-robot"', 'name = "has space"'), ["name"]),
    (
        "description not string",
        lambda t: t.replace('description = "test model"', "description = 3"),
        ["description", "string"],
    ),
    ("section name not string", lambda t: t.replace('name = "distal"', "name = 3"), ["sections[1].name", "string"]),
    (
        "actuation not string",
        lambda t: t.replace('actuation = "tendon"', "actuation = 1"),
        ["[defaults].actuation", "string"],
    ),
    (
        "unknown actuation",
        lambda t: t.replace('actuation = "tendon"', 'actuation = "magic"'),
        ["[defaults].actuation", "magic"],
    ),
    ("old key kind", lambda t: t.replace('actuation = "tendon"', 'kind = "tendon"'), ["kind", "actuation"]),
    ("guides float", lambda t: t.replace("guides = 6", "guides = 6.5"), ["guides", "integer"]),
    ("guides zero", lambda t: t.replace("guides = 6", "guides = 0"), ["guides", ">= 1"]),
    (
        "angles not numbers",
        lambda t: t.replace("[-90.0, 30.0, 150.0]", '["a", "b", "c"]'),
        ["sections[0].cable_angles_deg", "numbers"],
    ),
    ("angles not array", lambda t: t.replace("[-90.0, 30.0, 150.0]", "90.0"), ["cable_angles_deg", "array"]),
    ("zero radius", lambda t: t.replace("radius = 0.02", "radius = 0.0"), ["radius", "> 0"]),
    ("negative radius", lambda t: t.replace("radius = 0.02", "radius = -0.02"), ["radius", "> 0"]),
    ("nan radius", lambda t: t.replace("radius = 0.02", "radius = nan"), ["radius", "finite"]),
    ("inf length", lambda t: t.replace("length_max = 0.25", "length_max = inf"), ["length_max", "finite"]),
    ("zero velocity", lambda t: t.replace("velocity_max = 0.05", "velocity_max = 0"), ["velocity_max", "> 0"]),
    (
        "negative accel",
        lambda t: t.replace("acceleration_max = 0.25", "acceleration_max = -1.0"),
        ["acceleration_max", "> 0"],
    ),
    ("min equals max", lambda t: t.replace("length_min = 0.15", "length_min = 0.25"), ["length_min", "length_max"]),
    ("min above max", lambda t: t.replace("length_min = 0.15", "length_min = 0.3"), ["length_min", "length_max"]),
    (
        "negative connector",
        lambda t: t.replace("connector = 0.01", "connector = -0.01"),
        ["sections[0].connector", ">= 0"],
    ),
    (
        "actuator min >= max",
        lambda t: t.replace("actuator_min = 0.3", "actuator_min = 0.6"),
        ["sections[1].actuator_min", "actuator_max"],
    ),
    (
        "actuator zero",
        lambda t: t.replace("actuator_min = 0.3", "actuator_min = 0.0"),
        ["sections[1].actuator_min", "> 0"],
    ),
    (
        "unequal spacing",
        lambda t: t.replace("[-90.0, 30.0, 150.0]", "[-90.0, 30.0, 140.0]"),
        ["sections[0].cable_angles", "equally spaced"],
    ),
    (
        "two cables",
        lambda t: t.replace("[-90.0, 30.0, 150.0]", "[0.0, 180.0]"),
        ["sections[0].cable_angles", "at least 3"],
    ),
    (
        "duplicate cable",
        lambda t: t.replace("[-90.0, 30.0, 150.0]", "[-90.0, 30.0, 30.0]"),
        ["sections[0].cable_angles"],
    ),
    (
        "nan angle",
        lambda t: t.replace("[-90.0, 30.0, 150.0]", "[-90.0, nan, 150.0]"),
        ["sections[0].cable_angles", "finite"],
    ),
    (
        "cable counts differ",
        lambda t: t.replace("[-150.0, -30.0, 90.0]", "[0.0, 90.0, 180.0, 270.0]"),
        ["sections", "same number of cables"],
    ),
    ("unknown top key", lambda t: "colour = 1\n" + t, ["colour", "unknown"]),
    (
        "unknown section key",
        lambda t: t.replace("connector = 0.01", "connector = 0.01\nstiffness = 3.0"),
        ["sections[0].stiffness", "unknown"],
    ),
    (
        "unknown default key",
        lambda t: t.replace("guides = 6", "guides = 6\nmass = 1.0"),
        ["[defaults].mass", "unknown"],
    ),
    (
        "mixed kinds",
        lambda t: t.replace('name = "distal"', 'name = "distal"\nactuation = "intrinsic"\nguides = 0').replace(
            "actuator_min = 0.3\nactuator_max = 0.5\n", ""
        ),
        ["sections[1].guides"],
    ),
    ("sections not array", lambda t: "sections = 3\n" + t[: t.index("[[sections]]")], ["sections", "array of tables"]),
    ("sections empty", lambda t: "sections = []\n" + t[: t.index("[[sections]]")], ["sections", "non-empty"]),
    ("section not table", lambda t: "sections = [1, 2]\n" + t[: t.index("[[sections]]")], ["sections[0]", "table"]),
    ("defaults not table", lambda t: t.replace("[defaults]", "defaults = 3\n[dummy]"), ["defaults"]),
]


@pytest.mark.parametrize(("label", "transform", "words"), BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_model_files_raise_naming_file_and_field(tmp_path, label, transform, words):
    path = write(tmp_path, transform(GOOD), "bad-model.toml")
    with pytest.raises(InvalidInputError) as info:
        load_model(path)
    message = str(info.value)
    assert str(path) in message, message
    for w in words:
        assert w in message, (label, message)
    assert "\n" not in message


def test_mixed_section_actuations(tmp_path):
    intrinsic = """
name = "mixed"
[[sections]]
actuation = "tendon"
guides = 4
radius = 0.02
cable_angles_deg = [0.0, 120.0, 240.0]
length_min = 0.1
length_max = 0.2
velocity_max = 1.0
acceleration_max = 1.0
jerk_max = 1.0

[[sections]]
actuation = "intrinsic"
radius = 0.02
cable_angles_deg = [0.0, 120.0, 240.0]
length_min = 0.1
length_max = 0.2
velocity_max = 1.0
acceleration_max = 1.0
jerk_max = 1.0
"""
    path = write(tmp_path, intrinsic, "mixed.toml")
    with pytest.raises(InvalidInputError) as info:
        load_model(path)
    assert str(path) in str(info.value)
    assert "sections" in str(info.value) and "one actuation" in str(info.value)


def test_intrinsic_section_field_rules(tmp_path):
    base = """
name = "intr"
[[sections]]
actuation = "intrinsic"
radius = 0.02
cable_angles_deg = [0.0, 120.0, 240.0]
length_min = 0.1
length_max = 0.2
velocity_max = 1.0
acceleration_max = 1.0
jerk_max = 1.0
"""
    assert not load_model(write(tmp_path, base, "ok.toml")).is_tendon
    for extra, field in [("guides = 8", "guides"), ("actuator_max = 0.5", "actuator_min/actuator_max")]:
        path = write(tmp_path, base + extra + "\n", "intr.toml")
        with pytest.raises(InvalidInputError) as info:
            load_model(path)
        assert str(path) in str(info.value) and f"sections[0].{field}" in str(info.value), str(info.value)
    path = write(tmp_path, base.replace('actuation = "intrinsic"', 'actuation = "tendon"'), "noguides.toml")
    with pytest.raises(InvalidInputError, match=re.escape("sections[0].guides")):
        load_model(path)


@pytest.mark.parametrize(
    "text",
    ["name = ", 'name = "x"\n[[sections]\n', "= 3", 'name = "x"\nname = "y"\n', "[[sections]]\nradius = 0.0.1\n"],
)
def test_bad_toml_syntax(tmp_path, text):
    path = write(tmp_path, text, "syntax.toml")
    with pytest.raises(InvalidInputError) as info:
        load_model(path)
    assert str(path) in str(info.value) and "not valid TOML" in str(info.value)


def test_non_utf8_file(tmp_path):
    path = tmp_path / "binary.toml"
    path.write_bytes(b"\xff\xfe\x00name = 1")
    with pytest.raises(InvalidInputError) as info:
        load_model(path)
    assert str(path) in str(info.value) and "not valid TOML" in str(info.value)


def test_nonexistent_file_and_unknown_name(tmp_path):
    missing = tmp_path / "nope.toml"
    with pytest.raises(InvalidInputError) as info:
        load_model(missing)
    assert str(missing) in str(info.value) and "no such model file" in str(info.value)
    with pytest.raises(InvalidInputError) as info:
        load_model("no-such-robot")
    message = str(info.value)
    assert "no-such-robot" in message
    assert all(n in message for n in ALL_MODELS)  # it lists what is available
    with pytest.raises(InvalidInputError, match="no such model file"):
        load_model(tmp_path)  # a directory is not a model file


def test_model_from_dict_and_section_validation():
    with pytest.raises(InvalidInputError, match="model: expected a table"):
        model_from_dict([1, 2])
    good = dict(
        actuation="tendon",
        radius=0.02,
        cable_angles=(0.0, 2 * math.pi / 3, 4 * math.pi / 3),
        length_min=0.1,
        length_max=0.2,
        velocity_max=1.0,
        acceleration_max=1.0,
        jerk_max=1.0,
        guides=5,
    )
    Section(**good)
    for key, value, words in [
        ("guides", True, "guides"),
        ("guides", None, "guides"),
        ("radius", float("nan"), "radius"),
        ("actuation", "x", "actuation"),
        ("connector", float("inf"), "connector"),
        ("cable_angles", (0.0, 1.0, 2.0), "equally spaced"),
    ]:
        with pytest.raises(InvalidInputError, match=words):
            Section(**{**good, key: value})
    sec = Section(**good)
    with pytest.raises(InvalidInputError, match="at least one section"):
        planner.RobotModel(name="x", sections=())
    with pytest.raises(InvalidInputError, match="Section"):
        planner.RobotModel(name="x", sections=(1,))
    with pytest.raises(InvalidInputError, match="name"):
        planner.RobotModel(name="", sections=(sec,))
    # equally spaced in any order and any wrap works; 4 and 5 cables too
    Section(**{**good, "cable_angles": (4 * math.pi / 3 - 2 * math.pi, 0.0, 2 * math.pi / 3 + 4 * math.pi)})
    Section(**{**good, "cable_angles": tuple(math.radians(a) for a in (45, 135, 225, 315))})
    Section(**{**good, "cable_angles": tuple(2 * math.pi * i / 5 for i in range(5))})
    with pytest.raises(InvalidInputError, match="equally spaced"):
        Section(**{**good, "cable_angles": tuple(math.radians(a) for a in (0, 90, 180, 260))})


def test_values_inherited_from_defaults_are_named_as_defaults(tmp_path):
    path = write(tmp_path, GOOD.replace("radius = 0.02", "radius = -0.02"), "defaults.toml")
    with pytest.raises(InvalidInputError, match=re.escape("[defaults].radius")):
        load_model(path)
    # the same value set in the section itself is named by the section
    text = GOOD.replace('name = "distal"', 'name = "distal"\nradius = -0.02')
    with pytest.raises(InvalidInputError, match=re.escape("sections[1].radius")):
        load_model(write(tmp_path, text, "own.toml"))


@pytest.mark.parametrize(
    ("old", "new", "field", "hint"),
    [
        ("radius = 0.02", "radius = 45", "[defaults].radius", "looks like mm (0.045 m)"),
        ("length_min = 0.15\nlength_max = 0.25", "length_min = 150\nlength_max = 250", "[defaults].length_min", "mm"),
        ("radius = 0.02", "radius = 2.0", "[defaults].radius", "mm (0.002 m) or cm (0.02 m); lengths are in metres"),
        ("connector = 0.01", "connector = 10.0", "sections[0].connector", "mm (0.01 m)"),
        ("velocity_max = 0.05", "velocity_max = 50.0", "[defaults].velocity_max", "mm/s (0.05 m/s)"),
        ('name = "distal"', 'name = "distal"\ntrunk_radius = 60.0', "sections[1].trunk_radius", "mm (0.06 m)"),
    ],
)
def test_implausible_si_values_are_refused_with_the_unit_they_look_like(tmp_path, old, new, field, hint):
    path = write(tmp_path, GOOD.replace(old, new), "mm.toml")
    with pytest.raises(InvalidInputError) as info:
        load_model(path)
    message = str(info.value)
    assert field in message and hint in message and "allow_implausible" in message, message
    model = load_model(path, allow_implausible=True)  # loads when the user insists
    assert planner.plausibility_warnings(model) != []


def test_a_section_in_millimetres_is_named_as_such_before_any_check_that_combines_values(tmp_path):
    # the proximal section in mm: the distal section's actuator travel can no longer be met, which is what
    # the user was told ("fix actuator_min/actuator_max") when the model was loaded anyway
    mm = GOOD.replace('name = "proximal"\n', 'name = "proximal"\nlength_min = 150\nlength_max = 250\n')
    path = write(tmp_path, mm, "mm.toml")
    with pytest.raises(InvalidInputError) as info:
        load_model(path)
    assert str(info.value) == (
        f"{path}: sections[0].length_min = 150 is outside the plausible range 0.005..5 m of a continuum robot: "
        "looks like mm (0.15 m) or cm (1.5 m); lengths are in metres (also out of range: sections[0].length_max "
        "= 250) (pass --force / allow_implausible=True to load it anyway)"
    )
    model = load_model(path, allow_implausible=True)
    with pytest.raises(InvalidInputError) as info:
        planner.Robot(model)  # the derived check still fails, but the slip is named first
    assert str(info.value) == (
        "section 1 (proximal) length_min = 150 is outside the plausible range 0.005..5 m of a continuum robot: "
        "looks like mm (0.15 m) or cm (1.5 m); lengths are in metres (also out of range: section 1 (proximal) "
        "length_max = 250); fix that first (it probably causes this: model tmp-robot: section 2 (distal): the "
        "feasible set is empty: its actuator travel [0.3, 0.5] m lies outside every tangled length its cables can "
        "have with the sections inside their length boxes ([116.8, 283.6] m); fix actuator_min/actuator_max)"
    )
    # one value in mm: named on its own, before length_min < length_max (which it breaks) is checked
    one = GOOD.replace('name = "proximal"\n', 'name = "proximal"\nlength_min = 150\n')
    path = write(tmp_path, one, "one.toml")
    with pytest.raises(InvalidInputError) as info:
        load_model(path)
    assert str(info.value) == (
        f"{path}: sections[0].length_min = 150 is outside the plausible range 0.005..5 m of a continuum robot: "
        "looks like mm (0.15 m) or cm (1.5 m); lengths are in metres (pass --force / allow_implausible=True to "
        "load it anyway)"
    )
    with pytest.raises(InvalidInputError) as info:
        load_model(path, allow_implausible=True)
    assert str(info.value) == (
        f"{path}: sections[0].length_min = 150 is outside the plausible range 0.005..5 m of a continuum robot: "
        "looks like mm (0.15 m) or cm (1.5 m); lengths are in metres; fix that first (it probably causes this: "
        "sections[0].length_min: must be < length_max, got length_min=150.0 >= length_max=0.25)"
    )


def test_degrees_under_the_radians_key_say_so(tmp_path):
    path = write(tmp_path, GOOD.replace("cable_angles_deg = [-150.0", "cable_angles = [-150.0"), "deg.toml")
    with pytest.raises(InvalidInputError) as info:
        load_model(path)
    assert str(info.value) == (
        f"{path}: sections[1].cable_angles: these look like degrees: use cable_angles_deg (got [-150.0, -30.0, "
        "90.0] rad: more than a full turn, and not equally spaced in rad)"
    )
    text = GOOD.replace("cable_angles_deg = [-90.0, 30.0, 150.0]\n", "").replace(
        "[defaults]\n", "[defaults]\ncable_angles = [-90.0, 30.0, 150.0]\n"
    )
    with pytest.raises(InvalidInputError, match=re.escape("[defaults].cable_angles: these look like degrees")):
        load_model(write(tmp_path, text, "deg-defaults.toml"))
    # a Section built in Python: the same hint, with what to do there
    good = dict(
        actuation="tendon",
        radius=0.02,
        length_min=0.15,
        length_max=0.25,
        velocity_max=0.05,
        acceleration_max=0.25,
        jerk_max=2.5,
        guides=6,
    )
    with pytest.raises(InvalidInputError) as info:
        Section(**good, cable_angles=(0.0, 120.0, 240.0))
    assert str(info.value) == (
        "cable_angles: these look like degrees: give them in rad (math.radians) (got [0.0, 120.0, 240.0] rad: more "
        "than a full turn, and not equally spaced in rad)"
    )
    # angles within a full turn that are not equally spaced are not called degrees
    with pytest.raises(InvalidInputError, match=re.escape("equally spaced (120 deg apart), got gaps of")):
        Section(**good, cable_angles=(0.0, 1.0, 2.0))


def test_shipped_models_are_plausible():
    for name in ALL_MODELS:
        assert planner.plausibility_warnings(load_model(name)) == [], name


def test_a_model_whose_limits_admit_no_shape_is_refused_at_robot_construction(tmp_path):
    # the distal cables can only be 0.15 + 0.01 + 0.15 .. 0.25 + 0.01 + 0.25 m long at the actuator
    path = write(
        tmp_path, GOOD.replace("actuator_min = 0.3\nactuator_max = 0.5", "actuator_min = 0.8\nactuator_max = 0.9")
    )
    model = load_model(path)
    with pytest.raises(InvalidInputError, match="feasible set is empty") as info:
        planner.Robot(model)
    assert "section 2" in str(info.value) and "actuator" in str(info.value)
    # travel that admits shapes but not the straight rest pose: said so
    path = write(
        tmp_path, GOOD.replace("actuator_min = 0.3\nactuator_max = 0.5", "actuator_min = 0.46\nactuator_max = 0.5")
    )
    with pytest.raises(InvalidInputError, match="rest pose"):
        planner.Robot(load_model(path))


def test_a_bare_shipped_name_never_picks_up_a_local_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "octarm").write_text("not a model")
    assert load_model("octarm").name == "octarm"
    with pytest.raises(InvalidInputError, match="not valid TOML"):
        load_model("./octarm")
