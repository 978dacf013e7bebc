"""Parity of the compiled loop with the golden logs recorded from the Python loop it
replaced (tests/golden/record.py, main 563e1c4): every numeric value of every topic, at the
full 1 kHz rate, for 2 s of every scenario.

Identical bit for bit where the same operations run in the same order (everything but the
topics listed below).  Within 1e-12 (absolute, in SI units) where the operation order
changed:

* ``/closure`` (every case): the connect residual is computed from the bodies' poses and
  the anchors, no longer read from MuJoCo's constraint rows (values ~1e-9 m, which agree to
  ~1e-16 m); it is a diagnostic, fed back nowhere.

Everything else is bit-identical, including the gravity models, which now run on the
scene's own model instead of a second one (the same masses, the same LAPACK), and every
3x3 product, which the kernels compute with numpy's own BLAS (``np.dot``) in the original
association.

``/tf`` is compared with the same-stamp poses (``/master/stylus``, ``/slave/pose``): the
Python loop stamped the frames 1 ms late (issue: loop defects); the golden ``/tf`` at
t + 1 ms must equal the new frames at t.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from twin import scenarios
from twin.log.ticks import TELEOP_LAYOUT
from twin.teleop.loop import BLOCK_TICKS, TeleopLoop

GOLDEN = Path(__file__).parent / "golden"
sys.path.insert(0, str(GOLDEN))
from record import CASES  # noqa: E402

#: (case, topic) pairs allowed to differ by at most TOL (see the module docstring).
TOL = 1e-12
REORDERED = {(case, "/closure") for case in CASES}


def _rows(case: str) -> np.ndarray:
    scenario, sets = CASES[case]
    cfg, script, push = scenarios.get(scenario).build(scenarios.parameters(scenario, sets))
    loop = TeleopLoop(cfg, script, push)
    n = round(cfg.duration / cfg.control_dt)
    out = []
    while n > 0:
        k = min(n, BLOCK_TICKS)
        out.append(loop.run(k).copy())
        n -= k
    return np.concatenate(out)


@pytest.fixture(scope="module", params=list(CASES))
def case(request):
    return request.param, _rows(request.param), np.load(GOLDEN / f"{request.param}.npz")


def test_every_value_of_every_topic_matches_the_golden_log(case):
    name, rows, golden = case
    compared = 0
    for tl in TELEOP_LAYOUT.topics:
        for field, width in tl.fields:
            key = f"{tl.topic}|{field}"
            if key not in golden.files:
                continue
            col = TELEOP_LAYOUT.column(tl.topic, field)
            want = golden[key].astype(float).reshape(len(rows), width)
            got = rows[:, col:col + width]
            if (name, None) in REORDERED or (name, tl.topic) in REORDERED:
                np.testing.assert_allclose(got, want, rtol=0, atol=TOL, err_msg=key)
            else:
                np.testing.assert_array_equal(got, want, err_msg=key)
            compared += 1
    # format 1 stored the time as integer nanoseconds
    np.testing.assert_array_equal(np.round(rows[:, 0] * 1e9),
                                  np.round(golden["/master/joint_state|t"] * 1e9))
    assert compared == 22  # every field of the ten topics of format 1


def test_tf_frames_are_the_poses_of_their_own_stamp(case):
    """The golden /tf, stamped t + 1 ms, holds the poses of t: the rows' poses of t."""
    name, rows, golden = case
    t = rows[:, 0]
    for child, topic in (("stylus", "/master/stylus"), ("tool", "/slave/pose")):
        parent = "master_base" if child == "stylus" else "slave_base"
        stamp = golden[f"/tf|{parent}>{child}|t"]
        k = np.searchsorted(t, stamp - 1e-3 - 1e-9)
        assert np.allclose(t[k], stamp - 1e-3, atol=1e-12, rtol=0)
        col = TELEOP_LAYOUT.column(topic, "pose.position")
        tol = TOL if (name, None) in REORDERED else 0.0
        np.testing.assert_allclose(rows[k, col:col + 3],
                                   golden[f"/tf|{parent}>{child}|translation"], atol=tol,
                                   rtol=0)
        np.testing.assert_allclose(rows[k, col + 3:col + 7],
                                   golden[f"/tf|{parent}>{child}|rotation"], atol=tol,
                                   rtol=0)
