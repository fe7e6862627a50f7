"""The planner service itself: :class:`~service.node.server.PlannerService` and the roles it is built from --
the plan worker, the teleop worker, the setpoint streamer and its brake, and the intakes of the
controller's state and of the environment. Each translates messages to planner calls and back; the
policy lives in :mod:`planner`. It imports :mod:`service.protocol` only.
"""
