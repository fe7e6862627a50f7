"""The compiled-code cache: real compiles in fresh processes, each test with its own cache directory."""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from planner import nlp

pytestmark = pytest.mark.integration

MODEL = "paper-section"  # the smallest NLP: the quickest compile
CLI = [sys.executable, "-m", "service.cli"]

#: Build a reach planner (waiting for ``argv[2]`` to exist first, when given), solve to the tip of a feasible
#: shape, print what the cache did and how the solve went.
BUILD = """
import json, logging, os, sys, time
logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
import numpy as np
import planner
from planner import nlp
from planner.sampling import random_feasible_configs
if len(sys.argv) > 2:
    open(sys.argv[2] + ".ready-" + str(os.getpid()), "w").close()
    while not os.path.exists(sys.argv[2]):
        time.sleep(0.005)
robot = planner.load_robot(sys.argv[1])
reach = planner.ReachPlanner(robot)
config = random_feasible_configs(robot, 1, np.random.default_rng(7))[0]
result = reach.solve(planner.TipGoal(tuple(planner.tip_position(robot, config))))
print(json.dumps({**nlp.cache_counts(), "status": str(result.status), "error": result.position_error}))
"""


def _env(cache) -> dict:
    return {**os.environ, nlp.CACHE_ENV: str(cache)}


def _build(cache, *extra, timeout=300) -> tuple[dict, str]:
    out = subprocess.run(
        [sys.executable, "-c", BUILD, MODEL, *extra], env=_env(cache), capture_output=True, text=True, timeout=timeout
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.splitlines()[-1]), out.stderr


def _start_build(cache, go) -> subprocess.Popen:
    """A build in a process of its own that waits for the file ``go`` to exist (its output piped, as text)."""
    return subprocess.Popen(
        [sys.executable, "-c", BUILD, MODEL, str(go)],
        env=_env(cache),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _solved(report: dict) -> bool:
    return report["status"] == "solved" and report["error"] < 1e-4


def _entries(cache: Path) -> dict[str, dict]:
    """Manifest of every entry, by name, checked: its key, and the library's SHA-256 and size."""
    out = {}
    for manifest in cache.glob("*.json"):
        data = json.loads(manifest.read_text())
        library = cache / f"{manifest.stem}.so"
        assert data["key"] == manifest.stem
        assert data["sha256"] == hashlib.sha256(library.read_bytes()).hexdigest()
        assert data["size"] == library.stat().st_size
        out[data["name"]] = data
    assert sorted(p.stem for p in cache.glob("*.so")) == sorted(d["key"] for d in out.values())
    return out


@pytest.fixture(scope="module")
def filled(tmp_path_factory) -> tuple[Path, dict, str]:
    """A cache filled by one cold build: (directory, its report, its log)."""
    cache = tmp_path_factory.mktemp("filled") / "cache"
    report, log = _build(cache)
    return cache, report, log


@pytest.fixture
def copy(filled, tmp_path) -> Path:
    """A private copy of the filled cache."""
    return Path(shutil.copytree(filled[0], tmp_path / "cache"))


def test_a_cold_build_fills_the_cache_in_continuum_cache(filled):
    cache, report, log = filled
    assert report["compiled"] == 2 and report["loaded"] == 0 and _solved(report)
    assert set(_entries(cache)) == {"reach_i3", "fast_i3"}
    assert log.count("compiled the library into the cache") == 2
    assert not [p for p in cache.iterdir() if p.is_dir()], "a build directory was left behind"


def test_another_robot_of_the_same_layout_loads_the_libraries_without_compiling(copy, tmp_path):
    """A second robot of the paper section's design with other numbers (lengths, radius, cable angles): its
    planner, in a fresh process, loads both libraries the first robot's build compiled and reaches its own goal."""
    text = (Path(__file__).parents[1] / "models" / f"{MODEL}.toml").read_text()
    for old, new in (
        ('name = "paper-section"', 'name = "another-section"'),
        ("radius = 0.01", "radius = 0.012"),
        ("cable_angles_deg = [-90.0, 30.0, 150.0]", "cable_angles_deg = [-85.0, 35.0, 155.0]"),
        ("length_min = 0.25", "length_min = 0.22"),
        ("length_max = 0.35", "length_max = 0.33"),
    ):
        assert old in text, old
        text = text.replace(old, new)
    other = tmp_path / "another-section.toml"
    other.write_text(text)
    out = subprocess.run(
        [sys.executable, "-c", BUILD, str(other)], env=_env(copy), capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout.splitlines()[-1])
    assert report["loaded"] == 2 and report["compiled"] == 0, out.stderr
    assert _solved(report)


def test_a_fresh_process_loads_the_libraries_without_compiling(copy):
    report, log = _build(copy)
    assert report["loaded"] == 2 and report["compiled"] == 0 and _solved(report)
    assert log.count("loaded the compiled library from the cache") == 2 and "WARNING" not in log


def test_a_truncated_or_garbled_library_is_rebuilt_and_the_planner_still_solves(copy):
    entries = _entries(copy)
    reach = copy / f"{entries['reach_i3']['key']}.so"
    fast = copy / f"{entries['fast_i3']['key']}.so"
    reach.write_bytes(reach.read_bytes()[:1000])
    data = bytearray(fast.read_bytes())
    data[len(data) // 2 : len(data) // 2 + 64] = b"\xff" * 64
    fast.write_bytes(bytes(data))
    report, log = _build(copy)
    assert report["compiled"] == 2 and report["loaded"] == 0 and _solved(report)
    assert log.count("does not match its manifest's SHA-256") == 2, log
    assert _entries(copy).keys() == entries.keys()  # whole again


def test_a_foreign_or_unreadable_manifest_is_rebuilt(copy):
    entries = _entries(copy)
    reach = copy / f"{entries['reach_i3']['key']}.json"
    foreign = {**entries["reach_i3"], "key": "0" * 64}
    reach.write_text(json.dumps(foreign))
    (copy / f"{entries['fast_i3']['key']}.json").write_text("{not json")
    report, log = _build(copy)
    assert report["compiled"] == 2 and report["loaded"] == 0 and _solved(report)
    assert "manifest names another key" in log and "cannot be read" in log, log
    assert _entries(copy).keys() == entries.keys()


def test_two_processes_building_the_same_cold_entry_at_once_both_succeed(tmp_path):
    cache, go = tmp_path / "cache", tmp_path / "go"
    procs = [_start_build(cache, go) for _ in range(2)]
    deadline = time.monotonic() + 120
    while len(list(tmp_path.glob("go.ready-*"))) < 2:  # both imported and waiting: start them together
        assert all(p.poll() is None for p in procs), [p.communicate() for p in procs]
        assert time.monotonic() < deadline, "the builders did not start"
        time.sleep(0.01)
    go.touch()
    reports = []
    for proc in procs:
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
        assert "WARNING" not in err, err
        reports.append(json.loads(out.splitlines()[-1]))
    assert all(_solved(r) for r in reports)
    # each library compiled once: the process that found another compiling it waited and loaded what it stored
    assert sum(r["compiled"] for r in reports) == 2 and sum(r["loaded"] for r in reports) == 2, reports
    assert set(_entries(cache)) == {"reach_i3", "fast_i3"}
    assert not [p for p in cache.iterdir() if p.is_dir()]
    again, _ = _build(cache)
    assert again["loaded"] == 2 and again["compiled"] == 0


def test_an_unwritable_cache_directory_falls_back_with_one_warning(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    report, log = _build(blocker / "cache")
    assert report["compiled"] == 2 and report["loaded"] == 0 and _solved(report)
    assert log.count("cannot be written") == 1, log
    assert log.count("compiled the library (not cached)") == 2


def test_the_cache_directory_is_continuum_cache_else_the_user_cache(monkeypatch, tmp_path):
    import platformdirs

    monkeypatch.setenv(nlp.CACHE_ENV, str(tmp_path / "here"))
    assert nlp.cache_directory() == tmp_path / "here"
    monkeypatch.delenv(nlp.CACHE_ENV)
    assert nlp.cache_directory() == Path(platformdirs.user_cache_dir("continuum"))


def test_the_key_covers_every_source_and_command():
    library_key = nlp.library_key
    compiler = nlp.find_compiler() or "cc"
    key = library_key(["int a;", "int b;"], compiler, [["cc", "-O1", "a.c"]])
    assert key == library_key(["int a;", "int b;"], compiler, [["cc", "-O1", "a.c"]])
    assert len(key) == 64 and int(key, 16) >= 0
    others = {
        library_key(["int a;", "int b; "], compiler, [["cc", "-O1", "a.c"]]),
        library_key(["int a;int b;"], compiler, [["cc", "-O1", "a.c"]]),
        library_key(["int a;", "int b;"], compiler, [["cc", "-O2", "a.c"]]),
        library_key(["int a;", "int b;"], compiler, [["cc", "-O1", "a.c"], ["cc", "-shared"]]),
    }
    assert key not in others and len(others) == 4


def _cli(cache, *args) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, "cache", *args], env=_env(cache), capture_output=True, text=True, timeout=60)


def test_a_compiler_killed_while_others_wait_for_it_holds_nobody_up(tmp_path):
    """A process killed (SIGKILL) while it compiles an entry leaves no lock behind: the system releases it, and a
    process that wanted the same entry compiles it and solves."""
    cache, go = tmp_path / "cache", tmp_path / "go"
    go.touch()
    first = subprocess.Popen([sys.executable, "-c", BUILD, MODEL], env=_env(cache), stderr=subprocess.DEVNULL)
    second = None
    try:
        deadline = time.monotonic() + 120
        while not list(cache.glob("tmp-*")):  # the first one compiles (its lock taken first)
            assert first.poll() is None and time.monotonic() < deadline, "the first build never started compiling"
            time.sleep(0.005)
        assert list(cache.glob("*.lock"))
        second = _start_build(cache, go)
        while not list(tmp_path.glob("go.ready-*")):  # the second one is about to build
            assert second.poll() is None and time.monotonic() < deadline, second.communicate()
            time.sleep(0.005)
        first.send_signal(signal.SIGKILL)
        first.wait(10)
        out, err = second.communicate(timeout=120)
        assert second.returncode == 0, err
        report = json.loads(out.splitlines()[-1])
        assert _solved(report) and report["compiled"] >= 1
        assert set(_entries(cache)) == {"reach_i3", "fast_i3"}
    finally:
        for proc in (first, second):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait(10)


def test_cache_info_and_clear(copy):
    info = _cli(copy, "info")
    assert info.returncode == 0, info.stderr
    lines = info.stdout.splitlines()
    assert lines[0] == f"compiled-code cache: {copy}" and lines[1].startswith("2 entries, ")
    assert any(line.startswith("reach_i3 ") and "kB" in line for line in lines[3:])
    assert any(line.startswith("fast_i3 ") for line in lines[3:])
    payload = json.loads(_cli(copy, "info", "--json").stdout)
    assert payload["directory"] == str(copy) and len(payload["entries"]) == 2
    assert payload["total_size"] == sum(p.stat().st_size for p in copy.iterdir())
    stale, fresh = copy / "tmp-reach-stale", copy / "tmp-fast-busy"
    for folder in (stale, fresh):
        folder.mkdir()
        (folder / "shape_nlp.c").write_text("int x;\n")
    os.utime(stale, (time.time() - 3600, time.time() - 3600))
    (copy / "notes.txt").write_text("not the cache's")
    free, held = copy / f"{'b' * 64}.lock", copy / f"{'a' * 64}.lock"  # a process compiles the entry held
    free.touch()
    holder = os.open(held, os.O_RDWR | os.O_CREAT)
    fcntl.flock(holder, fcntl.LOCK_EX)
    size = payload["total_size"] + len("int x;\n")
    try:
        clear = _cli(copy, "clear")
    finally:
        os.close(holder)
    assert clear.returncode == 0, clear.stderr
    assert clear.stdout.strip() == f"removed 2 compiled libraries ({size / 1000:.1f} kB) from {copy}"
    assert sorted(p.name for p in copy.iterdir()) == sorted(["notes.txt", "tmp-fast-busy", held.name])
    empty = _cli(copy, "info")
    assert empty.returncode == 0 and empty.stdout.splitlines()[1] == "0 entries, 0 B"
    assert _cli(copy, "clear", "--json").stdout.count('"removed": 0') == 1
    missing = _cli(copy / "none", "info")
    assert missing.returncode == 0 and "0 entries" in missing.stdout
    assert _cli(copy).returncode == 2
