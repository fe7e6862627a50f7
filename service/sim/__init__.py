"""Simulated controllers that speak the protocol: the kinematic one (:mod:`~service.sim.controller`) and
the MuJoCo one (:mod:`~service.sim.physics`). They import :mod:`service.protocol` only.
"""
