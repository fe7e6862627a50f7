"""The ``continuum`` command line: :func:`main` and :func:`build_parser` (in :mod:`service.cli.main`), the
shared options and printing (:mod:`service.cli.common`), and a module per group of commands: ``shapes``
(kinematics and limits), ``plan`` (reach and trajectories), ``grasp``, ``figures``, ``environment``,
``teleop`` (with ``gamepad``), ``physics`` (the simulated controllers), ``network`` (serve, request, router,
controller-sim, demo; the ``demo`` module) and ``cache``. The command modules import ``common`` only, and
``main`` imports them: the imports point one way.
"""

from service.cli.main import build_parser, main

__all__ = ["build_parser", "main"]
