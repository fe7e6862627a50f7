"""The zenoh side of the product, by role: :mod:`service.protocol` (messages, keys, sessions, the client),
:mod:`service.node` (the planner service), :mod:`service.sim` (simulated controllers) and
:mod:`service.cli` (the ``continuum`` command). Imports point one way: ``cli`` -> ``node``, ``sim`` ->
``protocol`` -> :mod:`planner`.
"""
