"""Four-cable sections: setpoints off every constant-curvature arc are refused."""

import numpy as np

import planner
from planner.safety import ARC_TOLERANCE, limit_violations


def test_off_arc_four_cable_setpoints_are_violations():
    model = planner.load_model("tendon-4c")
    config = np.array([[0.16, 3.0, 0.4], [0.15, 5.0, -2.0]])
    lengths = np.stack([planner.lengths_from_config(s, c) for s, c in zip(model.sections, config)])
    # On the arc: l1 + l3 == l2 + l4 for 90 deg spacing.
    np.testing.assert_allclose(lengths[:, 0] + lengths[:, 2], lengths[:, 1] + lengths[:, 3], atol=1e-15)
    assert limit_violations(model, planner.tangle(model, lengths)) == []
    off = lengths.copy()
    off[1, 0] += 10 * ARC_TOLERANCE  # breaks l1 + l3 == l2 + l4 in section 2 only, still inside the box
    problems = limit_violations(model, planner.tangle(model, off))
    assert len(problems) == 1 and "section 2" in problems[0] and "arc" in problems[0]
    tiny = lengths.copy()
    tiny[1, 0] += 0.1 * ARC_TOLERANCE
    assert limit_violations(model, planner.tangle(model, tiny)) == []
