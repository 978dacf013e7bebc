"""twin.study.measures on synthetic tick rows built with the loop's layout: the passivity
observer of known passive and active elements, a pure delay, a linear spring contact, a
growing and a decaying oscillation, and the incremental meter against the batch one."""

import math

import numpy as np
import pytest

from twin.controllers.mapping import TeleopMap
from twin.hardware.ft_sensor import FORCE_RANGE
from twin.log.ticks import TELEOP_LAYOUT as L
from twin.study.measures import (
    FORCE_OSC_FLOOR_N,
    FORCE_OSC_REL,
    PASSIVE_TOL_J,
    NetworkMeter,
    mapped_master_position,
    master_torque_limit,
    network_measures,
    with_watchdog,
)

DT = 0.001


def col(topic, name, i=0):
    return L.column(topic, name) + i


def rows_for(t, p_master0, p_slave, *, v_master=None, f_master=None, f_slave=None,
             energy=None, scale=1.0):
    """Rows at times ``t`` whose mapped master position is ``p_master0`` (n, 3) in {0}
    (the stylus position in {B} is solved from the map) and the slave's ``p_slave``."""
    n = len(t)
    r = np.zeros((n, L.width))
    r[:, 0] = t
    m = TeleopMap(scale=scale)
    home, ready, R = m.T_master_home[:3, 3], m.T_slave_ready[:3, 3], m.R_map
    pB = home + (p_master0 - ready) @ R / scale  # R^T applied to each row
    c = col("/master/pose", "pose.position")
    r[:, c:c + 3] = pB
    c = col("/slave/pose", "pose.position")
    r[:, c:c + 3] = p_slave
    for name, v in (("master_twist", v_master), ("master_wrench", f_master),
                    ("slave_wrench", f_slave)):
        if v is not None:
            c = col("/network", name)
            r[:, c:c + 3] = v
    if energy is not None:
        r[:, col("/network", "energy")] = energy
    return r


def still(n, scale=1.0):
    t = np.arange(n) * DT
    p = np.tile(TeleopMap(scale=scale).T_slave_ready[:3, 3], (n, 1))
    return t, p


def test_mapped_master_position_is_the_maps_position():
    rng = np.random.default_rng(3)
    m = TeleopMap(scale=0.5)
    Ts = []
    for _ in range(4):
        T = m.T_master_home.copy()
        T[:3, 3] += rng.uniform(-0.03, 0.03, 3)
        Ts.append(T)
    got = mapped_master_position(np.array([T[:3, 3] for T in Ts]), 0.5)
    want = np.array([m.master_to_slave(T)[:3, 3] for T in Ts])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)


def _damper(c):
    """The network seen from the master port as a damper of coefficient ``c`` (N s/m):
    F_m = c v; the observer E = int F_m . v dt (rectangle rule, as a tick does)."""
    n = 3000
    t, p = still(n)
    v = np.zeros((n, 3))
    v[:, 0] = 0.05 * np.sin(2 * np.pi * 1.5 * t)
    v[:, 2] = 0.02 * np.cos(2 * np.pi * 0.7 * t)
    f = c * v
    E = np.cumsum(np.sum(f * v, axis=1)) * DT
    return network_measures(rows_for(t, p, p, v_master=v, f_master=f, energy=E), L,
                            {"architecture": "direct", "delay_ms": 0.0}), E


def test_passive_damper_has_nonnegative_energy():
    m, E = _damper(5.0)
    assert m["energy_min_J"] >= 0.0 and m["energy_min_J"] == pytest.approx(E.min())
    assert m["passive"] is True
    assert m["architecture"] == "direct" and m["delay_ms"] == 0.0


def test_negative_damper_is_active():
    m, E = _damper(-5.0)
    assert m["energy_min_J"] == pytest.approx(E.min()) and E.min() < -PASSIVE_TOL_J
    assert m["passive"] is False


def _path(t):
    """A smooth path in {0} around the ready tool point, not periodic within 1 s."""
    ready = TeleopMap().T_slave_ready[:3, 3]
    return ready + np.stack([0.03 * np.sin(2 * np.pi * t / 2.3),
                             0.02 * np.sin(2 * np.pi * t / 3.7 + 0.4),
                             0.01 * np.cos(2 * np.pi * t / 1.9)], axis=1)


@pytest.mark.parametrize("delay", [0.0, 0.137, 0.5])
def test_pure_delay_of_the_slave_is_its_lag(delay):
    n = 6000
    t = np.arange(n) * DT
    pm = _path(t)
    ps = _path(t - delay)
    m = network_measures(rows_for(t, pm, ps, scale=0.7), L, {"position_scale": 0.7})
    assert m["position_lag_s"] == pytest.approx(delay, abs=DT / 2)
    assert m["position_rms_m"] == pytest.approx(np.sqrt(np.mean(np.sum((ps - pm) ** 2, 1))))


K_ENV, K_PD = 2.0e5, 5.0e4  # N/m: the table and the slave's position loop (in series)


def contact_rows():
    """The mapped master goes 2 mm below a surface at z_c and back; the slave, a PD of
    stiffness K_PD behind the command, presses a spring of stiffness K_ENV; the force
    comes back to the master unchanged (master_wrench = slave_wrench)."""
    n = 5000
    t = np.arange(n) * DT
    ready = TeleopMap().T_slave_ready[:3, 3]
    z_c = ready[2] - 0.001
    s = np.clip(np.minimum(t / 2.0, (5.0 - t) / 2.0), 0.0, 0.75)
    zm = ready[2] - 0.004 * s  # down 3 mm: 2 mm below the surface at the deepest
    below = np.maximum(0.0, z_c - zm)
    zs = np.where(below > 0, z_c - below * K_PD / (K_PD + K_ENV), zm)
    F = K_ENV * np.maximum(0.0, z_c - zs)
    pm = np.tile(ready, (n, 1))
    pm[:, 2] = zm
    ps = pm.copy()
    ps[:, 2] = zs
    w = np.zeros((n, 3))
    w[:, 2] = -F  # the slave pushes the table down; the operator pushes the stylus down
    w[:, 0] = 1e-3  # tared: nonzero from the first row
    return t, rows_for(t, pm, ps, f_master=w, f_slave=w)


def test_spring_contact_stiffnesses_and_transparency():
    _, r = contact_rows()
    params = {"press_depth": 0.0008, "approach": 2.0, "hold": 1.0, "architecture": "wave"}
    m = network_measures(r, L, params)
    k_series = K_PD * K_ENV / (K_PD + K_ENV)
    assert m["stiffness_environment_N_m"] == pytest.approx(K_ENV, rel=1e-6)
    assert m["stiffness_perceived_N_m"] == pytest.approx(k_series, rel=1e-6)
    assert m["transparency"] == pytest.approx(K_PD / (K_PD + K_ENV), rel=1e-6)
    assert m["force_error_rms_N"] == 0.0
    # held in [2, 3] s on the plateau: the secant stiffnesses of the same two springs
    assert m["stiffness_held_environment_N_m"] == pytest.approx(K_ENV, rel=1e-9)
    assert m["stiffness_held_perceived_N_m"] == pytest.approx(k_series, rel=1e-9)
    # outside contact there is no transparency
    free = network_measures(r, L, {"architecture": "wave"}, scenario="free-motion")
    assert free["transparency"] is None and free["stiffness_perceived_N_m"] is None


def _oscillation(amplitude):
    n = 5000
    t, p = still(n)
    f = np.zeros((n, 3))
    f[:, 0] = amplitude(t) * np.sin(2 * np.pi * 8.0 * t)
    return network_measures(rows_for(t, p, p, f_master=f, f_slave=f), L, {})


def test_growing_oscillation_is_unstable():
    # over the bound at the end
    m = _oscillation(lambda t: 0.05 * np.exp(t))
    assert m["oscillation_amplitude"]["force_N"] > FORCE_OSC_FLOOR_N
    assert m["stable"] is False
    # still under the bound, but more than doubling from one second to the next
    m = _oscillation(lambda t: 0.01 * np.exp(math.log(80) / 5 * t))
    assert m["oscillation_amplitude"]["force_N"] < FORCE_OSC_FLOOR_N
    assert m["growth"]["force_oscillation"] > 2
    assert m["stable"] is False and m["stability"]["reasons"] == ["growth"]


def test_decaying_oscillation_is_stable():
    m = _oscillation(lambda t: 3.0 * np.exp(-2.0 * t))
    assert m["oscillation_amplitude"]["force_N"] < 0.01
    assert m["stable"] is True


def test_nonfinite_rows_are_unstable():
    t, p = still(2000)
    ps = p.copy()
    ps[1500, 1] = np.nan
    m = network_measures(rows_for(t, p, ps), L, {})
    assert m["stable"] is False and m["position_rms_m"] is None
    assert "non-finite" in m["stability"]["reasons"]


@pytest.mark.parametrize("nan_energy", [False, True])
def test_meter_equals_batch(nan_energy):
    _, r = contact_rows()
    r[:, col("/network", "energy")] = np.sin(np.arange(len(r)) * 0.01) * 1e-3
    if nan_energy:
        r[777, col("/network", "energy")] = np.nan
    params = {"press_depth": 0.0008, "approach": 2.0, "hold": 1.0, "loss": 0.1}
    meter = NetworkMeter(L, params)
    buf = np.empty((50, L.width))
    for k in range(0, len(r), 50):
        block = r[k:k + 50]
        buf[:len(block)] = block
        meter.update(buf[:len(block)])
        buf[:] = -1.0  # the loop reuses its buffer
    assert meter.summary() == network_measures(r, L, params)
    assert (meter.summary()["energy_min_J"] is None) == nan_energy


# -- the stability detector on the reference behaviours of the contact's hold ---------------
HOLD = {"press_depth": 0.0008, "approach": 3.0, "hold": 2.0}


def held_press(force, *, delay_ms=0.0, noise=0.05, seed=1):
    """8 s of a press: the sensed (and displayed) force along -z0 is ``force(t)`` (N) from
    2.8 s to 5.4 s, zero before and after, with the F/T noise; the F/T reading is the
    slave's force (+z up), tared."""
    n = 8000
    t, p = still(n)
    rng = np.random.default_rng(seed)
    F = np.where((t > 2.8) & (t < 5.4), force(t), 0.0) + noise * rng.standard_normal(n)
    w = np.zeros((n, 3))
    w[:, 2] = -F
    w[:, 0] = 1e-3 + noise * rng.standard_normal(n)  # tared: nonzero from the first row
    r = rows_for(t, p, p, f_master=w, f_slave=w)
    c = col("/slave/wrench", "force")
    r[:, c:c + 3] = -w
    params = dict(HOLD, delay_ms=delay_ms, architecture="direct")
    return t, r, params


def test_a_steady_press_with_a_step_is_stable():
    # 22 N, stepping to 28 N in the middle of the last window (a stiction step of the
    # master): its residual about one line is over the old 1 N bound and has grown from
    # the noise, but is no oscillation
    _, r, params = held_press(lambda t: np.where(t < 4.55, 22.0, 28.0), delay_ms=100)
    m = network_measures(r, L, params)
    osc = m["oscillation_amplitude"]["force_N"]
    assert FORCE_OSC_FLOOR_N < osc < FORCE_OSC_REL * 22.0
    assert m["stable"] is True and m["stability"]["reasons"] == []
    assert m["stability"]["in_hold"] is True


def test_a_slow_sustained_swing_is_an_oscillation():
    # 15-40 N at a 1.7 s period (the direct loop at 500 ms, if it did not settle): a
    # 0.2 s smoother would take it for the trend
    _, r, params = held_press(lambda t: 27.5 + 12.5 * np.sin(2 * np.pi * t / 1.7),
                              delay_ms=500)
    m = network_measures(r, L, params)
    assert m["oscillation_amplitude"]["force_N"] > 1.5 * m["stability"]["force_bound_N"]
    assert m["stable"] is False and m["stability"]["reasons"] == ["oscillation"]


def test_a_ringing_that_decays_is_stable():
    # the same swing decaying with a 0.4 s time constant from the press on: the last
    # window is still over the bound, but under half of the one before
    _, r, params = held_press(lambda t: 25.0 + 15.0 * np.exp(-(t - 2.8) / 0.4)
                              * np.sin(2 * np.pi * t / 1.7), delay_ms=500)
    m = network_measures(r, L, params)
    st = m["stability"]
    assert m["oscillation_amplitude"]["force_N"] < 0.5 * st["force_residual_before_N"]
    assert m["stable"] is True


def test_a_clipped_ft_reading_is_unstable():
    # the force grows into the sensor's range and stays there: the reading stops moving
    def force(t):
        return np.minimum(FORCE_RANGE - 4.5, 20.0 * np.exp(t - 3.0))
    _, r, params = held_press(force, noise=0.0)
    c = col("/slave/wrench", "force")
    r[:, c:c + 2] += 0.05 * np.random.default_rng(2).standard_normal((len(r), 2))
    m = network_measures(r, L, params)
    assert m["stability"]["ft_flat_ticks"] > 1000
    assert "ft-saturated" in m["stability"]["reasons"] and m["stable"] is False
    # a noisy reading at the same force does not repeat
    _, r, params = held_press(lambda t: np.full_like(t, FORCE_RANGE - 5.0))
    assert network_measures(r, L, params)["stability"]["ft_flat_ticks"] < 5


def test_the_master_at_its_torque_limit_is_unstable():
    _, r, params = held_press(lambda t: np.full_like(t, 20.0))
    c = col("/master/joint_state", "effort")
    lim = master_torque_limit()
    r[4000:4040:2, c:c + 7] = lim  # an impact's pulses: allowed
    assert network_measures(r, L, params)["stable"] is True
    r[4000:4100, c + 1] = -lim[1]  # a tenth of a second at the limit
    m = network_measures(r, L, params)
    assert m["stability"]["master_saturated_ticks"] == 100
    assert m["stability"]["reasons"] == ["master-saturated"]


def test_a_torque_at_the_limit_counts_as_saturated_after_the_log_s_rounding():
    """A log's rows are rounded to 2**-24 N m (twin.log.resolution): a torque at the limit
    may come back half a quantum below it, 2e-5 of A7's 0.0015 N m; two quanta below is not
    at the limit, for the smallest limit and the largest alike."""
    from twin.log.resolution import QUANTUM

    c = col("/master/joint_state", "effort")
    lim = master_torque_limit()
    for j in (int(np.argmin(lim)), int(np.argmax(lim))):
        for below, saturated in ((QUANTUM / 2, True), (2 * QUANTUM, False)):
            _, r, params = held_press(lambda t: np.full_like(t, 20.0))
            r[4000:4100, c + j] = lim[j] - below
            m = network_measures(r, L, params)
            assert (m["stability"]["master_saturated_ticks"] == 100) is saturated, (j, below)


def test_a_watchdog_trip_is_unstable():
    _, r, params = held_press(lambda t: np.full_like(t, 20.0))
    m = network_measures(r, L, params)
    assert m["stable"] is True
    w = with_watchdog(m, 1)
    assert w["stable"] is False and w["stability"]["reasons"] == ["watchdog"]
    assert with_watchdog(m, 0)["stable"] is True
    meter = NetworkMeter(L, params)
    meter.update(r)
    assert meter.summary(watchdog_trips=3) == with_watchdog(m, 3)


def test_direct_at_a_tenth_force_scale_and_100_ms_is_unstable(tmp_path):
    """The reference unstable run: contact, direct, force_scale 0.1, 100 ms round trip:
    the force grows into the F/T's range (the reading clips) and the watchdog trips."""
    from twin import scenarios
    from twin.teleop.run import RowsSink, run_scenario

    params = scenarios.parameters("contact", ["force_scale=0.1", "delay_ms=100"])
    s = run_scenario("contact", params, tmp_path, progress=False, sink=RowsSink())
    net = with_watchdog(s["network"], s["watchdog_trips"])
    assert net["stable"] is False
    assert "ft-saturated" in net["stability"]["reasons"]
    assert net["passive"] is False  # the delayed direct loop generates energy
