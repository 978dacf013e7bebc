"""Regression snapshot of the loop: every numeric value of the ten topics of the original
log format, at the full 1 kHz rate, for 2 s of every scenario, bit for bit
(tests/golden/*.npz, tests/golden/record.py).

The goldens were first recorded from the Python loop (main 563e1c4), and the compiled loop
that replaced it reproduced them bit for bit, but for ``/closure`` within 1e-12 m (the
connect residual is now computed from the bodies' poses and the anchors, not read from
MuJoCo's constraint rows), and for ``/tf``, which the Python loop stamped 1 ms late.  They
have since been re-recorded from the compiled loop where behaviour changed on purpose (the
F/T sensor's whole counts, the rendered force's start at the first tared sample; record.py
lists them): any other change of any value fails here, and a change meant re-records them
and says which topics changed and why.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from twin.log.ticks import TELEOP_LAYOUT

GOLDEN = Path(__file__).parent / "golden"
sys.path.insert(0, str(GOLDEN))
from record import CASES, loop_rows  # noqa: E402


def _rows(case: str) -> np.ndarray:
    return loop_rows(case)[0]


@pytest.fixture(scope="module", params=list(CASES))
def case(request):
    return request.param, _rows(request.param), np.load(GOLDEN / f"{request.param}.npz")


def test_every_value_of_every_topic_matches_the_golden_log(case):
    _, rows, golden = case
    compared = 0
    for tl in TELEOP_LAYOUT.topics:
        for field, width in tl.fields:
            key = f"{tl.topic}|{field}"
            if key not in golden.files:
                continue
            col = TELEOP_LAYOUT.column(tl.topic, field)
            want = golden[key].astype(float).reshape(len(rows), width)
            got = rows[:, col:col + width]
            np.testing.assert_array_equal(got, want, err_msg=key)
            compared += 1
    # format 1 stored the time as integer nanoseconds
    np.testing.assert_array_equal(np.round(rows[:, 0] * 1e9),
                                  np.round(golden["/master/joint_state|t"] * 1e9))
    assert compared == 22  # every field of the ten topics of format 1
