"""Shared fixtures and test tiers.

Markers (see ``pyproject.toml``): ``slow`` for tests that take more than a few
seconds, ``integration`` for tests over real zenoh sessions or subprocesses.
``python -m pytest -q -m "not slow and not integration"`` runs the fast tier.
The independent oracles live in ``tests/oracles.py``.
"""

from __future__ import annotations

import pytest

import planner

ALL_MODELS = planner.available_models()
MULTI_SECTION_MODELS = [n for n in ALL_MODELS if planner.load_model(n).n_sections > 1]


@pytest.fixture(scope="session")
def robots() -> dict:
    """One :class:`planner.Robot` per shipped model."""
    return {name: planner.load_robot(name) for name in ALL_MODELS}


@pytest.fixture(scope="session")
def reach_planners(robots) -> dict:
    """One compiled :class:`planner.ReachPlanner` per shipped model, built once for the whole run, with no
    environment: these exercise the kinematics and the limits on random feasible shapes, some of which dip
    below the base plane (tests/test_environment.py covers the mount and obstacles)."""
    return {name: planner.ReachPlanner(robot, environment=planner.Environment.none()) for name, robot in robots.items()}
