"""A numba-compiled controller of the user's own runs inside the compiled block of ticks
(twin.controllers.compiled, ``kernel.run_block_user``): the same run as on the Python path,
tick for tick, and the same safety layer around it when it fails."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from twin import scenarios
from twin.log.ticks import TELEOP_LAYOUT as L
from twin.teleop.loop import TeleopLoop

EFFORT_S = L.column("/slave/joint_state", "effort")
CURRENT = L.column("/master/motors", "current")
TIMING = L.column("/loop/timing", "controller_s")


def _loop(name, controllers, **overrides):
    p = scenarios.parameters(name, [f"{k}={v}" for k, v in overrides.items()])
    cfg, script, push = scenarios.get(name).build(p)
    return TeleopLoop(cfg, script, push, controllers=controllers)


def _rows(loop, ticks):
    return np.concatenate([loop.run(50).copy() for _ in range(ticks // 50)])


@numba.njit
def _pd(t, T_cmd, q, ft):
    """A joint spring to the ready posture (N m per rad; no damping, no gravity model: a
    controller, not a good one)."""
    ready = np.array([0.0, np.pi / 2, 0.0, 0.0, -np.pi / 2, 0.0])
    return 400.0 * (ready - q)


@numba.njit
def _spring_home(t, counts, wrench):
    """10 mA on every motor, whatever it reads (A)."""
    return np.full(7, 0.01)


def test_a_compiled_controller_runs_in_the_kernel_and_gives_the_python_paths_run():
    """The same function, once inside the kernel, once called from Python between the
    tick's halves (wrapped in a Python function): every value of every tick the same."""
    compiled = _loop("free-motion", {"slave": _pd, "master": _spring_home})
    python = _loop("free-motion", {"slave": lambda *a: _pd(*a),
                                   "master": lambda *a: _spring_home(*a)})
    assert compiled.compiled_controllers and not python.compiled_controllers
    a, b = _rows(compiled, 600), _rows(python, 600)
    keep = np.ones(a.shape[1], bool)
    keep[TIMING] = False  # wall-clock time
    np.testing.assert_array_equal(a[:, keep], b[:, keep])
    assert compiled.events == python.events


@numba.njit
def _raises_later(t, T_cmd, q, ft):
    if t >= 0.2:
        raise ValueError("no model")
    return _pd(t, T_cmd, q, ft)


@numba.njit
def _wrong_shape(t, counts, wrench):
    return np.zeros(5)


@numba.njit
def _matrix(t, T_cmd, q, ft):
    return np.zeros((1, 6))


@numba.njit
def _nan_later(t, counts, wrench):
    return np.full(7, np.nan) if t >= 0.2 else np.zeros(7)


@pytest.mark.parametrize("side, fn, text", [
    ("slave", _raises_later, "raised ValueError: no model"),
    ("master", _wrong_shape, "returned shape (5,), expected (7,)"),
    ("master", _nan_later, "returned a non-finite value"),
    ("slave", _matrix, "returned a 2-d array, expected (6,)"),
])
def test_a_failing_compiled_controller_is_caught_by_the_safety_layer(side, fn, text):
    loop = _loop("free-motion", {side: fn})
    assert loop.compiled_controllers
    rows = _rows(loop, 400)
    assert loop.stats["watchdog_trips"] >= 1
    assert np.all(np.isfinite(rows[:, EFFORT_S:EFFORT_S + 6]))
    ours = [e for e in loop.events if e[2].startswith(f"controller: {side}")]
    assert len(ours) == 1 and text in ours[0][2]  # once per run of failing ticks
    t_fail = 0.0 if fn in (_wrong_shape, _matrix) else 0.2
    assert ours[0][0] == pytest.approx(t_fail, abs=1e-9)


def test_a_compiled_function_that_does_not_fit_runs_on_the_python_path():
    @numba.njit
    def pair(t, T_cmd, q, ft):
        return (np.zeros(3), np.zeros(3))  # not an array: no C callback of it compiles

    loop = _loop("free-motion", {"slave": pair})
    assert not loop.compiled_controllers
    loop.run(50)
    assert any("controller: slave" in e[2] for e in loop.events)  # the Python path's check
