"""The machine and load footer every benchmark prints: what ran it, how busy it was, and the exact command.

A benchmark calls :func:`start_run` first thing (it notes the load average and the time) and prints
:func:`machine_footer` of that run at the end: the CPU model and architecture, the core count (and the cores
this process may use), the memory, the operating system, the Python, numpy, casadi, ruckig and eclipse-zenoh
versions, the load average at the start and at the end, the wall time and the command line. Figures taken on a
busy machine (a load average near or above the core count) move by 20-30 %; the footer says how busy it was.
"""

from __future__ import annotations

import os
import platform
import shlex
import sys
import time
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

#: Distributions whose versions the footer names (the ones the benchmarked code runs on).
PACKAGES = ("numpy", "casadi", "ruckig", "eclipse-zenoh")


def load_average() -> tuple[float, float, float]:
    """The 1, 5 and 15 minute load averages (NaN where the platform has none)."""
    try:
        return os.getloadavg()
    except (AttributeError, OSError):
        return (float("nan"),) * 3


@dataclass(frozen=True)
class Run:
    """The start of one benchmark run: its load average, its clock and its command line."""

    load: tuple[float, float, float] = field(default_factory=load_average)
    started: float = field(default_factory=time.perf_counter)
    argv: tuple[str, ...] = field(default_factory=lambda: tuple(sys.argv))


def start_run(argv: list[str] | None = None) -> Run:
    """Note the load average, the time and the command line at the start of a benchmark.

    ``argv``: the arguments the benchmark's ``main`` was given (default: the process's own).
    """
    if argv is None:
        return Run()
    return Run(argv=(sys.argv[0] if sys.argv else "?", *argv))


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux), else what :mod:`platform` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() in ("model name", "Model", "Hardware") and value.strip():
                return value.strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def usable_cores() -> int | None:
    """The cores this process may run on (its affinity), where the platform says."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None


def memory_gib() -> float | None:
    """Total memory (GiB), where the platform says."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    except (AttributeError, OSError, ValueError):
        return None


def package_version(name: str) -> str:
    """The installed version of a distribution, or "not installed"."""
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "not installed"


def machine_info(run: Run | None = None) -> dict:
    """The machine, the software and the load: what the footer says, as a dict (for JSON output)."""
    info = {
        "cpu": cpu_model(),
        "architecture": platform.machine(),
        "cores": os.cpu_count(),
        "usable_cores": usable_cores(),
        "memory_gib": memory_gib(),
        "os": platform.platform(),
        "python": f"{platform.python_implementation()} {platform.python_version()}",
        "packages": {name: package_version(name) for name in PACKAGES},
        "load_average_end": load_average(),
    }
    if run is not None:
        info["load_average_start"] = run.load
        info["wall_time"] = time.perf_counter() - run.started
        info["command"] = command_line(run)
    return info


def command_line(run: Run) -> str:
    """The command that ran the benchmark, as it would be typed from the repository's root."""
    script, *args = run.argv or ("?",)
    path = Path(script)
    if path.suffix == ".py" and path.parent.name == "bench":
        script = f"bench/{path.name}"
    return shlex.join(["python", script, *args])


def _load(values: tuple[float, float, float]) -> str:
    return " ".join(f"{value:.2f}" for value in values)


def machine_footer(run: Run | None = None) -> str:
    """The footer: machine, software, load average (at the start and the end of ``run``), wall time, command."""
    info = machine_info(run)
    cores = f"{info['cores']} cores"
    if info["usable_cores"] is not None and info["usable_cores"] != info["cores"]:
        cores += f" ({info['usable_cores']} usable)"
    memory = f", {info['memory_gib']:.1f} GiB" if info["memory_gib"] is not None else ""
    packages = ", ".join(f"{name} {version}" for name, version in info["packages"].items())
    if run is None:
        load = f"load average {_load(info['load_average_end'])}"
    else:
        load = (
            f"load average {_load(info['load_average_start'])} at the start, "
            f"{_load(info['load_average_end'])} at the end (1, 5, 15 min); wall time {info['wall_time']:.1f} s"
        )
    lines = [
        f"machine: {info['cpu']} ({info['architecture']}), {cores}{memory}, {info['os']}",
        f"software: {info['python']}, {packages}",
        load,
    ]
    if run is not None:
        lines.append(f"command: `{info['command']}`")
    return "\n".join(lines)


if __name__ == "__main__":
    print(machine_footer(start_run()))
