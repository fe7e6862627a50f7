"""The cache command: what the compiled-code cache holds, and clearing it."""

from __future__ import annotations

import time

from planner import nlp
from service.cli.common import add_json_option, emit


def fmt_bytes(size: int) -> str:
    """``"1.2 MB"``: a size in bytes, in the largest unit that keeps it at least 1."""
    value = float(size)
    for unit in ("B", "kB", "MB"):
        if value < 1000.0:
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1000.0
    return f"{value:.1f} GB"


def fmt_age(seconds: float | None) -> str:
    """``"3 min"``, ``"5 h"``, ``"2 d"``: how long ago, roughly; ``"?"`` when unknown."""
    if seconds is None:
        return "?"
    seconds = max(seconds, 0.0)
    for limit, unit, per in ((60, "s", 1), (3600, "min", 60), (86400, "h", 3600)):
        if seconds < limit:
            return f"{seconds / per:.0f} {unit}"
    return f"{seconds / 86400:.0f} d"


def cmd_cache_info(args) -> int:
    """Where the compiled-code cache is and what it holds."""
    directory = nlp.cache_directory()
    entries = nlp.cache_entries()
    now = time.time()
    total = sum(e.size for e in entries)
    payload = {
        "directory": str(directory),
        "entries": [
            {
                "key": e.key,
                "name": e.name,
                "size": e.size,
                "created": e.created,
                "casadi_version": e.casadi_version,
                "compiler": e.compiler,
            }
            for e in entries
        ],
        "total_size": total,
    }
    count = f"{len(entries)} entr{'y' if len(entries) == 1 else 'ies'}"
    lines = [f"compiled-code cache: {directory}", f"{count}, {fmt_bytes(total)}"]
    if entries:
        width = max(len(e.name) for e in entries)
        lines.append(f"{'name':<{width}} {'size':>9} {'age':>7}  casadi")
        for e in entries:
            age = fmt_age(None if e.created is None else now - e.created)
            lines.append(f"{e.name:<{width}} {fmt_bytes(e.size):>9} {age:>7}  {e.casadi_version}")
    emit(args, payload, "\n".join(lines))
    return 0


def cmd_cache_clear(args) -> int:
    """Remove every compiled library (and left-over build directories) from the cache."""
    directory = nlp.cache_directory()
    removed, freed = nlp.clear_cache()
    payload = {"directory": str(directory), "removed": removed, "freed_bytes": freed}
    noun = "library" if removed == 1 else "libraries"
    emit(args, payload, f"removed {removed} compiled {noun} ({fmt_bytes(freed)}) from {directory}")
    return 0


def register(sub) -> None:
    """Add the ``cache`` command to the ``continuum`` parser."""
    p = sub.add_parser(
        "cache",
        help="show or clear the compiled-code cache (libraries compiled once, loaded by every later planner)",
    )
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    q = actions.add_parser(
        "info", help=f"say where the cache is (${nlp.CACHE_ENV}, else the user cache directory) and what it holds"
    )
    add_json_option(q)
    q.set_defaults(func=cmd_cache_info)
    q = actions.add_parser("clear", help="remove every compiled library from the cache (they are compiled again)")
    add_json_option(q)
    q.set_defaults(func=cmd_cache_clear)
