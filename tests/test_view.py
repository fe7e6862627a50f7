"""Rerun recordings (planner.view): read back with Rerun's own reader and checked against independent geometry.

Every recording is opened with ``rerun.chunk.RrdReader`` (and once with the bundled ``rerun rrd verify``).
The shapes are compared with :func:`oracles.disc_poses` (rigid-body discs built with scipy rotations) and
the drawn cables with :func:`oracles.geometric_cable_lengths` (chords between holes); the series with the
trajectory's own arrays, exactly, at exactly its sample times.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from streams import assert_in_order, subscribe

import oracles
import planner
from planner import view
from service.node.streamer import SetpointStreamer
from service.protocol import messages

MODEL = "air-octor"
POSITION = 2e-6  # m: positions are stored as float32 (about 1e-7 relative)
GOALS = [
    planner.Goal(planner.TipGoal([0.30, 0.20, 0.76]), dwell=0.2, name="right and up"),
    planner.Goal(planner.TipGoal([0.20, 0.0, 0.70], direction=[0.0, 0.0, 1.0]), name="pointing up"),
]


# ---------------------------------------------------------------------- reading a recording back


def _rotation():
    """scipy's ``Rotation`` (imported where used: collecting the suite stays fast)."""
    from scipy.spatial.transform import Rotation

    return Rotation


def read_rrd(path) -> dict:
    """Entity path -> {"static": {component: value}, "time": (R,) s, "seq": (R,) or None, component: [R rows]},
    rows sorted by time (then seq), from every chunk of the file's recording (None where a row lacks one)."""
    temporal = defaultdict(lambda: defaultdict(list))
    counts = defaultdict(int)
    static = defaultdict(dict)
    from rerun.chunk import RrdReader  # (imported where used: collecting the suite stays fast)

    for chunk in RrdReader(path).stream():
        entity = chunk.entity_path.lstrip("/")
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if not n.startswith("rerun.") and n != "log_time"]
        if chunk.is_static:
            static[entity].update({n: batch.column(n).to_pylist()[-1] for n in names})
            continue
        columns = temporal[entity]
        for name in set(columns) | set(names):
            if name not in names:
                columns[name].extend([None] * batch.num_rows)
                continue
            column = batch.column(name)
            if pa.types.is_duration(column.type):
                column = column.cast(pa.int64())
            columns[name] = [None] * (counts[entity] - len(columns[name])) + columns[name] + column.to_pylist()
        counts[entity] += batch.num_rows
    out = {}
    for entity in set(temporal) | set(static):
        rows = dict(temporal.get(entity, {}))
        data = {"static": static.get(entity, {}), "time": None, "seq": None}
        if "time" in rows:
            t = np.array(rows.pop("time"), dtype=np.int64)
            seq = rows.pop("seq", None)
            seq = None if seq is None else np.array([-1 if v is None else v for v in seq], dtype=np.int64)
            order = np.lexsort((np.zeros_like(t) if seq is None else seq, t))
            data["time"] = t[order] / 1e9
            data["seq"] = None if seq is None else seq[order]
            data.update({k: [v[i] for i in order] for k, v in rows.items()})
        out[entity] = data
    return out


def scalars(rec, entity):
    """(times (R,) s, values (R,)) of a Scalars entity."""
    data = rec[entity]
    return data["time"], np.array([row[0] for row in data["Scalars:scalars"]])


# ---------------------------------------------------------------------- independent geometry


def oracle_poses(model, config, counts):
    """World poses [(R (c+1, 3, 3), p (c+1, 3))] of c + 1 evenly spaced discs on every section, chained
    through the connectors, from the oracle's rigid-body construction."""
    base_R, base_p, out = np.eye(3), np.zeros(3), []
    for j, section in enumerate(model.sections):
        R, p = oracles.disc_poses(*config[j], counts[j])
        R_w, p_w = base_R @ R, base_p + p @ base_R.T
        out.append((R_w, p_w))
        base_R, base_p = R_w[-1], p_w[-1] + section.connector * R_w[-1][:, 2]
    return out


def oracle_holes(model, config):
    """Holes (M_k, N, 3) that cable i of section k passes, base disc to end disc, for every k (tendon)."""
    poses = oracle_poses(model, config, [s.guides for s in model.sections])
    holes = []
    for k in range(model.n_sections):
        psi = model.sections[k].psi
        through = []
        for j in range(k + 1):
            R, p = poses[j]
            local = model.sections[j].radius * np.stack([np.cos(psi), np.sin(psi), np.zeros_like(psi)], axis=-1)
            through.append(p[:, None, :] + np.einsum("dab,nb->dna", R, local))
        holes.append(np.concatenate(through))
    return holes


def polyline_length(points):
    """Length of polylines (..., M, 3)."""
    return np.linalg.norm(np.diff(points, axis=-2), axis=-1).sum(axis=-1)


def check_shape_rows(rec, model, times, configs, prefix="world"):
    """The 3-D entities logged at ``times`` are the oracle's shapes ``configs`` (G, n, 3), to float32 precision."""
    pps = len(rec[f"{prefix}/backbone/section1"]["LineStrips3D:strips"][0][0])
    for j in range(model.n_sections):
        data = rec[f"{prefix}/backbone/section{j + 1}"]
        np.testing.assert_allclose(data["time"], times, atol=1e-9, rtol=0)
        for row, config in zip(data["LineStrips3D:strips"], configs):
            expected = oracle_poses(model, config, [pps - 1] * model.n_sections)[j][1]
            np.testing.assert_allclose(np.array(row[0]), expected, atol=POSITION, rtol=0)
    if prefix != "world" or not model.is_tendon:
        return
    disks = rec["world/disks"]
    for k in range(model.n_sections):
        cables = rec[f"world/cables/section{k + 1}"]
        np.testing.assert_allclose(cables["time"], times, atol=1e-9, rtol=0)
        for g, config in enumerate(configs):
            drawn = np.array(cables["LineStrips3D:strips"][g])  # (N, M, 3)
            np.testing.assert_allclose(drawn, oracle_holes(model, config)[k].swapaxes(0, 1), atol=POSITION, rtol=0)
            tangled, _ = oracles.geometric_cable_lengths(model, config)
            np.testing.assert_allclose(polyline_length(drawn), tangled[k], atol=POSITION, rtol=0)
    for g, config in enumerate(configs):
        poses = oracle_poses(model, config, [s.guides for s in model.sections])
        centers = np.concatenate([p for _, p in poses])
        normals = np.concatenate([R[:, :, 2] for R, _ in poses])
        np.testing.assert_allclose(np.array(disks["Cylinders3D:centers"][g]), centers, atol=POSITION, rtol=0)
        turned = _rotation().from_quat(np.array(disks["Cylinders3D:quaternions"][g])).apply([0.0, 0.0, 1.0])
        np.testing.assert_allclose(turned, normals, atol=1e-6, rtol=0)


# ---------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def robot():
    return planner.load_robot(MODEL)


@pytest.fixture(scope="module")
def plan(robot):
    result = planner.MotionPlanner(robot, rate_hz=500, jit=False).plan(None, GOALS)
    assert result.status == "solved"
    return result


@pytest.fixture(scope="module")
def recorded(robot, plan, tmp_path_factory):
    path = tmp_path_factory.mktemp("rerun") / "trajectory.rrd"
    assert view.record_trajectory(path, robot, plan.trajectory, goals=GOALS) == path
    return path, read_rrd(path)


# ---------------------------------------------------------------------- tests


@pytest.mark.slow
def test_import_planner_does_not_import_rerun():
    code = "import sys, planner, planner.view; assert 'rerun' not in sys.modules, 'rerun imported'"
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


@pytest.mark.parametrize("name", ["air-octor", "tendon-3s", "tendon-4c"])
def test_geometry_of_tendon_robots_is_the_oracles(robots, name):
    model = robots[name]
    configs = oracles.sample_configs(model, np.random.default_rng(16), 5)
    geo = view.geometry(model, configs)
    for g, config in enumerate(configs):
        holes = oracle_holes(model, config)
        tangled, _ = oracles.geometric_cable_lengths(model, config)
        for k in range(model.n_sections):
            np.testing.assert_allclose(geo.cables[k][g], holes[k].swapaxes(0, 1), atol=1e-12)
            np.testing.assert_allclose(polyline_length(geo.cables[k][g]), tangled[k], atol=1e-12)
        poses = oracle_poses(model, config, [s.guides for s in model.sections])
        np.testing.assert_allclose(geo.disk_centers[g], np.concatenate([p for _, p in poses]), atol=1e-12)
        np.testing.assert_allclose(geo.disk_normals[g], np.concatenate([R[:, :, 2] for R, _ in poses]), atol=1e-12)
        ends = [oracle_poses(model, config, [1] * model.n_sections)[j][1][-1] for j in range(model.n_sections)]
        for j, piece in enumerate(geo.backbone):
            np.testing.assert_allclose(piece[g][-1], ends[j], atol=1e-12)
    # and the setpoints: the drawn cables are as long as the tangled lengths the planner commands
    commanded = planner.tangle(model, planner.section_lengths_from_configs(model, configs))
    drawn = np.stack([polyline_length(c) for c in geo.cables], axis=1)
    np.testing.assert_allclose(drawn, commanded, atol=1e-12)


def test_intrinsic_actuators_are_drawn_in_their_own_section(robots):
    model = robots["octarm"]
    configs = oracles.sample_configs(model, np.random.default_rng(3), 4)
    geo = view.geometry(model, configs)
    m = view.INTRINSIC_STATIONS - 1
    for k, section in enumerate(model.sections):
        s, kappa, phi = (configs[:, k, c, None] for c in range(3))
        # m chords of the arc at the actuator's offset d cos(psi - phi) toward the outside of the bend
        chords = 2 * m * np.sin(kappa * s / (2 * m)) / kappa * (1 + kappa * section.radius * np.cos(section.psi - phi))
        np.testing.assert_allclose(polyline_length(geo.cables[k]), chords, rtol=1e-12)
        true = planner.lengths_from_config(section, configs[:, k])
        np.testing.assert_allclose(polyline_length(geo.cables[k]), true, rtol=2e-3)  # drawn close to the arc
    assert geo.disk_centers.shape[-2] == 2 * model.n_sections  # end plates


def test_quaternions_turn_z_onto_the_normal():
    rng = np.random.default_rng(0)
    normals = rng.normal(size=(200, 3))
    normals = np.concatenate([normals / np.linalg.norm(normals, axis=1, keepdims=True), [[0, 0, 1], [0, 0, -1]]])
    q = view.quaternions_z_to(normals)
    np.testing.assert_allclose(_rotation().from_quat(q).apply([0.0, 0.0, 1.0]), normals, atol=1e-12)


def test_trajectory_series_are_every_sample(robot, plan, recorded):
    _, rec = recorded
    traj = plan.trajectory
    for j, section in enumerate(robot.sections):
        sec = f"section{j + 1}"
        for i in range(robot.n_cables):
            for entity, values in (
                (f"plots/cables/{sec}/cable{i + 1}", traj.cable_lengths[:, j, i]),
                (f"plots/lengths/{sec}/length{i + 1}", traj.section_lengths[:, j, i]),
            ):
                t, v = scalars(rec, entity)
                np.testing.assert_allclose(t, traj.t, atol=1e-9, rtol=0)
                np.testing.assert_array_equal(v, values)
        for c, key in enumerate(("s", "kappa", "phi")):
            t, v = scalars(rec, f"plots/config/{sec}/{key}")
            np.testing.assert_allclose(t, traj.t, atol=1e-9, rtol=0)
            np.testing.assert_array_equal(v, traj.config[:, j, c])
        for group, key in [("lengths", "length_min"), ("lengths", "length_max"), ("cables", "actuator_min")]:
            bound = getattr(section, key)
            if bound is None:
                assert f"plots/{group}/{sec}/{key}" not in rec
                continue
            t, v = scalars(rec, f"plots/{group}/{sec}/{key}")
            np.testing.assert_allclose(t, [0.0, traj.duration], atol=1e-9)
            np.testing.assert_array_equal(v, [bound, bound])
    assert rec["plots/cables/section1/cable1"]["static"]["SeriesLines:names"] == [f"{robot.sections[0].name} cable 1"]


@pytest.mark.slow
def test_trajectory_shapes_are_the_oracles(robot, plan, recorded):
    _, rec = recorded
    traj = plan.trajectory
    picks = view.geometry_samples(traj.t, 50.0)
    assert picks[-1] == traj.n_samples - 1 and 50 * traj.duration <= len(picks) <= 50 * traj.duration + 2
    times = rec["world/tip"]["time"]
    np.testing.assert_allclose(times, traj.t[picks], atol=1e-9, rtol=0)
    check_shape_rows(rec, robot, times, traj.config[picks])
    tips = np.array([row[0] for row in rec["world/tip"]["Points3D:positions"]])
    np.testing.assert_allclose(tips, traj.tip_position[picks], atol=POSITION)
    path = np.array(rec["world/tip_path"]["static"]["LineStrips3D:strips"][0])
    np.testing.assert_allclose(path, traj.tip_position, atol=POSITION)
    goals = np.array(rec["world/goals"]["Points3D:positions"][0])
    np.testing.assert_allclose(goals, [g.target.position for g in GOALS], atol=POSITION)
    arrows = rec["world/goals/direction"]
    np.testing.assert_allclose(np.array(arrows["Arrows3D:origins"][0]), [GOALS[1].target.position], atol=POSITION)
    vector = np.array(arrows["Arrows3D:vectors"][0][0])
    np.testing.assert_allclose(vector / np.linalg.norm(vector), GOALS[1].target.direction, atol=1e-6)


@pytest.mark.slow
def test_rerun_cli_verifies_the_recording(recorded):
    path, _ = recorded
    out = subprocess.run(
        [sys.executable, "-m", "rerun", "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr


def test_every_sample_and_reach(robot, plan, tmp_path):
    traj = plan.trajectory
    short = planner.plan_trajectory(
        robot, planner.Waypoints.from_configs(robot, traj.config[200]), rate_hz=100, start=None
    )
    rec = read_rrd(view.record_trajectory(tmp_path / "all.rrd", robot, short, geometry_rate_hz=None))
    check_shape_rows(rec, robot, short.t, short.config)
    assert "world/goals" not in rec
    reach = plan.reaches[1]
    rec = read_rrd(view.record_reach(tmp_path / "reach.rrd", robot, reach, GOALS[1].target))
    check_shape_rows(rec, robot, [0.0], reach.config[None])
    for j in range(robot.n_sections):
        for i in range(robot.n_cables):
            t, v = scalars(rec, f"plots/cables/section{j + 1}/cable{i + 1}")
            assert t.tolist() == [0.0] and v.tolist() == [reach.cable_lengths[j, i]]
    assert rec["world/goals"]["Points3D:labels"][0] == ["goal (solved)"]
    assert not list(tmp_path.glob(".*")), "a temporary file was left behind"


@pytest.mark.parametrize("name", ["octarm", "tendon-3s", "tendon-4c", "paper-section"])
def test_every_model_records(robots, name, tmp_path):
    model = robots[name]
    target = oracles.sample_configs(model, np.random.default_rng(5), 1)[0]
    traj = planner.plan_trajectory(model, planner.Waypoints.from_configs(model, target), rate_hz=200)
    rec = read_rrd(view.record_trajectory(tmp_path / f"{name}.rrd", model, traj, geometry_rate_hz=10.0))
    picks = view.geometry_samples(traj.t, 10.0)
    check_shape_rows(rec, model, traj.t[picks], traj.config[picks])
    for j in range(model.n_sections):
        for i in range(model.n_cables):
            t, v = scalars(rec, f"plots/cables/section{j + 1}/cable{i + 1}")
            np.testing.assert_allclose(t, traj.t, atol=1e-9, rtol=0)
            np.testing.assert_array_equal(v, traj.cable_lengths[:, j, i])
    if not model.is_tendon:  # the actuators are drawn along their own section, as long as they are
        drawn = [np.array(row) for row in rec[f"world/cables/section{model.n_sections}"]["LineStrips3D:strips"]]
        true = traj.section_lengths[picks, -1]
        np.testing.assert_allclose([polyline_length(d) for d in drawn], true, rtol=2e-3)


def test_bad_input(robot, plan, tmp_path):
    traj = plan.trajectory
    with pytest.raises(planner.InvalidInputError, match=r"\.rrd"):
        view.record_trajectory(tmp_path / "out.csv", robot, traj)
    with pytest.raises(planner.InvalidInputError, match="does not exist"):
        view.record_trajectory(tmp_path / "missing" / "out.rrd", robot, traj)
    with pytest.raises(planner.InvalidInputError, match="tendon-3s"):
        view.record_trajectory(tmp_path / "out.rrd", planner.load_robot("tendon-3s"), traj)
    with pytest.raises(planner.InvalidInputError, match="Trajectory"):
        view.record_trajectory(tmp_path / "out.rrd", robot, traj.cable_lengths)
    with pytest.raises(planner.InvalidInputError, match="spawn=True"):
        view.record_trajectory(None, robot, traj)
    with pytest.raises(planner.InvalidInputError, match="geometry_rate_hz"):
        view.record_trajectory(tmp_path / "out.rrd", robot, traj, geometry_rate_hz=0)
    assert not list(tmp_path.iterdir())


# ---------------------------------------------------------------------- the service recorder


class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


@pytest.mark.slow
def test_service_recorder_has_every_setpoint(robot, plan, tmp_path):
    """A real SetpointStreamer, driven tick by tick on a fake clock; each published payload is fed to
    the recorder as the service would (one on_setpoint per setpoint, on_plan at each install, states)."""
    clock = FakeClock()
    recorder = view.ServiceRecorder(tmp_path / "serve.rrd", robot, clock=clock)
    published = []

    def publish(payload):
        msg = messages.decode(payload)
        published.append((clock.now, msg))
        recorder.on_setpoint(clock.now, msg["seq"], msg["cable_lengths"])

    streamer = SetpointStreamer(robot, publish, rate_hz=500.0)
    first = plan.trajectory
    assert streamer.install("goal-1", first, None)
    recorder.on_plan("goal-1", first, GOALS[0].target.position)
    motion = planner.MotionPlanner(robot, rate_hz=500, jit=False)
    rng = np.random.default_rng(7)
    tick = 0
    while streamer.tick():
        tick += 1
        clock.now += 0.002
        if tick % 5 == 0:  # a measured state at 100 Hz, a little off the setpoint
            measured = np.array(published[-1][1]["cable_lengths"]) + rng.normal(scale=1e-5, size=(2, 3))
            recorder.on_state(clock.now, measured)
        if tick == 400:  # preempt with a new goal, spliced in as the plan worker does
            index, start = streamer.splice_point(0.05)
            second = motion.plan(start, [GOALS[1]]).trajectory
            assert streamer.install("goal-2", second, index)
            recorder.on_plan("goal-2", second, GOALS[1].target.position, GOALS[1].target.direction)
    recorder.close()
    counts = recorder.counts()
    assert counts["setpoints"] == len(published) and counts["logged"]["setpoints"] == len(published)
    assert counts["plans"] == 2 and counts["errors"] == 0 and counts["dropped"] == 0
    rec = read_rrd(tmp_path / "serve.rrd")
    seqs = np.array([m["seq"] for _, m in published])
    assert seqs.tolist() == list(range(len(published)))  # the streamer's own numbering: no gaps
    walls = np.array([w for w, _ in published]) - 100.0
    values = np.array([m["cable_lengths"] for _, m in published])
    for j in range(robot.n_sections):
        for i in range(robot.n_cables):
            data = rec[f"plots/cables/section{j + 1}/cable{i + 1}"]
            assert data["seq"].tolist() == seqs.tolist()
            np.testing.assert_allclose(data["time"], walls, atol=1e-9, rtol=0)
            np.testing.assert_array_equal([r[0] for r in data["Scalars:scalars"]], values[:, j, i])
            t, _ = scalars(rec, f"plots/cables/section{j + 1}/measured/cable{i + 1}")
            assert len(t) == counts["states"] > 0
    # the shape of every setpoint: (s, kappa, phi) whose cables are, by the oracle's chords, that setpoint
    configs = np.stack(
        [
            np.stack([scalars(rec, f"plots/config/section{j + 1}/{key}")[1] for key in ("s", "kappa", "phi")], -1)
            for j in range(robot.n_sections)
        ],
        axis=1,
    )
    assert configs.shape == (len(published), robot.n_sections, 3)
    for k in range(0, len(published), 97):
        np.testing.assert_allclose(oracles.geometric_cable_lengths(robot, configs[k])[0], values[k], atol=1e-12)
    assert len(rec["world/goal"]["Points3D:positions"]) == 2
    assert rec["world/goal"]["Points3D:labels"] == [["goal-1"], ["goal-2"]]
    assert [r[0] for r in rec["events"]["TextLog:text"]] == [
        f"plan goal-1: {first.duration:.3f} s, {first.n_samples} samples",
        f"plan goal-2: {second.duration:.3f} s, {second.n_samples} samples",
    ]
    # the shapes of the streamed setpoints, at 30 Hz: the oracle's shapes of the setpoints published then
    times = rec["world/tip"]["time"]
    assert 30 * walls[-1] - 2 <= len(times) <= 30 * walls[-1] + 2
    rows = np.searchsorted(walls, times - 1e-9)
    np.testing.assert_allclose(walls[rows], times, atol=1e-9)
    configs = planner.configs_from_section_lengths(robot, planner.untangle(robot, values[rows]))
    check_shape_rows(rec, robot, times, configs)
    assert len(rec["world/measured/backbone/section1"]["time"]) > 0


@pytest.mark.slow
def test_on_setpoint_costs_microseconds(robot, tmp_path):
    recorder = view.ServiceRecorder(tmp_path / "cost.rrd", robot)
    cables = np.array(robot.straight_cables)
    costs = np.empty(20000)
    clock = time.perf_counter_ns
    for k in range(costs.size):
        start = clock()
        recorder.on_setpoint(k * 1e-3, k, cables)
        costs[k] = clock() - start
        if k % 100 == 0:
            time.sleep(0.001)  # let the forwarding thread run, as between the ticks of a stream
    recorder.on_setpoint(20.0, 20000, [[1.0, 2.0]])  # the wrong shape, and junk: counted, never raised
    recorder.on_state(20.0, "junk")
    recorder.on_plan("junk", None, [0.0, 0.0, 1.0])
    recorder.close()
    counts = recorder.counts()
    assert counts["logged"]["setpoints"] == counts["setpoints"] == costs.size and counts["errors"] == 3
    median, p99 = np.median(costs) / 1e3, np.percentile(costs, 99) / 1e3
    assert median < 20 and p99 < 200, f"on_setpoint: median {median:.2f} us, p99 {p99:.2f} us"
    recorder.on_setpoint(0.0, 0, cables)
    recorder.close()
    assert recorder.counts()["dropped"] == 1
    _, values = scalars(read_rrd(tmp_path / "cost.rrd"), "plots/cables/section2/cable3")
    assert len(values) == costs.size


@pytest.mark.integration
@pytest.mark.slow
def test_service_stream_over_zenoh_is_all_recorded(robot, tmp_path):
    """A real service with a recorder and a simulated controller over zenoh on 127.0.0.1: every setpoint an
    operator session receives is in the recording, with its seq and its values, and so is the plan."""
    from service.cli.demo import free_port
    from service.node.server import PlannerService
    from service.protocol.client import PlannerClient
    from service.protocol.transport import make_config, open_session
    from service.sim.controller import ControllerSim

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    sim_endpoint = f"tcp/127.0.0.1:{free_port()}"
    sessions = [
        open_session(make_config(listen=[endpoint])),
        open_session(make_config(listen=[sim_endpoint], connect=[endpoint])),
        open_session(make_config(connect=[endpoint, sim_endpoint])),
    ]
    recorder = view.ServiceRecorder(tmp_path / "zenoh.rrd", robot)
    received, lock = [], threading.Lock()

    def on_setpoint(sample):
        msg = json.loads(sample.payload.to_bytes())
        with lock:
            received.append(msg)

    try:
        with (
            PlannerService(robot, sessions[0], rate_hz=500.0, recorder=recorder) as service,
            ControllerSim(robot, sessions[1]),
        ):
            subs = [subscribe(sessions[2], f"{service.prefix}/setpoints", on_setpoint)]
            client = PlannerClient(sessions[2], service.prefix, timeout=10.0)
            client.wait_for_controller()
            reply = client.reach([0.25, -0.20, 0.62], execute=True, request_id="zenoh-1")
            assert reply["status"] == "solved", reply
            deadline = time.monotonic() + reply["trajectory"]["duration"] + 10
            samples = reply["trajectory"]["samples"]
            while True:  # (not "the final setpoint arrived": it may be the one a starved session misses)
                with lock:
                    arrived = len(received)
                if arrived >= 0.99 * samples and client.status()["state"] == "idle":
                    break
                assert time.monotonic() < deadline, f"the stream did not arrive: {arrived} of {samples} setpoints"
                time.sleep(0.05)
            published = client.status()["counters"]["published"]
            for sub in subs:
                sub.undeclare()
    finally:
        for session in reversed(sessions):
            session.close()
    recorder.close()
    assert published == reply["trajectory"]["samples"]
    # the operator's session may miss a few on a starved machine (congestion control "drop"); the
    # recorder, in the service, has every one
    seqs = [m["seq"] for m in received]
    assert_in_order(seqs, published)
    rec = read_rrd(tmp_path / "zenoh.rrd")
    values = np.array([m["cable_lengths"] for m in received])
    for j in range(robot.n_sections):
        for i in range(robot.n_cables):
            data = rec[f"plots/cables/section{j + 1}/cable{i + 1}"]
            assert data["seq"].tolist() == list(range(published))
            recorded = np.array([r[0] for r in data["Scalars:scalars"]])
            np.testing.assert_array_equal(recorded[seqs], values[:, j, i])
    assert recorder.counts()["plans"] == 1
    assert recorder.counts()["states"] > 0 and recorder.counts()["errors"] == 0


@pytest.mark.slow
def test_the_commands_write_recordings_and_refuse_bad_paths_first(tmp_path, capsys):
    from service.cli.main import main

    rrd = tmp_path / "reach.rrd"
    assert main(["reach", "--x", "0.25", "--y", "-0.2", "--z", "0.62", "--rerun", str(rrd)]) == 0
    assert f"wrote {rrd}" in capsys.readouterr().out
    assert "world/backbone/section1" in read_rrd(rrd)
    traj = tmp_path / "traj.rrd"
    goals = str(Path(__file__).resolve().parent.parent / "examples" / "air-octor-goals.toml")
    argv = ["trajectory", "--goals", goals, "-o", str(tmp_path / "t.csv")]
    assert main([*argv, "--rerun", str(traj)]) == 0
    assert str(traj) in capsys.readouterr().out and "plots/cables/section1/cable1" in read_rrd(traj)
    for bad, words in (("x.txt", ".rrd file"), (str(tmp_path / "no" / "x.rrd"), "does not exist")):
        assert main(["reach", "--x", "0.25", "--y", "-0.2", "--z", "0.62", "--rerun", bad]) == 2
        assert words in capsys.readouterr().err
    assert main(["demo", "--plot", "", "--rerun", "demo.txt"]) == 2
    assert ".rrd file" in capsys.readouterr().err


@pytest.mark.slow
def test_recordings_draw_the_obstacles_and_the_mount(robot, plan, tmp_path):
    q = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90 deg about z
    env = planner.Environment(
        [
            planner.Sphere((0.1, 0.2, 0.3), 0.05, name="ball"),
            planner.Capsule((0.3, 0.0, 0.1), (0.3, 0.0, 0.5), 0.02),
            planner.Box((-0.3, 0.1, 0.2), (0.1, 0.05, 0.02), rotation=q),
        ]
    )
    rec = read_rrd(view.record_trajectory(tmp_path / "env.rrd", robot, plan.trajectory, environment=env))
    ball = rec["world/environment/obstacle_0"]["static"]
    np.testing.assert_allclose(ball["Ellipsoids3D:centers"][0], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(ball["Ellipsoids3D:half_sizes"][0], [0.05] * 3)
    assert ball["Ellipsoids3D:labels"] == ["sphere 'ball'"]
    pole = rec["world/environment/obstacle_1"]["static"]
    np.testing.assert_allclose(pole["Capsules3D:lengths"], [0.4])
    np.testing.assert_allclose(pole["Capsules3D:translations"][0], [0.3, 0.0, 0.1])
    box = rec["world/environment/obstacle_2"]["static"]
    x, y, z, w = box["Boxes3D:quaternions"][0]
    np.testing.assert_allclose(np.abs([x, y, z, w]), [0, 0, np.sqrt(0.5), np.sqrt(0.5)], atol=1e-7)  # about z
    assert "world/environment/mount" in rec
    none = read_rrd(view.record_trajectory(tmp_path / "none.rrd", robot, plan.trajectory))
    assert not any(key.startswith("world/environment") for key in none)
