"""Shared fixtures and test tiers.

Markers (see ``pyproject.toml``): ``slow`` for tests that take more than a few
seconds, ``integration`` for tests over real zenoh sessions or subprocesses.
``python -m pytest -q -m "not slow and not integration"`` runs the fast tier.
The independent oracles live in ``tests/oracles.py``.

The compiled-code cache is shared by the whole run: ``CONTINUUM_CACHE`` is set to a directory in pytest's
cache (``.pytest_cache/d/continuum-compiled``) unless it is set already (or pytest runs without its cache
plugin: then the user's cache directory is used), so the planners built in the tests
and the ``continuum`` subprocesses they start compile each library once.

Ctrl-C reaches the subprocesses the tests interrupt however the run was started: a shell without job
control starts a background job with SIGINT ignored, and a process inherits that (Python then installs no
KeyboardInterrupt handler); with Python's own handler installed here, every subprocess starts with the
default instead.
"""

from __future__ import annotations

import os
import signal

import pytest

import planner
from planner.nlp import CACHE_ENV

ALL_MODELS = planner.available_models()

MULTI_SECTION_MODELS = [n for n in ALL_MODELS if planner.load_model(n).n_sections > 1]


def pytest_configure(config):
    """One compiled-code cache for the run (and the subprocesses it starts), unless the user chose one; Ctrl-C
    as Python's default in this process, so that the subprocesses do not inherit SIGINT ignored."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    cache = getattr(config, "cache", None)  # (absent with -p no:cacheprovider: then the user's cache is used)
    if not os.environ.get(CACHE_ENV) and cache is not None:
        os.environ[CACHE_ENV] = str(cache.mkdir("continuum-compiled"))


class BuiltOnFirstUse(dict):
    """A dict whose value for a model name of ``names`` (default: every shipped model) is built the first time
    it is asked for (``build(name)``): a worker builds only the planners its tests use."""

    def __init__(self, build, names=ALL_MODELS):
        super().__init__()
        self._build, self._names = build, frozenset(names)

    def __missing__(self, name):
        if name not in self._names:
            raise KeyError(name)
        value = self[name] = self._build(name)
        return value


@pytest.fixture(scope="session")
def robots() -> dict:
    """One :class:`planner.Robot` per shipped model."""
    return {name: planner.load_robot(name) for name in ALL_MODELS}


@pytest.fixture(scope="session")
def reach_planners(robots) -> dict:
    """One compiled :class:`planner.ReachPlanner` per shipped model, built once for the whole run when first
    used, with no environment: these exercise the kinematics and the limits on random feasible shapes, some of
    which dip below the base plane (tests/test_environment.py covers the mount and obstacles)."""
    return BuiltOnFirstUse(lambda name: planner.ReachPlanner(robots[name], environment=planner.Environment.none()))
