"""The numerical tolerances of the feasibility contract, defined once."""

#: Slack (m) on every length and actuator travel limit: far below any actuator's
#: resolution, far above the floating-point round-off of the tangle map.
LENGTH_TOLERANCE = 1e-9

#: Largest distance (m) of a section's lengths from a constant-curvature arc with
#: N > 3 cables. Rest-to-rest trajectory legs are exact to round-off; legs through
#: moving states inherit Ruckig's ~1e-8 m end-position precision.
ARC_TOLERANCE = 1e-6
