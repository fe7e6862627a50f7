"""MuJoCo (MJCF) export of a robot: rigid links, half-angle bending joints, guide discs and spatial tendons.

The exported model discretises every section into a chain of ``n`` rigid links, one per guide
spacing (``section.guides`` for tendon sections, :attr:`MjcfOptions.links` for intrinsic ones).
Span ``i`` of a section (between guide discs ``i - 1`` and ``i``) is

    disc i-1 --[hinge x, hinge y]--> link (a rigid rod along the chord)
             --[slide z, hinge y, hinge x]--> disc i

with the same two angles ``(a, b)`` in both two-axis joints. ``Rx(a) Ry(b)`` tilts the link onto
the chord and the palindrome ``Rx(a) Ry(b) Ry(b) Rx(a)`` is a rotation about an axis in the disc
plane, so the discs do not twist: for ``Rx(a) Ry(b) = Rot(u, g) Rz(t)`` (``u`` in the disc plane)
the distal joint is ``Rz(-t) Rot(u, g)``. With ``g = kappa s / 2n`` about ``u = (sin phi, -cos phi,
0)`` and the chord ``2 sin(g) / kappa`` every disc sits on the arc at arc length ``s i / n``,
perpendicular to it, turned rigidly about the centre of curvature: the planner's guide-disc model
exactly. Each disc carries one site per cable passing through it, at the section's radius ``d`` and
the cable's angle ``psi`` (the common no-twist frame, the same angle in every disc); a cable is a
spatial tendon from the base disc through every disc of every section up to its own end disc (the
tangle), through the rigid connectors. Its length is the polygon of chords between the holes, which
for a tendon section is the planner's ``s sinc(kappa s / 2n) (1 + kappa d cos(psi - phi))``.

Intrinsic sections (``guides = None``) have continuous chambers, ``s (1 + kappa d cos(psi - phi))``;
a chamber is the same tendon through the section's own discs only (the tangle is the identity).
Their discs can be posed two ways (:func:`joint_positions`):

* ``intrinsic="lengths"`` (default): an arc of the same curvature and the longer trunk
  ``s' = (2n / kappa) asin(kappa s / 2n)``, the chord of each span ``s / n``: every chamber polygon
  is then exactly the planner's length, and the discs are off the planner's arc by the bending
  angle ``2n asin(kappa s / 2n) - kappa s`` (about ``(kappa s)^3 / 24 n^2``);
* ``intrinsic="arc"``: discs on the planner's arc; each chamber polygon is then short by
  ``s (1 - sinc(kappa s / 2n)) (1 + kappa d cos(psi - phi))``, about ``s (kappa s)^2 / 24 n^2``.

The mechanics are assumed (the model files do not give them; :class:`MjcfOptions`,
:func:`section_mechanics`): a uniform backbone of bending stiffness ``EI`` (each half-angle hinge
``2 EI / h``) and axial stiffness ``EA`` (each slide ``EA / h``), by default sized so that a cable
tension of ``design_tension`` bends a section to its ``kappa_max``; joint damping proportional to
the stiffness; the mass spread over links and discs; contacts off. Each cable is driven by a
position actuator on its tendon length (the winch servo and the cable's stretch, ``kp``). Cables of
tendon sections only pull (force range ``[-max_tension, 0]``): their backbone is compressed at
rest (pressurised, as Air-Octor's, or preloaded) enough to keep every cable taut at every bend the
limits allow, and to hold the trunk against gravity. Intrinsic chambers push and pull. Only the
writer is pure; :func:`build_model` and :func:`set_pose` import :mod:`mujoco`.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from planner.errors import InvalidInputError, check_int, check_number
from planner.kinematics import check_config
from planner.limits import kappa_max
from planner.robot import as_robot

INTRINSIC_POSES = ("lengths", "arc")


@dataclass(frozen=True)
class MjcfOptions:
    """Discretisation and (assumed) mechanics of the exported model; SI units.

    The model files say nothing about mechanics, so every value here is an assumption; the
    defaults size each section by a design rule (see :func:`section_mechanics`).

    Parameters
    ----------
    links : int
        Rigid links per intrinsic section (tendon sections have one per guide spacing), >= 1.
    design_tension : float
        Cable tension (N) the default backbone is sized for: a moment ``design_tension * d / 2``
        bends a section to its ``kappa_max``.
    bending_stiffness : float or None
        Backbone bending stiffness EI (N m^2) of every section; None: the design rule. Each
        half-angle hinge of a span of rest length h gets ``2 EI / h`` (N m/rad).
    axial_stiffness : float or None
        Backbone axial stiffness EA (N); None: the design rule. Each span's slide gets ``EA / h``.
    backbone_margin : float
        Tendon sections: the factor on the backbone's compression (see :func:`section_mechanics`)
        that keeps every cable taut; a cable only pulls.
    density : float
        Effective density of the trunk (kg/m^3) over the disc area ``pi (1.3 d)^2``: 70 % of each
        span's mass in the link, 30 % in the disc.
    damping_time : float
        Joint damping = joint stiffness * damping_time (s).
    cable_stiffness : float
        Position-actuator gain kp on each tendon length (N/m): the winch servo and the cable's stretch.
    cable_time : float
        Actuator damping kv = kp * cable_time on each tendon's rate (s).
    max_tension : float
        Largest force an actuator applies (N).
    timestep : float
        Simulation time step (s).
    gravity : float
        Gravity along -z (m/s^2); 0 (default) turns it off. The backbone's compression is sized
        to hold the trunk against it.
    """

    links: int = 10
    design_tension: float = 50.0
    bending_stiffness: float | None = None
    axial_stiffness: float | None = None
    backbone_margin: float = 1.5
    density: float = 100.0
    damping_time: float = 0.2
    cable_stiffness: float = 2.0e4
    cable_time: float = 2.5e-3
    max_tension: float = 2000.0
    timestep: float = 1e-3
    gravity: float = 0.0

    def __post_init__(self):
        check_int(self.links, "links", low=1)
        for key in ("design_tension", "density", "cable_stiffness", "max_tension", "timestep"):
            check_number(getattr(self, key), key, low=0.0)
        for key in ("bending_stiffness", "axial_stiffness"):
            if getattr(self, key) is not None:
                check_number(getattr(self, key), key, low=0.0)
        for key in ("backbone_margin", "damping_time", "cable_time", "gravity"):
            check_number(getattr(self, key), key, low=0.0, strict=False)


def section_mechanics(robot, options: MjcfOptions | None = None) -> dict[str, np.ndarray]:
    """The assumed mechanics of every section, each an array (n_sections,).

    Returns
    -------
    mechanics : dict
        ``bending_stiffness`` EI (N m^2): ``design_tension d / (2 kappa_max)`` unless given;
        ``linear_density`` (kg/m): ``density pi (1.3 d)^2``;
        ``backbone_force`` (N): the compression of a tendon section's backbone at its rest length,
        ``margin (sum_{k >= j} 2 EI_k kappa_max_k / d_k + 2 W_j / d_j)`` (the cables' tension to
        bend every section from j on to its kappa_max, and to hold) with ``W_j`` the moment of the
        trunk beyond section j's base held horizontal in ``options.gravity`` (0 for intrinsic sections, whose
        chambers push and pull);
        ``axial_stiffness`` EA (N): the backbone force (tendon) or ``10 design_tension``
        (intrinsic) unless given.
    """
    robot, options = as_robot(robot), options or MjcfOptions()
    sections = robot.sections
    radius = np.array([s.radius for s in sections])
    if options.bending_stiffness is None:
        ei = options.design_tension * radius / (2 * np.array([kappa_max(s) for s in sections]))
    else:
        ei = np.full(len(sections), options.bending_stiffness)
    rho = options.density * np.pi * (1.3 * radius) ** 2
    length = np.array([s.length_mid + s.connector for s in sections])
    force = np.zeros(len(sections))
    if robot.is_tendon:
        bend = 2 * ei * np.array([kappa_max(s) for s in sections]) / radius  # tension to bend to kappa_max
        for j in range(len(sections)):
            weight = options.gravity * (rho[j:] * length[j:]).sum() * length[j:].sum() / 2
            force[j] = options.backbone_margin * (bend[j:].sum() + 2 * weight / radius[j])
    if options.axial_stiffness is not None:
        ea = np.full(len(sections), options.axial_stiffness)
    else:
        ea = force.copy() if robot.is_tendon else np.full(len(sections), 10 * options.design_tension)
    return {"bending_stiffness": ei, "axial_stiffness": ea, "backbone_force": force, "linear_density": rho}


def link_counts(robot, options: MjcfOptions | None = None) -> list[int]:
    """Rigid links per section: ``guides`` for tendon sections, ``options.links`` for intrinsic ones."""
    options = options or MjcfOptions()
    return [s.guides if s.is_tendon else options.links for s in as_robot(robot).sections]


# ---------------------------------------------------------------------------
# names: one place, shared by the writer and the pose functions
# ---------------------------------------------------------------------------


def disc_name(j: int, i: int) -> str:
    """Body of disc ``i`` (0 = base) of section ``j`` (0-based indices, 1-based names)."""
    return f"section{j + 1}.disc{i}"


def tendon_name(k: int, m: int) -> str:
    """Tendon (and actuator) of cable ``m`` of section ``k``: ``section<k+1>.cable<m+1>``."""
    return f"section{k + 1}.cable{m + 1}"


def joint_names(robot, options: MjcfOptions | None = None) -> list[str]:
    """Every joint of the exported model, in the order of :func:`joint_positions`."""
    names = []
    for j, n in enumerate(link_counts(robot, options)):
        for i in range(1, n + 1):
            link, disc = f"section{j + 1}.link{i}", disc_name(j, i)
            names += [f"{link}.x", f"{link}.y", f"{disc}.slide", f"{disc}.y", f"{disc}.x"]
    return names


# ---------------------------------------------------------------------------
# the discretised constant-curvature pose
# ---------------------------------------------------------------------------


def _rest_chords(robot, counts) -> np.ndarray:
    """Rest (straight, mid-length) chord of every section's spans (n_sections,), m."""
    return np.array([s.length_mid / n for s, n in zip(robot.sections, counts)])


def joint_positions(robot, config, options: MjcfOptions | None = None, *, intrinsic: str = "lengths") -> np.ndarray:
    """Joint values of the discretised constant-curvature pose of a configuration.

    Parameters
    ----------
    robot : Robot or RobotModel
    config : array_like, shape (n_sections, 3)
        (s [m], kappa [1/m], phi [rad]) per section, base first.
    options : MjcfOptions, optional
        Only ``links`` matters here.
    intrinsic : {"lengths", "arc"}
        How intrinsic sections are posed (see the module docstring): chamber lengths exact, or discs
        on the planner's arc. Tendon sections are always on the arc, with exact cable lengths.

    Returns
    -------
    qpos : ndarray, shape (5 * total links,)
        In the order of :func:`joint_names`: per span the link's hinges x, y (rad), the disc's slide
        (m, from the rest chord) and its hinges y, x (rad).

    Raises
    ------
    InvalidInputError
        Bad configuration, unknown ``intrinsic``, or a bend the links cannot take
        (``kappa s / 2n > pi / 2`` on a tendon section, ``> 1`` on an intrinsic one in "lengths").
    """
    robot = as_robot(robot)
    if intrinsic not in INTRINSIC_POSES:
        raise InvalidInputError(f"intrinsic: must be one of {INTRINSIC_POSES}, got {intrinsic!r}")
    config = check_config(config, robot.n_sections)
    counts = link_counts(robot, options)
    rest = _rest_chords(robot, counts)
    out = []
    for j, (section, n) in enumerate(zip(robot.sections, counts)):
        s, kappa, phi = (float(v) for v in config[j])
        x = kappa * s / (2 * n)  # half the bend of one span on the arc
        if section.is_tendon or intrinsic == "arc":
            if x > math.pi / 2:
                raise InvalidInputError(f"config: section {j + 1} bends {2 * x:.4g} rad per link, more than pi")
            half, chord = x, s / n * np.sinc(x / math.pi)
        else:
            if x > 1.0:
                raise InvalidInputError(f"config: section {j + 1}: kappa s / 2n = {x:.4g} > 1, too few links")
            half, chord = math.asin(x), s / n  # same kappa, trunk s' = 2n asin(x) / kappa
        a = math.atan2(math.sin(phi) * math.sin(half), math.cos(half))
        b = math.asin(-math.cos(phi) * math.sin(half))
        out.append(np.tile([a, b, chord - rest[j], b, a], n))
    return np.concatenate(out)


def set_pose(model, data, robot, config, options: MjcfOptions | None = None, *, intrinsic: str = "lengths") -> None:
    """Put the exported model in the discretised pose of ``config`` and compute its kinematics.

    Writes ``data.qpos`` (by joint name), zeroes ``data.qvel`` and runs ``mj_kinematics``,
    ``mj_comPos`` and ``mj_tendon``: afterwards ``data.ten_length`` (n_sections * N,) holds the
    tendon lengths (section-major) and ``data.site("tip").xpos`` the tip.

    Parameters
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
        Of :func:`build_model` / :func:`to_mjcf` for the same robot and options.
    robot, config, options, intrinsic
        As :func:`joint_positions`.
    """
    import mujoco

    values = joint_positions(robot, config, options, intrinsic=intrinsic)
    for name, value in zip(joint_names(robot, options), values):
        data.qpos[model.joint(name).qposadr[0]] = value
    data.qvel[:] = 0.0
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    mujoco.mj_tendon(model, data)


def tendon_lengths(model, data, robot) -> np.ndarray:
    """MuJoCo's tendon lengths as the planner's tangled cable lengths (n_sections, N), m."""
    robot = as_robot(robot)
    return np.array(data.ten_length[: robot.n_sections * robot.n_cables]).reshape(robot.n_sections, robot.n_cables)


# ---------------------------------------------------------------------------
# the MJCF writer
# ---------------------------------------------------------------------------


def _f(x: float) -> str:
    return repr(float(x))


def _v(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


class _Chain:
    """The bodies of the exported chain, base to tip, and the site path of every cable."""

    def __init__(self, robot):
        self.robot = robot
        self.bodies: list[dict] = [{"name": None, "pos": None, "items": []}]  # the world first
        self.paths = {(k, m): [] for k in range(robot.n_sections) for m in range(robot.n_cables)}

    def body(self, name: str, pos) -> None:
        self.bodies.append({"name": name, "pos": pos, "items": []})

    def add(self, item: str) -> None:
        self.bodies[-1]["items"].append(item)

    def sites(self, station: str, j: int, cables: list[int]) -> None:
        """Holes of the given sections' cables in a disc of section j, at section j's radius."""
        d = self.robot.sections[j].radius
        for k in cables:
            for m, psi in enumerate(self.robot.sections[k].psi):
                name = f"{station}.cable{k + 1}.{m + 1}"
                self.add(f'<site name="{name}" pos="{_v(d * math.cos(psi), d * math.sin(psi), 0)}" size="0.002"/>')
                self.paths[k, m].append(name)

    def xml(self, indent: str = "    ") -> list[str]:
        lines = [indent + item for item in self.bodies[0]["items"]]
        for depth, b in enumerate(self.bodies[1:]):
            ind = indent + "  " * depth
            lines.append(f'{ind}<body name="{b["name"]}" pos="{_v(*b["pos"])}">')
            lines += [f"{ind}  {item}" for item in b["items"]]
        lines += [f"{indent}{'  ' * depth}</body>" for depth in reversed(range(len(self.bodies) - 1))]
        return lines


def _cables_through(robot, j: int) -> list[int]:
    """Sections whose cables pass the discs of section j: j and every distal one (tendon), j (intrinsic)."""
    return list(range(j, robot.n_sections)) if robot.is_tendon else [j]


def _rod(length: float, radius: float, mass: float, rgba: str, start: float = 0.0) -> str:
    return (
        f'<geom type="capsule" fromto="{_v(0, 0, start, 0, 0, start + length)}" size="{_f(radius)}" '
        f'mass="{_f(mass)}" rgba="{rgba}"/>'
    )


def _disc(radius: float, mass: float) -> str:
    return f'<geom type="cylinder" size="{_v(1.3 * radius, 0.003)}" mass="{_f(mass)}" rgba="0.25 0.45 0.8 0.6"/>'


def to_mjcf(robot, options: MjcfOptions | None = None) -> str:
    """The MJCF XML of a robot, loadable with ``mujoco.MjModel.from_xml_string``.

    Parameters
    ----------
    robot : Robot or RobotModel
    options : MjcfOptions, optional

    Returns
    -------
    xml : str
        Bodies ``section<j>.link<i>`` and ``section<j>.disc<i>`` (the base disc of the first section
        is the world, of a later one the connector's end ``section<j>.disc0``, or the previous end
        disc when there is no connector), sites ``<disc>.cable<k>.<m>`` and ``tip``, tendons and
        actuators ``section<k>.cable<m>`` declared in the planner's (n_sections, N) order. The joints
        are at their spring references: straight, the links at their rest (mid-length) chords.
    """
    robot = as_robot(robot)
    options = options or MjcfOptions()
    counts = link_counts(robot, options)
    rest = _rest_chords(robot, counts)
    mech = section_mechanics(robot, options)
    chain = _Chain(robot)
    chain.add('<light pos="0 0 3" dir="0 0 -1" directional="true"/>')
    base = robot.sections[0].radius
    chain.add(f'<geom type="cylinder" size="{_v(2 * base, 0.005)}" pos="0 0 -0.005" rgba="0.4 0.4 0.4 1"/>')
    chain.sites("section1.disc0", 0, _cables_through(robot, 0))
    for j, (section, n) in enumerate(zip(robot.sections, counts)):
        if j > 0:
            previous, c = robot.sections[j - 1], robot.sections[j - 1].connector
            through = _cables_through(robot, j)
            if c > 0:  # a rigid connector ends in this section's base disc
                chain.body(disc_name(j, 0), (0, 0, c))
                rho = mech["linear_density"][j - 1]
                chain.add(_rod(c, 0.2 * previous.radius, rho * c, "0.6 0.6 0.6 1", -c))
                chain.add(_disc(section.radius, 0.3 * rho * rest[j]))
            elif robot.is_tendon and section.radius == previous.radius:
                through = []  # the previous end disc is this base disc: its holes are already on the path
            chain.sites(disc_name(j, 0), j, through)  # without connector: holes in the previous end disc
        h = rest[j]
        k_bend, k_axial = 2 * mech["bending_stiffness"][j] / h, mech["axial_stiffness"][j] / h
        ref = mech["backbone_force"][j] / k_axial  # the slide's spring pushes with this force at the rest chord
        bend = f'stiffness="{_f(k_bend)}" damping="{_f(k_bend * options.damping_time)}"'
        axial = f'stiffness="{_f(k_axial)}" damping="{_f(k_axial * options.damping_time)}" springref="{_f(ref)}"'
        mass = mech["linear_density"][j] * h
        for i in range(1, n + 1):
            link, disc = f"section{j + 1}.link{i}", disc_name(j, i)
            chain.body(link, (0, 0, 0))
            chain.add(f'<joint name="{link}.x" type="hinge" axis="1 0 0" {bend}/>')
            chain.add(f'<joint name="{link}.y" type="hinge" axis="0 1 0" {bend}/>')
            chain.add(_rod(h, 0.15 * section.radius, 0.7 * mass, "0.85 0.85 0.8 1"))
            chain.body(disc, (0, 0, h))
            chain.add(f'<joint name="{disc}.slide" type="slide" axis="0 0 1" {axial}/>')
            chain.add(f'<joint name="{disc}.y" type="hinge" axis="0 1 0" {bend}/>')
            chain.add(f'<joint name="{disc}.x" type="hinge" axis="1 0 0" {bend}/>')
            chain.add(_disc(section.radius, 0.3 * mass))
            chain.sites(disc, j, _cables_through(robot, j))
    last = robot.sections[-1]
    if last.connector > 0:
        rho = mech["linear_density"][-1]
        chain.add(_rod(last.connector, 0.2 * last.radius, rho * last.connector, "0.6 0.6 0.6 1"))
    chain.add(f'<site name="tip" pos="{_v(0, 0, last.connector)}" size="0.005" rgba="1 0.2 0.2 1"/>')
    return "\n".join(_document(robot, options, chain))


def _document(robot, options: MjcfOptions, chain: _Chain) -> list[str]:
    pull = robot.is_tendon  # cables only pull; intrinsic chambers push and pull
    force = f"{_f(-options.max_tension)} {_f(0.0 if pull else options.max_tension)}"
    lines = [
        f"<mujoco model={quoteattr(robot.name)}>",
        "  <!-- exported by continuum-planner (planner/mjcf.py): links, half-angle joints, discs, cables -->",
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{_f(options.timestep)}" integrator="implicitfast" '
        f'gravity="{_v(0, 0, -options.gravity or 0.0)}">',
        '    <flag contact="disable"/>',
        "  </option>",
        '  <default><geom contype="0" conaffinity="0"/></default>',
        "  <worldbody>",
        *chain.xml(),
        "  </worldbody>",
        "  <tendon>",
    ]
    for (k, m), path in chain.paths.items():
        lines.append(f'    <spatial name="{tendon_name(k, m)}" width="0.001" rgba="0.9 0.3 0.1 1">')
        lines += [f'      <site site="{site}"/>' for site in path]
        lines.append("    </spatial>")
    lines += ["  </tendon>", "  <actuator>"]
    for k, m in chain.paths:
        lines.append(
            f'    <position name="{tendon_name(k, m)}" tendon="{tendon_name(k, m)}" kp="{_f(options.cable_stiffness)}" '
            f'kv="{_f(options.cable_stiffness * options.cable_time)}" forcerange="{force}"/>'
        )
    lines += ["  </actuator>", "</mujoco>", ""]
    return lines


def write_mjcf(robot, path, options: MjcfOptions | None = None) -> Path:
    """Write :func:`to_mjcf` to ``path`` (UTF-8; a temporary name renamed, never half-written)."""
    path = Path(path)
    text = to_mjcf(robot, options)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def build_model(robot, options: MjcfOptions | None = None):
    """``mujoco.MjModel`` of :func:`to_mjcf` (imports :mod:`mujoco`)."""
    import mujoco

    return mujoco.MjModel.from_xml_string(to_mjcf(robot, options))
