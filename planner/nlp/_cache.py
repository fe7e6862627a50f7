"""A disk cache of the compiled NLP libraries, so that a planner built again starts without the C compiler.

Every library the planner compiles (the IPOPT NLP functions, the fast path) is stored as ``<key>.so`` with a
``<key>.json`` manifest in :func:`cache_directory` (``$CONTINUUM_CACHE``, else the user cache directory).
The key is a SHA-256 over everything that changes the library: what its C code is generated from (the
serialized CasADi functions and the text around them, :func:`code_identity`: the code itself is generated only
when the library is compiled, so a planner that finds its library starts without generating it), the compiler
(its resolved path and ``--version``), the compile and link commands, the CasADi and package versions, the
machine and :data:`CACHE_FORMAT`; an entry is reused only for code generated from identical functions.

Entries are written by compiling in a temporary directory inside the cache directory and moving the
library, then the manifest, onto their names (:func:`os.replace`), so processes building the same entry at
once all succeed. A process compiles an entry holding an exclusive lock on ``<key>.lock`` (``flock``, so the
system releases it when the process dies); another process that wants the same entry meanwhile waits for
that lock (up to :data:`LOCK_WAIT`) and loads what the first stored, instead of compiling it a second
time. A library is loaded only when its manifest names the wanted key and its SHA-256 matches the
manifest's; anything else (unreadable manifest, foreign key, changed library, failed load) is logged and
compiled again. A cache directory that cannot be written: the compiler runs in a temporary directory, as
without a cache (one warning per process).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import logging
import os
import platform
import re
import shutil
import subprocess
import tempfile
import threading
import time
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

try:
    import fcntl
except ImportError:  # (not POSIX: no lock; processes building the same entry at once each compile it)
    fcntl = None

log = logging.getLogger(__name__)

#: Environment variable naming the cache directory (default: the user cache directory of ``continuum``).
CACHE_ENV = "CONTINUUM_CACHE"
#: Version of the entry layout and key recipe; a change makes every older entry unused.
CACHE_FORMAT = 2
#: Prefix of the temporary directories compilers run in (removed by :func:`clear_cache` when left over).
STAGING_PREFIX = "tmp-"
#: A build directory untouched for this long (s) is left over (a compile that runs gives up after 300 s).
STAGING_STALE = 900.0

#: How long (s) a process waits for another's compile of the entry it wants before compiling it itself.
LOCK_WAIT = 300.0

_ENTRY = re.compile(r"^[0-9a-f]{64}\.(so|json)$")
_LOCK = re.compile(r"^[0-9a-f]{64}\.lock$")
_counts = {"loaded": 0, "compiled": 0}
_counts_lock = threading.Lock()
_warned_unwritable: set[str] = set()


@dataclass(frozen=True)
class CacheEntry:
    """One stored library, as read from its manifest.

    Attributes
    ----------
    key : str
        The SHA-256 key (hex).
    path : pathlib.Path
        The library.
    name : str
        What it was compiled for (``fast_air_octor``, ``reach_air_octor``; ``"?"`` without a valid manifest).
    size : int
        Bytes of the library and its manifest.
    created : float or None
        When it was stored (Unix time).
    casadi_version, compiler : str
    """

    key: str
    path: Path
    name: str
    size: int
    created: float | None
    casadi_version: str
    compiler: str


def cache_directory() -> Path:
    """Where compiled libraries are kept: ``$CONTINUUM_CACHE``, else the user cache directory of ``continuum``."""
    chosen = os.environ.get(CACHE_ENV)
    if chosen:
        return Path(chosen).expanduser()
    import platformdirs

    return Path(platformdirs.user_cache_dir("continuum"))


def cache_counts() -> dict[str, int]:
    """How many libraries this process ``loaded`` from the cache and how many it ``compiled``."""
    with _counts_lock:
        return dict(_counts)


def _count(what: str) -> None:
    with _counts_lock:
        _counts[what] += 1


@functools.lru_cache(maxsize=8)
def compiler_identity(compiler: str) -> str:
    """The compiler's resolved path and its ``--version`` output (run once per process and compiler)."""
    path = os.path.realpath(compiler)
    try:
        out = subprocess.run([path, "--version"], capture_output=True, text=True, timeout=60)
        version = out.stdout + out.stderr
    except (OSError, subprocess.SubprocessError) as exc:
        version = f"unknown ({exc})"
    return f"{path}\n{version}"


@functools.lru_cache(maxsize=1)
def package_version() -> str:
    """The installed ``continuum-planner`` version, ``"dev"`` when not installed."""
    import importlib.metadata  # (only when a key is needed: it costs 30 ms at import)

    try:
        return importlib.metadata.version("continuum-planner")
    except importlib.metadata.PackageNotFoundError:
        return "dev"


def code_identity(functions: Sequence[ca.Function], *texts: str) -> list[str]:
    """What determines the C code generated from ``functions`` exactly, for :func:`library_key`.

    Parameters
    ----------
    functions : sequence of casadi.Function
        The functions the code is generated from (or derived from: an NLP's oracle determines the derivative
        functions CasADi builds from it), each serialized.
    *texts : str
        Everything else the generator's output depends on: the names of the functions generated, how they
        are split into translation units, the code written around them.

    Returns
    -------
    list of str
        Cheap to compute (milliseconds where generating the code takes seconds) and equal exactly when the
        generated code is (for one CasADi version, which the key holds too).
    """
    return [function.serialize() for function in functions] + list(texts)


def library_key(sources: Sequence[str], compiler: str, commands: Sequence[Sequence[str]]) -> str:
    """The cache key of a library: SHA-256 (hex) over what its code is, compiler, commands and versions.

    Parameters
    ----------
    sources : sequence of str
        What determines the text of every translation unit exactly, in order (:func:`code_identity`), or
        that text itself.
    compiler : str
        The compiler's path (:func:`compiler_identity` is hashed).
    commands : sequence of sequence of str
        Every compile and link command, flags included, with file names relative to the build directory.
    """
    digest = hashlib.sha256()
    parts = [
        f"format {CACHE_FORMAT}",
        compiler_identity(compiler),
        f"casadi {ca.__version__}",
        f"continuum-planner {package_version()}",
        f"machine {platform.machine()}",
        *(json.dumps(list(command)) for command in commands),
        *sources,
    ]
    for part in parts:
        data = part.encode("utf-8")
        digest.update(len(data).to_bytes(8, "little"))
        digest.update(data)
    return digest.hexdigest()


def _file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _read_manifest(path: Path) -> dict:
    """The manifest at ``path`` (``ValueError`` when it is not a JSON object, ``OSError`` when unreadable)."""
    data = json.loads(path.read_text(encoding="utf-8"))
    if not isinstance(data, dict):
        raise ValueError("the manifest is not a JSON object")
    return data


def find_library(key: str, name: str) -> Path | None:
    """The stored library of ``key``, checked against its manifest; ``None`` when absent or not valid.

    A manifest that cannot be read, names another key, or whose SHA-256 does not match the library's is
    logged as a warning (the caller compiles again and the entry is replaced).
    """
    directory = cache_directory()
    manifest, library = directory / f"{key}.json", directory / f"{key}.so"
    if not manifest.exists():
        return None
    try:
        data = _read_manifest(manifest)
        if data.get("key") != key:
            problem = f"its manifest names another key ({str(data.get('key'))[:12]}...)"
        elif _file_sha256(library) != data.get("sha256"):
            problem = "the library does not match its manifest's SHA-256 (truncated or changed)"
        else:
            return library
    except (OSError, ValueError) as exc:
        problem = f"its manifest or library cannot be read ({exc})"
    log.warning("%s: not using the cached library %s: %s; compiling it again", name, library, problem)
    return None


def staging_directory(name: str) -> tuple[Path, bool]:
    """A new empty directory to compile ``name`` in, and whether it is inside the cache directory.

    Outside (a system temporary directory) when the cache directory cannot be created or written, with one
    warning per process and directory.
    """
    directory = cache_directory()
    try:
        directory.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(prefix=f"{STAGING_PREFIX}{name}-", dir=directory)), True
    except OSError as exc:
        if str(directory) not in _warned_unwritable:
            _warned_unwritable.add(str(directory))
            log.warning(
                "the compiled-code cache %s cannot be written (%s); compiling in a temporary directory instead "
                "(set %s to a writable directory)",
                directory,
                exc,
                CACHE_ENV,
            )
        return Path(tempfile.mkdtemp(prefix=f"continuum-{name}-")), False


def store_library(key: str, name: str, built: Path, compiler: str) -> Path:
    """Move the library ``built`` (in a :func:`staging_directory` of the cache) into the cache as ``key``,
    then its manifest; the stored library's path."""
    directory = cache_directory()
    manifest = {
        "format": CACHE_FORMAT,
        "key": key,
        "sha256": _file_sha256(built),
        "size": built.stat().st_size,
        "name": name,
        "created": time.time(),
        "casadi_version": ca.__version__,
        "compiler": compiler_identity(compiler).splitlines()[0],
    }
    staged_manifest = built.parent / f"{key}.json"
    staged_manifest.write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    final = directory / f"{key}.so"
    os.replace(built, final)
    os.replace(staged_manifest, directory / f"{key}.json")
    return final


class _EntryLock:
    """The exclusive lock of one cache entry (``<key>.lock``, ``flock``): :meth:`take` it, :meth:`release` it
    (idempotent; also when the object is collected, and by the system when the process dies)."""

    def __init__(self, key: str):
        self._path, self._fd = cache_directory() / f"{key}.lock", None
        self.held_elsewhere = False  # the last take found another process holding it
        weakref.finalize(self, _EntryLock._close, self.__dict__)

    def take(self, wait: float) -> bool:
        """Take the lock, waiting up to ``wait`` seconds; whether it is held. Not held when another process held it
        all that time (:attr:`held_elsewhere`) or it cannot be had (no ``fcntl``, a cache directory that cannot be
        written: then nothing is locked, as before there was a lock)."""
        self.held_elsewhere = False
        if fcntl is None or self._fd is not None:
            return self._fd is not None
        try:
            self._path.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(self._path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError:
            return False
        deadline = time.monotonic() + wait
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                if time.monotonic() < deadline:
                    time.sleep(0.02)
                    continue
                self.held_elsewhere = True
            except OSError:
                pass
            else:
                self._fd = fd
                return True
            os.close(fd)
            return False

    def release(self) -> None:
        _EntryLock._close(self.__dict__)

    @staticmethod
    def _close(state: dict) -> None:
        fd, state["_fd"] = state.get("_fd"), None
        if fd is not None:
            with contextlib.suppress(OSError):
                os.close(fd)


class LibraryBuild:
    """A library found in the cache or compiled into it: started by the constructor, loaded by :meth:`finish`.

    Parameters
    ----------
    key : str
        :func:`library_key` of the sources and commands ``start`` compiles.
    name : str
        What the library is for (logs, manifest).
    compiler : str
    start : callable
        ``start(directory) -> wait``: begins compiling into the (empty) ``directory``; ``wait()`` finishes and
        returns the path of the library built there.
    load : callable
        ``load(path) -> object``: loads a library; ``OSError`` or ``RuntimeError`` when it cannot.

    Notes
    -----
    When the cache holds a valid entry the constructor starts nothing and :meth:`finish` loads it; when that
    load fails the entry is compiled again (synchronously) and replaced. When another process holds the
    entry's lock (it is compiling it), the constructor starts nothing either and :meth:`finish` waits for that
    lock, then loads what that process stored (or compiles, when it stored nothing).
    """

    def __init__(self, key: str, name: str, compiler: str, start: Callable, load: Callable):
        self.key, self.name = key, name
        self._compiler, self._start, self._load = compiler, start, load
        t0 = time.perf_counter()
        self._wait = self._staging = None
        self._lock = _EntryLock(key)
        absent = not (cache_directory() / f"{key}.json").exists()
        self._cached = find_library(key, name)
        if self._cached is None and self._lock.take(wait=0.0) and absent:
            self._cached = find_library(key, name)  # (stored by a process that held the lock until just now)
            if self._cached is not None:
                self._lock.release()
        # another process compiling it holds its lock: then finish waits for that process, and loads what it stored
        self._queued = self._cached is None and self._lock.held_elsewhere
        self._t0 = t0 if self._cached is None else None  # a compile's time runs from here, a load's own only
        self._lookup = time.perf_counter() - t0
        if self._cached is None and not self._queued:
            self._begin()

    def _after_queue(self) -> None:
        """Wait for the other process's compile; then load what it stored, or compile it here."""
        self._queued = False
        t0 = time.perf_counter()
        self._lock.take(wait=LOCK_WAIT)
        self._cached = find_library(self.key, self.name)
        log.info("%s: waited %.2f s for another process compiling the library", self.name, time.perf_counter() - t0)
        if self._cached is None:
            self._begin()
        else:
            self._lock.release()

    def _begin(self) -> None:
        staging, inside = staging_directory(self.name)
        self._staging, self._inside = staging, inside
        weakref.finalize(self, shutil.rmtree, staging, True)  # a build never finished leaves nothing
        try:
            self._wait = self._start(staging)
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)
            raise

    def finish(self):
        """Load the library (after the compiler, when it runs); what ``load`` returned."""
        if self._queued:
            self._after_queue()
        if self._cached is not None:
            path, self._cached = self._cached, None
            t0 = time.perf_counter()
            try:
                loaded = self._load(path)
            except (OSError, RuntimeError) as exc:
                log.warning(
                    "%s: the cached library %s could not be loaded (%s); compiling it again", self.name, path, exc
                )
                self._t0 = time.perf_counter()
                self._begin()
            else:
                _count("loaded")
                seconds = self._lookup + time.perf_counter() - t0
                log.info("%s: loaded the compiled library from the cache in %.3f s", self.name, seconds)
                return loaded
        staging, wait = self._staging, self._wait
        try:
            final = built = Path(wait())
            if self._inside:
                try:
                    final = store_library(self.key, self.name, built, self._compiler)
                except OSError as exc:
                    self._inside = False
                    log.warning("%s: could not store the compiled library in the cache (%s)", self.name, exc)
                    if not built.exists():  # moved into place before the manifest failed
                        final = cache_directory() / f"{self.key}.so"
            loaded = self._load(final)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
            self._lock.release()
        _count("compiled")
        where = "into the cache" if self._inside else "(not cached)"
        log.info("%s: compiled the library %s in %.2f s", self.name, where, time.perf_counter() - self._t0)
        return loaded


def cache_entries() -> list[CacheEntry]:
    """Every library in :func:`cache_directory`, oldest first (those without a valid manifest last)."""
    directory = cache_directory()
    if not directory.is_dir():
        return []
    entries = []
    for library in directory.glob("*.so"):
        if not _ENTRY.match(library.name):
            continue
        key = library.stem
        manifest = directory / f"{key}.json"
        size = library.stat().st_size + (manifest.stat().st_size if manifest.exists() else 0)
        try:
            data = _read_manifest(manifest)
        except (OSError, ValueError):
            data = {}
        created = data.get("created")
        entries.append(
            CacheEntry(
                key,
                library,
                str(data.get("name", "?")),
                size,
                float(created) if isinstance(created, int | float) else None,
                str(data.get("casadi_version", "?")),
                str(data.get("compiler", "?")),
            )
        )
    return sorted(entries, key=lambda e: (e.created is None, e.created or 0.0, e.name))


def clear_cache() -> tuple[int, int]:
    """Remove every library, manifest and left-over build directory from :func:`cache_directory`.

    Only the cache's own files are touched (``<key>.so``, ``<key>.json``, ``<key>.lock`` no process holds, and
    ``tmp-*`` directories untouched for :data:`STAGING_STALE` seconds: younger ones may hold a compiler at work).

    Returns
    -------
    tuple of (int, int)
        Libraries removed, and bytes freed.
    """
    directory = cache_directory()
    if not directory.is_dir():
        return 0, 0
    libraries = freed = 0
    for path in directory.iterdir():
        if path.is_dir() and path.name.startswith(STAGING_PREFIX):
            if time.time() - path.stat().st_mtime < STAGING_STALE:
                continue  # a compiler may be running in it
            freed += sum(f.stat().st_size for f in path.rglob("*") if f.is_file())
            shutil.rmtree(path, ignore_errors=True)
        elif path.is_file() and _LOCK.match(path.name):
            lock = _EntryLock(path.stem)
            if lock.take(wait=0.0):  # (not when held: a process compiles that entry)
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()
                lock.release()
        elif path.is_file() and _ENTRY.match(path.name):
            size = path.stat().st_size
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
                freed += size
                libraries += path.suffix == ".so"
    return libraries, freed
