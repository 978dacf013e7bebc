"""The operator's scripts: a block evaluation (``batch``, used by the compiled loop) equals
the one-time call bit for bit, across segment and phase switches."""

import numpy as np
import pytest

from twin import scenarios
from twin.kinematics import HapticMaster
from twin.scenarios.scripts import down_and_press, free_motion_script, hold_then_release

HOME = HapticMaster().home_pose


@pytest.mark.parametrize("script", [
    free_motion_script(scenarios.parameters("free-motion", duration=2.0)),
    hold_then_release(HOME, 0.5),
    down_and_press(HOME, 0.08, 0.8, 0.3),
], ids=["segments", "hold-release", "down-press"])
def test_batch_equals_calls(script):
    ts = np.cumsum(np.full(2600, 1e-3)) - 1e-3  # across every switch, and past the end
    T, tw, act = script.batch(ts)
    for k, t in enumerate(ts.tolist()):
        one = script(t)
        assert bool(act[k]) == (one is not None)
        if one is not None:
            np.testing.assert_array_equal(T[k], one[0])
            np.testing.assert_array_equal(tw[k], one[1])
